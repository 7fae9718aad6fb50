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

/// What the regressor's products need of one link (in {i} axes): the combined
/// `acc = acc_a + (acc_+ - acc_-)/4` and `dw = dw_a + (dw_+ - dw_-)/4` of the three sweeps of the
/// module docs, and the angular velocities `w_+`, `w_-` of the two velocity sweeps (the sweep
/// `a` is at rest).
#[derive(Debug, Clone, Copy, PartialEq)]
struct LinkTerm {
    acc: Vec3,
    dw: Vec3,
    wp: Vec3,
    wm: Vec3,
}

/// The regressor with friction ([`Chain::regressor_friction`]) as the link terms it is made of,
/// for its two products without forming it: `Y_r Theta` ([`RegressorTerms::mul`], a backward
/// Newton-Euler pass with the link wrenches `F = m acc + K h`, `N = h x acc + L I6`) and
/// `Y_r^T s` ([`RegressorTerms::tr_mul`], a velocity sweep of `s`: for link i,
/// `sum_{j<=i} s_j row_ij = [Zr . acc, K^T Zr + acc x Z, L^T Z]` with `Z`, `Zr` the angular
/// velocity and origin velocity of link i for joint velocities `s`). Equal to the dense products
/// up to rounding (the same terms summed in another order).
#[derive(Debug, Clone, Copy)]
pub struct RegressorTerms<'a> {
    chain: &'a Chain<JOINTS>,
    locals: &'a [(Mat3, Vec3); JOINTS],
    links: [LinkTerm; JOINTS],
    /// The diagonal of the `Fv` block, `qdot_r` (rad/s).
    fv: Vec6,
    /// The diagonal of the `Fc` block, `tanh(qdot/0.01)`.
    fc: Vec6,
}

/// `L(v)^T u` (see [`lmat`]).
#[inline]
fn lmat_tr(v: &Vec3, u: &Vec3) -> [f64; 6] {
    [
        u.x * v.x,
        u.x * v.y + u.y * v.x,
        u.y * v.y,
        u.x * v.z + u.z * v.x,
        u.y * v.z + u.z * v.y,
        u.z * v.z,
    ]
}

/// `I v` for `I6 = [Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`.
#[inline]
fn inertia_mul(i6: &[f64; 6], v: &Vec3) -> Vec3 {
    let [xx, xy, yy, xz, yz, zz] = *i6;
    Vec3::new(
        xx * v.x + xy * v.y + xz * v.z,
        xy * v.x + yy * v.y + yz * v.z,
        xz * v.x + yz * v.y + zz * v.z,
    )
}

