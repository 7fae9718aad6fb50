//! Rigid-body dynamics of the chain (docs/method.md §7): recursive Newton-Euler inverse dynamics, the
//! mass matrix, the Christoffel Coriolis matrix, gravity and friction torques, energies and
//! forward dynamics.
//!
//! Joint-space quantities are in rad, rad/s, rad/s^2 and N m; the model is
//! `tau = M(q) qddot + C(q, qdot) qdot + g(q) + Fv qdot + Fc tanh(qdot/0.01)`.

use super::inertia::InertialParams;
use super::{COULOMB_EPS, Chain, JointKind, JointMat, JointVec};
use crate::error::{Error, Result, finite};
use crate::{Mat3, Vec3};
use nalgebra::Cholesky;

/// Whether the RNEA includes gravity (base acceleration `-g_vec`, docs/method.md §7) or not.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gravity {
    /// Base acceleration `-g_vec`: the result includes `g(q)`.
    On,
    /// Base acceleration zero.
    Off,
}

/// Angular velocity `w`, angular acceleration `dw` (rad/s, rad/s^2) and the linear acceleration
/// `acc` of the origin (m/s^2) of one link frame {i}, all in {i} axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LinkKin {
    pub w: Vec3,
    pub dw: Vec3,
    pub acc: Vec3,
}

impl LinkKin {
    const ZERO: LinkKin = LinkKin {
        w: Vec3::new(0.0, 0.0, 0.0),
        dw: Vec3::new(0.0, 0.0, 0.0),
        acc: Vec3::new(0.0, 0.0, 0.0),
    };
}

impl<const N: usize> Chain<N> {
    /// Base acceleration of the RNEA, in b: `-g_vec` or zero.
    #[inline]
    pub(crate) fn base_acc(&self, g: Gravity) -> Vec3 {
        match g {
            Gravity::On if self.base_identity => -self.gravity,
            // the sweep runs in {0} axes
            Gravity::On => self.base.r.transpose() * -self.gravity,
            Gravity::Off => Vec3::zeros(),
        }
    }

    /// The forward (kinematic) sweep of the RNEA in the DH frames, no checks.
    #[inline]
    pub(crate) fn kinematic_sweep(
        &self,
        locals: &[(Mat3, Vec3); N],
        qd: &JointVec<N>,
        qdd: &JointVec<N>,
        a0: &Vec3,
    ) -> [LinkKin; N] {
        let mut out = [LinkKin::ZERO; N];
        let (mut w, mut dw, mut acc) = (Vec3::zeros(), Vec3::zeros(), *a0);
        for ((((o, (r, pl)), jc), qd), qdd) in out
            .iter_mut()
            .zip(locals.iter())
            .zip(self.joints.iter())
            .zip(qd.iter())
            .zip(qdd.iter())
        {
            let rt = r.transpose();
            if jc.kind == JointKind::Prismatic {
                // w, dw carried over; acc gains the sliding, Coriolis and transport terms
                let wn = rt * w;
                let dwn = rt * dw;
                let p = rt * pl;
                let ax = &jc.axis;
                acc = rt * acc
                    + dwn.cross(&p)
                    + wn.cross(&wn.cross(&p))
                    + wn.cross(ax) * (2.0 * qd)
                    + ax * *qdd;
                w = wn;
                dw = dwn;
                *o = LinkKin { w, dw, acc };
                continue;
            }
            // w_{i-1} x z0 qdot_i, z0 = (0, 0, 1) in {i-1}
            let wxz = Vec3::new(w.y * qd, -w.x * qd, 0.0);
            let wn = rt * Vec3::new(w.x, w.y, w.z + qd);
            let dwn = rt * Vec3::new(dw.x + wxz.x, dw.y + wxz.y, dw.z + qdd);
            let p = &jc.p_star;
            acc = rt * acc + dwn.cross(p) + wn.cross(&wn.cross(p));
            w = wn;
            dw = dwn;
            *o = LinkKin { w, dw, acc };
        }
        out
    }

