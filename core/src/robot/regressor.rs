//! The Slotine-Li regressor (docs/method.md §7, paper eq 17):
//! `Y_r(q, qdot, qdot_r, qddot_r) Theta = M(q) qddot_r + C(q, qdot) qdot_r + g(q) [+ friction]`,
//! with `C` the Christoffel matrix, and the parameter vector `Theta` in the order of docs/method.md §7.
//!
//! **Parameter order.** Link i (1..6) owns columns `10(i-1) .. 10(i-1)+9`:
//! `[m, m cx, m cy, m cz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]` (kg, kg m, kg m^2; about the {i} origin,
//! {i} axes). With friction, columns 60..65 are `Fv_1..6` (regressor `diag(qdot_r)`) and 66..71
//! are `Fc_1..6` (regressor `diag(tanh(qdot/0.01))`).
//!
//! **Evaluation (exact).** Column k is the RNEA of [`Chain::rnea`] with `Theta = e_k`, combining
//! three sweeps as docs/method.md §7 writes: `M qddot_r + g = RNEA(q, 0, qddot_r)` (gravity on) and
//! `C qdot_r = (RNEA(q, qdot + qdot_r, 0) - RNEA(q, qdot - qdot_r, 0))/4` (gravity off). The
//! link wrench is linear in the link's 10 parameters with coefficients that depend only on the
//! link's `(w, dw, acc)`, so each sweep's kinematics is computed once, the three are combined per
//! link, and each link's 6 x 10 wrench block is projected on the joints `j <= i` through the
//! transpose of the link origin's Jacobian (`tau_j = z_{j-1} . (n + (p_i - p_{j-1}) x f)`).

use super::dynamics::{Gravity, LinkKin};
use super::inertia::PARAMS_PER_LINK;
use super::kinematics::LinkFrames;
use super::{COULOMB_EPS, Chain, JOINTS, JointKind};
use crate::error::{Result, finite};
use crate::so3::skew;
use crate::{Mat3, Vec3, Vec6};
use nalgebra::{SMatrix, SVector};

/// Number of rigid-body parameters (6 links x 10).
pub const N_RIGID: usize = JOINTS * PARAMS_PER_LINK;
/// Number of friction parameters (`Fv_1..6`, `Fc_1..6`).
pub const N_FRICTION: usize = 2 * JOINTS;
/// Number of parameters with friction (72).
pub const N_WITH_FRICTION: usize = N_RIGID + N_FRICTION;

/// The 6 x 60 rigid-body regressor (rows: joint torques in N m per unit parameter).
pub type Regressor = SMatrix<f64, JOINTS, N_RIGID>;
/// The 6 x 72 regressor with the friction columns.
pub type RegressorFriction = SMatrix<f64, JOINTS, N_WITH_FRICTION>;
/// The 60 rigid-body parameters (docs/method.md §7 order).
pub type Theta = SVector<f64, N_RIGID>;
/// The 72 parameters: rigid body, then `Fv_1..6` (N m s/rad), then `Fc_1..6` (N m).
pub type ThetaFriction = SVector<f64, N_WITH_FRICTION>;

/// Number of (link i, joint j <= i) pairs: the non-zero 1 x 10 blocks of the regressor (21).
const N_TRI: usize = JOINTS * (JOINTS + 1) / 2;

/// Index of the block of link i (0-based) on the row of joint j <= i.
#[inline]
const fn tri(i: usize, j: usize) -> usize {
    i * (i + 1) / 2 + j
}

/// The 6 x 72 regressor with friction ([`Chain::regressor_friction`]) stored by its non-zero
/// entries: link i's 10 columns on the rows of joints `j <= i` (the rigid-body block is upper
/// block-triangular), the `Fv` columns `diag(qdot_r)` and the `Fc` columns
/// `diag(tanh(qdot/0.01))`. Its products give the dense matrix's results bit for bit (the same
/// products summed in the same order; the skipped terms are zeros).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SparseRegressor {
    /// `rows[tri(i, j)]`: link i's 10 columns on joint j's row (N m per unit parameter).
    rows: [[f64; PARAMS_PER_LINK]; N_TRI],
    /// The diagonal of the `Fv` block, `qdot_r` (rad/s).
    fv: Vec6,
    /// The diagonal of the `Fc` block, `tanh(qdot/0.01)`.
    fc: Vec6,
}