impl RegressorTerms<'_> {
    /// `Y_r Theta` (N m) for the 72 parameters `theta` (docs/method.md §7 order).
    pub fn mul(&self, theta: &ThetaFriction) -> Vec6 {
        let mut tau = [0.0; JOINTS];
        let (mut cf, mut cn) = (Vec3::zeros(), Vec3::zeros());
        for (i, ((t, lt), jc)) in tau
            .iter_mut()
            .zip(self.links.iter())
            .zip(self.chain.joints.iter())
            .enumerate()
            .rev()
        {
            let mut p = [0.0; PARAMS_PER_LINK];
            for (x, t) in p
                .iter_mut()
                .zip(theta.as_slice().iter().skip(PARAMS_PER_LINK * i))
            {
                *x = *t;
            }
            let [m, hx, hy, hz, xx, xy, yy, xz, yz, zz] = p;
            let h = Vec3::new(hx, hy, hz);
            let i6 = &[xx, xy, yy, xz, yz, zz];
            // F = m acc + K h, K h = dw x h + (w+ x (w+ x h) - w- x (w- x h))/4
            let kh = lt.dw.cross(&h)
                + (lt.wp.cross(&lt.wp.cross(&h)) - lt.wm.cross(&lt.wm.cross(&h))) * 0.25;
            let f = lt.acc * m + kh + cf;
            // N = h x acc + L I6, L I6 = I dw + (w+ x I w+ - w- x I w-)/4
            let li = inertia_mul(i6, &lt.dw)
                + (lt.wp.cross(&inertia_mul(i6, &lt.wp)) - lt.wm.cross(&inertia_mul(i6, &lt.wm)))
                    * 0.25;
            let n = h.cross(&lt.acc) + li + cn;
            let (r, pl) = self
                .locals
                .get(i)
                .copied()
                .unwrap_or((Mat3::identity(), Vec3::zeros()));
            if jc.kind == JointKind::Prismatic {
                let np = n + (r.transpose() * pl).cross(&f);
                *t = jc.axis.dot(&f);
                cf = r * f;
                cn = r * np;
                continue;
            }
            let np = n + jc.p_star.cross(&f);
            *t = jc.axis.dot(&np);
            cf = r * f;
            cn = r * np;
        }
        let mut out = Vec6::from(tau);
        let fv_theta = theta.as_slice().iter().skip(N_RIGID);
        let fc_theta = theta.as_slice().iter().skip(N_RIGID + JOINTS);
        for ((((o, fv), fc), tv), tc) in out
            .as_mut_slice()
            .iter_mut()
            .zip(self.fv.as_slice())
            .zip(self.fc.as_slice())
            .zip(fv_theta)
            .zip(fc_theta)
        {
            *o += fv * tv + fc * tc;
        }
        out
    }

    /// `Y_r^T s` (per unit parameter) for a joint-space vector `s` (rad/s for the adaptation
    /// law).
    pub fn tr_mul(&self, s: &Vec6) -> ThetaFriction {
        let mut out = ThetaFriction::zeros();
        let (mut z, mut zr) = (Vec3::zeros(), Vec3::zeros());
        for (i, (((lt, (r, pl)), jc), sj)) in self
            .links
            .iter()
            .zip(self.locals.iter())
            .zip(self.chain.joints.iter())
            .zip(s.iter())
            .enumerate()
        {
            let rt = r.transpose();
            // Z = sum_{j<=i} s_j z_{j-1}, Zr = sum_{j<=i} s_j z_{j-1} x (p_i - p_{j-1}) (revolute
            // j; a prismatic j adds s_j z_{j-1} to Zr), in {i} axes
            if jc.kind == JointKind::Prismatic {
                z = rt * z;
                zr = rt * zr + z.cross(&(rt * pl)) + jc.axis * *sj;
            } else {
                z = rt * Vec3::new(z.x, z.y, z.z + sj);
                zr = rt * zr + z.cross(&jc.p_star);
            }
            let kt = |v: &Vec3| {
                -lt.dw.cross(v)
                    + (lt.wp.cross(&lt.wp.cross(v)) - lt.wm.cross(&lt.wm.cross(v))) * 0.25
            };
            let kh = kt(&zr) + lt.acc.cross(&z);
            let l0 = lmat_tr(&lt.dw, &z);
            let lp = lmat_tr(&lt.wp, &lt.wp.cross(&z));
            let lm = lmat_tr(&lt.wm, &lt.wm.cross(&z));
            let mut blk = [0.0; PARAMS_PER_LINK];
            blk[0] = zr.dot(&lt.acc);
            blk[1] = kh.x;
            blk[2] = kh.y;
            blk[3] = kh.z;
            for (((b, a), p), m) in blk.iter_mut().skip(4).zip(l0).zip(lp).zip(lm) {
                *b = a + (m - p) * 0.25;
            }
            out.fixed_rows_mut::<PARAMS_PER_LINK>(PARAMS_PER_LINK * i)
                .copy_from_slice(&blk);
        }
        for (k, o) in out.as_mut_slice().iter_mut().enumerate().skip(N_RIGID) {
            let j = (k - N_RIGID) % JOINTS;
            let y = if k < N_RIGID + JOINTS {
                self.fv.get(j)
            } else {
                self.fc.get(j)
            };
            *o = y.copied().unwrap_or(0.0) * s.get(j).copied().unwrap_or(0.0);
        }
        out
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

    /// The [`RegressorTerms`] of `Y_r(q, qdot, qdot_r, qddot_r)` with friction from the local
    /// transforms of `q` ([`Chain::locals`]), no checks (the inputs must be finite).
    pub(crate) fn regressor_terms<'a>(
        &'a self,
        locals: &'a [(Mat3, Vec3); JOINTS],
        qdot: &Vec6,
        qdot_r: &Vec6,
        qddot_r: &Vec6,
    ) -> RegressorTerms<'a> {
        let zero = Vec6::zeros();
        let ka = self.kinematic_sweep_at_rest(locals, qddot_r, &self.base_acc(Gravity::On));
        let a0 = Vec3::zeros();
        let kp = self.kinematic_sweep(locals, &(qdot + qdot_r), &zero, &a0);
        let km = self.kinematic_sweep(locals, &(qdot - qdot_r), &zero, &a0);
        let mut links = [LinkTerm {
            acc: Vec3::zeros(),
            dw: Vec3::zeros(),
            wp: Vec3::zeros(),
            wm: Vec3::zeros(),
        }; JOINTS];
        for (((l, a), p), m) in links
            .iter_mut()
            .zip(ka.iter())
            .zip(kp.iter())
            .zip(km.iter())
        {
            *l = LinkTerm {
                acc: a.acc + (p.acc - m.acc) * 0.25,
                dw: a.dw + (p.dw - m.dw) * 0.25,
                wp: p.w,
                wm: m.w,
            };
        }
        RegressorTerms {
            chain: self,
            locals,
            links,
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

    /// The UR5 with joint 3 made prismatic and a rotated, shifted base (exercises the general
    /// and prismatic paths of the recursions).
    fn chain_with_a_prismatic_joint() -> Chain {
        let c = Chain::ur5();
        let mut joints = [crate::robot::Joint::from_dh(&c.dh[0]); JOINTS];
        for (j, d) in joints.iter_mut().zip(c.dh.iter()) {
            *j = crate::robot::Joint::from_dh(d);
        }
        joints[2].kind = JointKind::Prismatic;
        joints[2].offset = 0.1;
        let base = crate::pose::Pose::new(
            crate::so3::exp(&Vec3::new(0.3, -0.2, 0.5)),
            Vec3::new(0.1, -0.2, 0.3),
        )
        .unwrap();
        Chain::from_joints(
            &base,
            &joints,
            &c.body,
            &c.friction,
            &c.gravity,
            &c.limits,
            &c.position,
        )
        .unwrap()
    }

    #[test]
    fn regressor_terms_give_the_dense_products() {
        let mut seed = 0x1234_5678_9abc_def1_u64;
        let mut r = |a: f64| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            a * ((seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0)
        };
        for c in [Chain::ur5(), chain_with_a_prismatic_joint()] {
            for _ in 0..200 {
                let q = Vec6::from_fn(|_, _| r(3.0));
                let (qd, qr, qrr) = (
                    Vec6::from_fn(|_, _| r(2.0)),
                    Vec6::from_fn(|_, _| r(2.0)),
                    Vec6::from_fn(|_, _| r(5.0)),
                );
                let s = Vec6::from_fn(|_, _| r(1.0));
                let theta = ThetaFriction::from_fn(|_, _| r(1.0));
                let dense = c.regressor_friction(&q, &qd, &qr, &qrr).unwrap();
                let locals = c.locals(&q);
                let terms = c.regressor_terms(&locals, &qd, &qr, &qrr);
                let (a, b) = (terms.mul(&theta), dense * theta);
                assert!((a - b).amax() <= 1e-13 * b.amax(), "{a} vs {b}");
                let (a, b) = (terms.tr_mul(&s), dense.tr_mul(&s));
                assert!((a - b).amax() <= 1e-13 * b.amax(), "{a} vs {b}");
            }
        }
    }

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