    /// [`Chain::kinematic_sweep`] at rest (`qd = 0`): the same `dw` and `acc` without the
    /// velocity terms (which are zero), `w = 0`. No checks.
    #[inline]
    pub(crate) fn kinematic_sweep_at_rest(
        &self,
        locals: &[(Mat3, Vec3); N],
        qdd: &JointVec<N>,
        a0: &Vec3,
    ) -> [LinkKin; N] {
        let mut out = [LinkKin::ZERO; N];
        let (mut dw, mut acc) = (Vec3::zeros(), *a0);
        for (((o, (r, pl)), jc), qdd) in out
            .iter_mut()
            .zip(locals.iter())
            .zip(self.joints.iter())
            .zip(qdd.iter())
        {
            let rt = r.transpose();
            if jc.kind == JointKind::Prismatic {
                let dwn = rt * dw;
                let p = rt * pl;
                acc = rt * acc + dwn.cross(&p) + jc.axis * *qdd;
                dw = dwn;
            } else {
                dw = rt * Vec3::new(dw.x, dw.y, dw.z + qdd);
                acc = rt * acc + dw.cross(&jc.p_star);
            }
            *o = LinkKin {
                w: Vec3::zeros(),
                dw,
                acc,
            };
        }
        out
    }

    /// The full RNEA with this chain's parameters, no checks.
    pub(crate) fn rnea_locals(
        &self,
        locals: &[(Mat3, Vec3); N],
        qd: &JointVec<N>,
        qdd: &JointVec<N>,
        a0: &Vec3,
    ) -> JointVec<N> {
        let kin = self.kinematic_sweep(locals, qd, qdd, a0);
        let mut tau = [0.0; N];
        // force and moment (about the own origin) that the child exerts, in the parent's axes
        let (mut cf, mut cn) = (Vec3::zeros(), Vec3::zeros());
        for ((((t, k), b), jc), (r, pl)) in tau
            .iter_mut()
            .zip(kin.iter())
            .zip(self.body.iter())
            .zip(self.joints.iter())
            .zip(locals.iter())
            .rev()
        {
            let (fi, ni) = inertial_wrench(b, k);
            let f = fi + cf;
            let n = ni + cn;
            // moment about o_{i-1} (on the joint axis z_{i-1}), still in {i} axes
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
        JointVec::<N>::from(tau)
    }

    /// Recursive Newton-Euler inverse dynamics (docs/method.md §7): the rigid-body joint torques (N m)
    /// for `q` (rad), `qdot` (rad/s) and `qddot` (rad/s^2), without friction.
    ///
    /// Forward sweep in the DH frames with base acceleration `-g_vec` ([`Gravity::On`]) or 0;
    /// link i's inertial wrench about the {i} origin is `F = m acc + dw x h + w x (w x h)`,
    /// `N = I_o dw + w x I_o w + h x acc`; the backward sweep sums the wrenches and projects the
    /// moment about `o_{i-1}` on `z_{i-1}`. Linear in the 10 parameters of every link.
    pub fn rnea(
        &self,
        q: &JointVec<N>,
        qdot: &JointVec<N>,
        qddot: &JointVec<N>,
        gravity: Gravity,
    ) -> Result<JointVec<N>> {
        finite(q)?;
        finite(qdot)?;
        finite(qddot)?;
        Ok(self.rnea_locals(&self.locals(q), qdot, qddot, &self.base_acc(gravity)))
    }

    /// The plant's inverse dynamics (docs/method.md §7): `M qddot + C qdot + g + Fv qdot +
    /// Fc tanh(qdot/0.01)`, N m.
    pub fn inverse_dynamics(
        &self,
        q: &JointVec<N>,
        qdot: &JointVec<N>,
        qddot: &JointVec<N>,
    ) -> Result<JointVec<N>> {
        Ok(self.rnea(q, qdot, qddot, Gravity::On)? + self.friction(qdot)?)
    }

    /// The joint-space mass matrix `M(q)` (kg m^2 and kg m, SPD for a physical chain with enough
    /// inertia), computed as `sum_i J_i^T M_i J_i` with `J_i` the geometric Jacobian of the {i}
    /// origin and `M_i` link i's spatial inertia about that origin (both in b) -- symmetric by
    /// construction; it equals the RNEA columns `RNEA(q, 0, e_j)` (gravity off) to rounding.
    pub fn mass_matrix(&self, q: &JointVec<N>) -> Result<JointMat<N>> {
        let frames = self.link_frames(q)?;
        let mut m = JointMat::<N>::zeros();
        for (i, (b, f)) in self.body.iter().zip(frames.links.iter()).enumerate() {
            let j = self.point_jacobian(&frames, i + 1);
            m += j.transpose() * (b.spatial(&f.r) * j);
        }
        Ok((m + m.transpose()) * 0.5)
    }

    /// The Coriolis/centrifugal vector `C(q, qdot) qdot` (N m) = `RNEA(q, qdot, 0)` with gravity
    /// off.
    pub fn coriolis_vector(&self, q: &JointVec<N>, qdot: &JointVec<N>) -> Result<JointVec<N>> {
        self.rnea(q, qdot, &JointVec::<N>::zeros(), Gravity::Off)
    }

    /// The Christoffel Coriolis matrix `C(q, qdot)` (N m s/rad), `C_ij = sum_k c_ijk qdot_k` with
    /// `c_ijk = 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i)` (docs/method.md §7): `Mdot - 2C` is skew and
    /// `C(q, x) y = C(q, y) x`.
    ///
    /// **Method (exact, no finite differences).** `c(v) = RNEA(q, v, 0)` (gravity off) is the
    /// quadratic form `c_i(v) = sum_jk c_ijk v_j v_k` whose coefficients are the Christoffel
    /// symbols, symmetric in (j, k). Polarisation gives the bilinear form, so column j is
    /// `C(q, qdot) e_j = (c(qdot + s e_j) - c(qdot - s e_j)) / (4 s)` for any `s != 0`; here
    /// `s = max(|qdot|, 1)`. Twelve RNEA sweeps; accurate to rounding (~1e-15 relative to
    /// `|M| (|qdot| + s)`).
    pub fn coriolis_matrix(&self, q: &JointVec<N>, qdot: &JointVec<N>) -> Result<JointMat<N>> {
        finite(q)?;
        finite(qdot)?;
        let locals = self.locals(q);
        let zero = JointVec::<N>::zeros();
        let a0 = Vec3::zeros();
        let s = qdot.norm().max(1.0);
        let mut cols = [JointVec::<N>::zeros(); N];
        for (j, c) in cols.iter_mut().enumerate() {
            let mut e = JointVec::<N>::zeros();
            if let Some(x) = e.get_mut(j) {
                *x = s;
            }
            let plus = self.rnea_locals(&locals, &(qdot + e), &zero, &a0);
            let minus = self.rnea_locals(&locals, &(qdot - e), &zero, &a0);
            *c = (plus - minus) / (4.0 * s);
        }
        Ok(JointMat::<N>::from_columns(&cols))
    }

    /// Gravity torques `g(q)` (N m) = `RNEA(q, 0, 0)` with gravity on; `g = dU/dq` with `U` the
    /// [`potential_energy`](Chain::potential_energy).
    pub fn gravity(&self, q: &JointVec<N>) -> Result<JointVec<N>> {
        self.rnea(
            q,
            &JointVec::<N>::zeros(),
            &JointVec::<N>::zeros(),
            Gravity::On,
        )
    }

    /// Friction torques (docs/method.md §7) `Fv qdot + Fc tanh(qdot/0.01)`, N m, for `qdot` in rad/s.
    pub fn friction(&self, qdot: &JointVec<N>) -> Result<JointVec<N>> {
        finite(qdot)?;
        Ok(self.friction.viscous.component_mul(qdot)
            + self
                .friction
                .coulomb
                .component_mul(&qdot.map(|v| libm::tanh(v / COULOMB_EPS))))
    }

    /// Kinetic energy `1/2 qdot^T M(q) qdot`, J.
    pub fn kinetic_energy(&self, q: &JointVec<N>, qdot: &JointVec<N>) -> Result<f64> {
        finite(qdot)?;
        Ok(0.5 * qdot.dot(&(self.mass_matrix(q)? * qdot)))
    }

    /// Potential energy `U(q) = -g_vec . sum_i (m_i p_i + R_0i h_i)` (J, zero at the base
    /// origin), so that `g(q) = dU/dq`.
    pub fn potential_energy(&self, q: &JointVec<N>) -> Result<f64> {
        let frames = self.link_frames(q)?;
        let mut mc = Vec3::zeros();
        for (b, f) in self.body.iter().zip(frames.iter().skip(1)) {
            mc += f.t * b.mass() + f.r * b.first_moment();
        }
        Ok(-self.gravity.dot(&mc))
    }

    /// Forward dynamics (docs/method.md §7): `qddot = M^-1 (tau - C qdot - g - friction)` (rad/s^2)
    /// for `tau` in N m, by a Cholesky solve. [`Error::NotPositiveDefinite`] if `M(q)` is not
    /// numerically SPD (a Cholesky pivot `L_jj^2 < 1e-13 max_k M_kk`).
    pub fn forward_dynamics(
        &self,
        q: &JointVec<N>,
        qdot: &JointVec<N>,
        tau: &JointVec<N>,
    ) -> Result<JointVec<N>> {
        finite(tau)?;
        let bias = self.inverse_dynamics(q, qdot, &JointVec::<N>::zeros())?;
        let m = self.mass_matrix(q)?;
        let chol = Cholesky::new(m).ok_or(Error::NotPositiveDefinite)?;
        let dmax = m.diagonal().max();
        let lmin = chol.l_dirty().diagonal().min();
        if !(lmin * lmin >= 1e-13 * dmax) {
            return Err(Error::NotPositiveDefinite);
        }
        let qdd = chol.solve(&(tau - bias));
        finite(&qdd)?;
        Ok(qdd)
    }
}

/// Link i's inertial wrench `(F, N)` about the {i} origin in {i} axes (docs/method.md §7):
/// `F = m acc + dw x h + w x (w x h)`, `N = I_o dw + w x I_o w + h x acc`.
#[inline]
fn inertial_wrench(b: &InertialParams, k: &LinkKin) -> (Vec3, Vec3) {
    let h = b.first_moment();
    let io = b.inertia_origin();
    let f = k.acc * b.mass() + k.dw.cross(&h) + k.w.cross(&k.w.cross(&h));
    let n = io * k.dw + k.w.cross(&(io * k.w)) + h.cross(&k.acc);
    (f, n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Vec6;

    #[test]
    fn mass_matrix_matches_rnea_columns() {
        let c = Chain::ur5();
        let q = Vec6::new(0.3, -1.2, 0.8, 0.4, -0.6, 1.1);
        let m = c.mass_matrix(&q).unwrap();
        for j in 0..6 {
            let mut e = Vec6::zeros();
            e[j] = 1.0;
            let col = c.rnea(&q, &Vec6::zeros(), &e, Gravity::Off).unwrap();
            assert!((col - m.column(j)).norm() < 1e-12, "column {j}");
        }
    }

    #[test]
    fn static_gravity_on_a_horizontal_arm() {
        // UR5 at q = 0 is stretched along -x: joint 2 carries the moment of links 2..6
        let c = Chain::ur5();
        let g = c.gravity(&Vec6::zeros()).unwrap();
        assert!(g[0].abs() < 1e-12, "joint 1 axis is vertical: {g}");
        assert!(g[1].abs() > 10.0);
    }

    #[test]
    fn singular_mass_matrix_is_an_error() {
        // all point masses on the joint-1 axis: M_11 = 0
        let mut p = super::super::ur5::params();
        for l in p.links.iter_mut() {
            *l = super::super::LinkInertia::point_mass(0.0, Vec3::zeros());
        }
        let c = Chain::new(&p).unwrap();
        let r = c.forward_dynamics(&Vec6::zeros(), &Vec6::zeros(), &Vec6::zeros());
        assert_eq!(r, Err(Error::NotPositiveDefinite));
    }
}