impl SparseRegressor {
    /// `Y_r Theta` (N m) for the 72 parameters `theta`.
    pub fn mul(&self, theta: &ThetaFriction) -> Vec6 {
        let mut out = Vec6::zeros();
        for (j, o) in out.iter_mut().enumerate() {
            let mut acc = 0.0;
            for i in j..JOINTS {
                if let Some(row) = self.rows.get(tri(i, j)) {
                    let th = theta.fixed_rows::<PARAMS_PER_LINK>(PARAMS_PER_LINK * i);
                    for (y, t) in row.iter().zip(th.iter()) {
                        acc += y * t;
                    }
                }
            }
            acc += self.fv[j] * theta[N_RIGID + j];
            acc += self.fc[j] * theta[N_RIGID + JOINTS + j];
            *o = acc;
        }
        out
    }

    /// `Y_r^T s` (per unit parameter) for a joint-space vector `s` (rad/s for the adaptation law).
    pub fn tr_mul(&self, s: &Vec6) -> ThetaFriction {
        let mut out = ThetaFriction::zeros();
        for i in 0..JOINTS {
            let mut acc = [0.0; PARAMS_PER_LINK];
            for (j, sj) in s.iter().enumerate().take(i + 1) {
                if let Some(row) = self.rows.get(tri(i, j)) {
                    for (a, y) in acc.iter_mut().zip(row.iter()) {
                        *a += y * sj;
                    }
                }
            }
            out.fixed_rows_mut::<PARAMS_PER_LINK>(PARAMS_PER_LINK * i)
                .copy_from_slice(&acc);
        }
        for j in 0..JOINTS {
            out[N_RIGID + j] = self.fv[j] * s[j];
            out[N_RIGID + JOINTS + j] = self.fc[j] * s[j];
        }
        out
    }

    /// The dense 6 x 72 matrix.
    pub fn to_dense(&self) -> RegressorFriction {
        let mut y = RegressorFriction::zeros();
        for i in 0..JOINTS {
            for j in 0..=i {
                if let Some(row) = self.rows.get(tri(i, j)) {
                    for (c, v) in row.iter().enumerate() {
                        y[(j, PARAMS_PER_LINK * i + c)] = *v;
                    }
                }
            }
        }
        y.fixed_view_mut::<JOINTS, JOINTS>(0, N_RIGID)
            .set_diagonal(&self.fv);
        y.fixed_view_mut::<JOINTS, JOINTS>(0, N_RIGID + JOINTS)
            .set_diagonal(&self.fc);
        y
    }
}

/// Coefficients of a link's inertial wrench in its 10 parameters (in {i} axes):
/// `F = acc m + K h`, `N = -S(acc) h + L I6`, `K = S(dw) + S(w)^2`, `L = L(dw) + S(w) L(w)`, where
/// `L(v) I6 = I v` for `I6 = [Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`.
#[derive(Clone, Copy)]
struct Features {
    acc: Vec3,
    k: Mat3,
    l: SMatrix<f64, 3, 6>,
}

impl Features {
    #[inline]
    fn of(kin: &LinkKin) -> Self {
        let sw = skew(&kin.w);
        Self {
            acc: kin.acc,
            k: skew(&kin.dw) + sw * sw,
            l: lmat(&kin.dw) + sw * lmat(&kin.w),
        }
    }
}

impl Features {
    /// [`Features::of`] of a link at rest (`w = 0`): the same values without the terms in `w`,
    /// which are zero.
    #[inline]
    fn at_rest(kin: &LinkKin) -> Self {
        Self {
            acc: kin.acc,
            k: skew(&kin.dw),
            l: lmat(&kin.dw),
        }
    }
}

/// `L(v)` with `L(v) [Ixx, Ixy, Iyy, Ixz, Iyz, Izz] = I v`.
#[inline]
fn lmat(v: &Vec3) -> SMatrix<f64, 3, 6> {
    SMatrix::<f64, 3, 6>::new(
        v.x, v.y, 0.0, v.z, 0.0, 0.0, //
        0.0, v.x, v.y, 0.0, v.z, 0.0, //
        0.0, 0.0, 0.0, v.x, v.y, v.z,
    )
}

impl Chain<JOINTS> {
    /// The rigid-body regressor `Y_r(q, qdot, qdot_r, qddot_r)`, 6 x 60 (docs/method.md §7), with
    /// `Y_r Theta = M(q) qddot_r + C(q, qdot) qdot_r + g(q)` (N m) for the chain's own
    /// [`theta`](Chain::theta) and the Christoffel `C`. Inputs in rad, rad/s, rad/s, rad/s^2.
    /// Depends on the DH table and gravity only, not on the inertial parameters.
    pub fn regressor(
        &self,
        q: &Vec6,
        qdot: &Vec6,
        qdot_r: &Vec6,
        qddot_r: &Vec6,
    ) -> Result<Regressor> {
        for v in [q, qdot, qdot_r, qddot_r] {
            finite(v)?;
        }
        let locals = self.locals(q);
        let frames = self.link_frames_from_locals(&locals);
        let mut y = Regressor::zeros();
        self.regressor_visit(&locals, &frames, qdot, qdot_r, qddot_r, |j, i, row| {
            y.fixed_view_mut::<1, PARAMS_PER_LINK>(j, PARAMS_PER_LINK * i)
                .copy_from(&SMatrix::<f64, 1, PARAMS_PER_LINK>::from_row_slice(row));
        });
        Ok(y)
    }

    /// The non-zero rows of the rigid-body regressor, no checks: `f(j, i, row)` receives the 10
    /// columns of link i on the row of joint j, for every `j <= i` (the other entries are zero),
    /// from the local transforms and link frames of `q` (computed once by the caller).
    #[inline]
    fn regressor_visit(
        &self,
        locals: &[(Mat3, Vec3); JOINTS],
        frames: &LinkFrames<JOINTS>,
        qdot: &Vec6,
        qdot_r: &Vec6,
        qddot_r: &Vec6,
        mut f: impl FnMut(usize, usize, &[f64; PARAMS_PER_LINK]),
    ) {
        let zero = Vec6::zeros();
        let ka = self.kinematic_sweep(locals, &zero, qddot_r, &self.base_acc(Gravity::On));
        let a0 = Vec3::zeros();
        let kp = self.kinematic_sweep(locals, &(qdot + qdot_r), &zero, &a0);
        let km = self.kinematic_sweep(locals, &(qdot - qdot_r), &zero, &a0);
        for (i, (((a, p), m), fi)) in ka
            .iter()
            .zip(kp.iter())
            .zip(km.iter())
            .zip(frames.links.iter())
            .enumerate()
        {
            // the sweep `ka` has zero velocity: its quadratic terms vanish (Features::of with
            // w = 0 adds only zeros)
            let fa = Features::at_rest(a);
            let (fp, fm) = (Features::of(p), Features::of(m));
            let acc = fa.acc + (fp.acc - fm.acc) * 0.25;
            let k = fa.k + (fp.k - fm.k) * 0.25;
            let l = fa.l + (fp.l - fm.l) * 0.25;
            let rt = fi.r.transpose();
            // joints j = 1..=i turn about z_{j-1} through p_{j-1} (frames[j-1])
            for (j, (fj, jc)) in frames
                .iter()
                .zip(self.joints.iter())
                .take(i + 1)
                .enumerate()
            {
                let zb = fj.r.column(2).into_owned();
                let (z, zr) = if jc.kind == JointKind::Prismatic {
                    // tau_j = z . F: the force along the sliding axis
                    (Vec3::zeros(), rt * zb)
                } else {
                    // z_{j-1} in {i}; z_{j-1} x (p_i - p_{j-1}) in {i}
                    (rt * zb, rt * zb.cross(&(fi.t - fj.t)))
                };
                // tau_j = zr . F + z . N
                let kh = k.transpose() * zr + acc.cross(&z);
                let li = l.transpose() * z;
                f(
                    j,
                    i,
                    &[
                        zr.dot(&acc),
                        kh.x,
                        kh.y,
                        kh.z,
                        li.x,
                        li.y,
                        li.z,
                        li.w,
                        li.a,
                        li.b,
                    ],
                );
            }
        }
    }

    /// The regressor with friction, 6 x 72 (docs/method.md §7): [`regressor`](Chain::regressor) then
    /// `diag(qdot_r)` (the `Fv` columns) and `diag(tanh(qdot/0.01))` (the `Fc` columns), so that
    /// `Y_r Theta = M qddot_r + C qdot_r + g + Fv qdot_r + Fc tanh(qdot/0.01)`.
    pub fn regressor_friction(
        &self,
        q: &Vec6,
        qdot: &Vec6,
        qdot_r: &Vec6,
        qddot_r: &Vec6,
    ) -> Result<RegressorFriction> {
        let rigid = self.regressor(q, qdot, qdot_r, qddot_r)?;
        let mut y = RegressorFriction::zeros();
        y.fixed_view_mut::<JOINTS, N_RIGID>(0, 0).copy_from(&rigid);
        y.fixed_view_mut::<JOINTS, JOINTS>(0, N_RIGID)
            .set_diagonal(qdot_r);
        y.fixed_view_mut::<JOINTS, JOINTS>(0, N_RIGID + JOINTS)
            .set_diagonal(&qdot.map(|v| libm::tanh(v / COULOMB_EPS)));
        Ok(y)
    }

    /// [`regressor_friction`](Chain::regressor_friction) in compact form ([`SparseRegressor`]:
    /// only the non-zero entries), with the same values bit for bit. Same inputs and errors.
    pub fn regressor_friction_sparse(
        &self,
        q: &Vec6,
        qdot: &Vec6,
        qdot_r: &Vec6,
        qddot_r: &Vec6,
    ) -> Result<SparseRegressor> {
        for v in [q, qdot, qdot_r, qddot_r] {
            finite(v)?;
        }
        let locals = self.locals(q);
        let frames = self.link_frames_from_locals(&locals);
        Ok(self.regressor_friction_sparse_with(&locals, &frames, qdot, qdot_r, qddot_r))
    }

    /// [`regressor_friction_sparse`](Chain::regressor_friction_sparse) from the local transforms
    /// ([`Chain::locals`]) and link frames of `q` already computed, no checks (the inputs must be
    /// finite).
    pub(crate) fn regressor_friction_sparse_with(
        &self,
        locals: &[(Mat3, Vec3); JOINTS],
        frames: &LinkFrames<JOINTS>,
        qdot: &Vec6,
        qdot_r: &Vec6,
        qddot_r: &Vec6,
    ) -> SparseRegressor {
        let mut rows = [[0.0; PARAMS_PER_LINK]; N_TRI];
        self.regressor_visit(locals, frames, qdot, qdot_r, qddot_r, |j, i, row| {
            if let Some(r) = rows.get_mut(tri(i, j)) {
                *r = *row;
            }
        });
        SparseRegressor {
            rows,
            fv: *qdot_r,
            fc: qdot.map(|v| libm::tanh(v / COULOMB_EPS)),
        }
    }

    /// The chain's 60 rigid-body parameters in the order of docs/method.md §7 (see the module docs).
    pub fn theta(&self) -> Theta {
        let mut t = Theta::zeros();
        for (i, b) in self.body.iter().enumerate() {
            t.fixed_rows_mut::<PARAMS_PER_LINK>(PARAMS_PER_LINK * i)
                .copy_from(&b.to_vector());
        }
        t
    }

    /// The chain's 72 parameters: [`theta`](Chain::theta), `Fv_1..6` (N m s/rad), `Fc_1..6`
    /// (N m).
    pub fn theta_friction(&self) -> ThetaFriction {
        let mut t = ThetaFriction::zeros();
        t.fixed_rows_mut::<N_RIGID>(0).copy_from(&self.theta());
        t.fixed_rows_mut::<JOINTS>(N_RIGID)
            .copy_from(&self.friction.viscous);
        t.fixed_rows_mut::<JOINTS>(N_RIGID + JOINTS)
            .copy_from(&self.friction.coulomb);
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regressor_reproduces_rnea() {
        let c = Chain::ur5();
        let q = Vec6::new(0.1, -0.9, 1.3, -0.4, 0.7, 2.0);
        let qd = Vec6::new(0.5, -1.0, 0.8, 1.5, -2.0, 3.0);
        let qdd = Vec6::new(1.0, 2.0, -3.0, 0.5, -0.5, 4.0);
        let y = c.regressor(&q, &qd, &qd, &qdd).unwrap();
        let tau = c.rnea(&q, &qd, &qdd, Gravity::On).unwrap();
        assert!((y * c.theta() - tau).norm() < 1e-10 * tau.norm().max(1.0));
        // upper-triangular block structure: joint j only sees links i >= j
        for j in 1..6 {
            for col in 0..10 * j {
                assert_eq!(y[(j, col)], 0.0);
            }
        }
    }
}
