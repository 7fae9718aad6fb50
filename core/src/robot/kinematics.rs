//! Forward kinematics, the flange's geometric Jacobian and `Jdot qdot` (docs/method.md §7, §8).
//!
//! All results are in the base frame b = DH {0}; the flange is DH {6}; twists are
//! `[v; w]` (linear rows first, `v` the velocity of the {6} origin in m/s, `w` in rad/s).

use super::{Chain, JOINTS, JointKind};
use crate::error::{Result, finite};
use crate::linalg::cond6;
use crate::pose::Pose;
use crate::{Mat3, Mat6, Vec3, Vec6};

/// The link frames `T_0i`, i = 0..6 ({0} = base b, {6} = flange) returned by
/// [`Chain::forward_kinematics`]: `frames[i].r = R_0i`, `frames[i].t = p_i` (m, in b).
pub type Frames = [Pose; JOINTS + 1];

impl Chain {
    /// `(R_{i-1,i}, o_i - o_{i-1} in {i-1})` for each joint, no checks.
    #[inline]
    pub(crate) fn locals(&self, q: &Vec6) -> [(Mat3, Vec3); JOINTS] {
        let mut out = [(Mat3::identity(), Vec3::zeros()); JOINTS];
        for ((o, j), qi) in out.iter_mut().zip(self.joints.iter()).zip(q.iter()) {
            *o = j.local(*qi);
        }
        out
    }

    /// Composes the local transforms into `T_bi` (starting from the base transform `T_b0`), no
    /// checks.
    #[inline]
    pub(crate) fn frames_from_locals(&self, locals: &[(Mat3, Vec3); JOINTS]) -> Frames {
        let mut out = [Pose::IDENTITY; JOINTS + 1];
        if self.base_identity {
            return Self::compose_locals(out, Pose::IDENTITY, locals);
        }
        if let Some(o) = out.first_mut() {
            *o = self.base;
        }
        Self::compose_locals(out, self.base, locals)
    }

    #[inline]
    fn compose_locals(mut out: Frames, start: Pose, locals: &[(Mat3, Vec3); JOINTS]) -> Frames {
        let mut cur = start;
        for (o, (r, p)) in out.iter_mut().skip(1).zip(locals.iter()) {
            cur = Pose {
                r: cur.r * r,
                t: cur.r * p + cur.t,
            };
            *o = cur;
        }
        out
    }

    /// Forward kinematics (docs/method.md §8): all seven frames `T_0i = A_1(q_1) ... A_i(q_i)`,
    /// i = 0..6, as `(R_0i, p_i)` with `p_i` in m in the base frame b. `q` in rad.
    /// [`Error::NonFinite`](crate::Error::NonFinite) for a non-finite `q`.
    pub fn forward_kinematics(&self, q: &Vec6) -> Result<Frames> {
        finite(q)?;
        Ok(self.frames_from_locals(&self.locals(q)))
    }

    /// The flange pose `T_06` (`R_06`, `p_6` in m, base frame b). For the UR5 at `q = 0` the
    /// position is `(-0.81725, -0.19145, -0.00549)` m (docs/method.md §8).
    pub fn flange(&self, q: &Vec6) -> Result<Pose> {
        let f = self.forward_kinematics(q)?;
        Ok(f.last().copied().unwrap_or(Pose::IDENTITY))
    }

    /// The flange's geometric Jacobian `J(q)` in the base frame b, linear rows first
    /// (docs/method.md §7, §8): column j = `[z_{j-1} x (p_6 - p_{j-1}); z_{j-1}]`, so that
    /// `[v_6; w_6] = J qdot` (m/s of the {6} origin; rad/s).
    pub fn jacobian(&self, q: &Vec6) -> Result<Mat6> {
        Ok(self.jacobian_of_frames(&self.forward_kinematics(q)?))
    }

    /// The flange Jacobian from frames already computed by [`Chain::forward_kinematics`]: as
    /// [`jacobian_from_frames`] for revolute joints; a prismatic joint's column is `[z_{j-1}; 0]`.
    pub fn jacobian_of_frames(&self, frames: &Frames) -> Mat6 {
        self.point_jacobian(frames, JOINTS)
    }

    /// Geometric Jacobian of the origin of frame {i} (i = 0..6) in b: column j <= i is
    /// `[z_{j-1} x (p_i - p_{j-1}); z_{j-1}]` (revolute) or `[z_{j-1}; 0]` (prismatic), later
    /// columns are zero.
    pub(crate) fn point_jacobian(&self, frames: &Frames, i: usize) -> Mat6 {
        let mut j = point_jacobian(frames, i);
        for (k, jc) in self.joints.iter().enumerate().take(i) {
            if jc.kind == JointKind::Prismatic {
                let z = frames
                    .get(k)
                    .map_or(Vec3::z(), |f| f.r.column(2).into_owned());
                j.set_column(k, &Vec6::new(z.x, z.y, z.z, 0.0, 0.0, 0.0));
            }
        }
        j
    }

    /// 2-norm condition number of [`Chain::jacobian`] (dimensionless, but mixing m and rad:
    /// docs/method.md §7 refuses `cond > 1e4`). Uses [`crate::linalg::cond6`].
    pub fn jacobian_cond(&self, q: &Vec6) -> Result<f64> {
        cond6(&self.jacobian(q)?)
    }

    /// `Jdot(q, qdot) qdot` in the base frame b, linear rows first (m/s^2; rad/s^2): the flange
    /// acceleration `[a_6; dw_6]` when `qddot = 0`.
    ///
    /// Computed **analytically** (exact up to rounding) by the forward velocity/acceleration
    /// recursion in b: `dw_i = dw_{i-1} + w_{i-1} x z_{i-1} qdot_i`, `w_i = w_{i-1} + z_{i-1}
    /// qdot_i`, `a_i = a_{i-1} + dw_i x r_i + w_i x (w_i x r_i)` with `r_i = p_i - p_{i-1}`.
    pub fn jdot_qdot(&self, q: &Vec6, qdot: &Vec6) -> Result<Vec6> {
        finite(qdot)?;
        let f = self.forward_kinematics(q)?;
        let (mut w, mut dw, mut a) = (Vec3::zeros(), Vec3::zeros(), Vec3::zeros());
        for (((prev, cur), qd), jc) in f
            .iter()
            .zip(f.iter().skip(1))
            .zip(qdot.iter())
            .zip(self.joints.iter())
        {
            let z = prev.r.column(2).into_owned();
            let r = cur.t - prev.t;
            if jc.kind == JointKind::Prismatic {
                // w, dw unchanged; Coriolis term of the sliding joint
                a += dw.cross(&r) + w.cross(&w.cross(&r)) + w.cross(&z) * (2.0 * *qd);
                continue;
            }
            dw += w.cross(&z) * *qd;
            w += z * *qd;
            a += dw.cross(&r) + w.cross(&w.cross(&r));
        }
        Ok(Vec6::new(a.x, a.y, a.z, dw.x, dw.y, dw.z))
    }

    /// The time derivative `Jdot(q, qdot)` of [`Chain::jacobian`] (base frame b, linear rows
    /// first; per unit of `qdot`), so that `Jdot x` for any `x` (e.g. `Jdot qdot_r`, docs/method.md
    /// §7 step 5) is a matrix-vector product; `Jdot qdot` equals [`Chain::jdot_qdot`].
    ///
    /// **Analytic** (exact up to rounding): column j is
    /// `[zdot x (p_6 - p_{j-1}) + z_{j-1} x (v_6 - v_{j-1}); zdot]` with
    /// `zdot = w_{j-1} x z_{j-1}`, `w_{j-1}` the angular velocity of frame {j-1} and `v_i` the
    /// velocity of the {i} origin (`v_i = v_{i-1} + w_i x (p_i - p_{i-1})`).
    pub fn jacobian_dot(&self, q: &Vec6, qdot: &Vec6) -> Result<Mat6> {
        finite(qdot)?;
        let f = self.forward_kinematics(q)?;
        // angular velocity w_i and origin velocity v_i of frames {0}..{6}
        let mut w = [Vec3::zeros(); JOINTS + 1];
        let mut v = [Vec3::zeros(); JOINTS + 1];
        let (mut wc, mut vc) = (Vec3::zeros(), Vec3::zeros());
        for (((((wi, vi), prev), cur), qd), jc) in w
            .iter_mut()
            .zip(v.iter_mut())
            .skip(1)
            .zip(f.iter())
            .zip(f.iter().skip(1))
            .zip(qdot.iter())
            .zip(self.joints.iter())
        {
            if jc.kind == JointKind::Prismatic {
                vc += wc.cross(&(cur.t - prev.t)) + prev.r.column(2) * *qd;
                *wi = wc;
                *vi = vc;
                continue;
            }
            wc += prev.r.column(2) * *qd;
            vc += wc.cross(&(cur.t - prev.t));
            *wi = wc;
            *vi = vc;
        }
        let p6 = f.last().map_or(Vec3::zeros(), |x| x.t);
        let v6 = v.last().copied().unwrap_or(Vec3::zeros());
        let mut cols = [Vec6::zeros(); JOINTS];
        for ((((c, fj), wj), vj), jc) in cols
            .iter_mut()
            .zip(f.iter())
            .zip(w.iter())
            .zip(v.iter())
            .zip(self.joints.iter())
        {
            let z = fj.r.column(2).into_owned();
            let zd = wj.cross(&z);
            if jc.kind == JointKind::Prismatic {
                *c = Vec6::new(zd.x, zd.y, zd.z, 0.0, 0.0, 0.0);
                continue;
            }
            let lin = zd.cross(&(p6 - fj.t)) + z.cross(&(v6 - vj));
            *c = Vec6::new(lin.x, lin.y, lin.z, zd.x, zd.y, zd.z);
        }
        Ok(Mat6::from_columns(&cols))
    }
}

/// The flange Jacobian (docs/method.md §8) from frames already computed by
/// [`Chain::forward_kinematics`]: column j = `[z_{j-1} x (p_6 - p_{j-1}); z_{j-1}]`, base frame b.
/// Revolute joints only; [`Chain::jacobian_of_frames`] handles prismatic joints too.
pub fn jacobian_from_frames(frames: &Frames) -> Mat6 {
    point_jacobian(frames, JOINTS)
}

/// Geometric Jacobian of the origin of frame {i} (i = 0..6) in b: column j <= i is
/// `[z_{j-1} x (p_i - p_{j-1}); z_{j-1}]`, later columns are zero.
pub(crate) fn point_jacobian(frames: &Frames, i: usize) -> Mat6 {
    let pi = frames.get(i).map_or(Vec3::zeros(), |f| f.t);
    let mut cols = [Vec6::zeros(); JOINTS];
    for (c, f) in cols.iter_mut().zip(frames.iter()).take(i) {
        let z = f.r.column(2).into_owned();
        let v = z.cross(&(pi - f.t));
        *c = Vec6::new(v.x, v.y, v.z, z.x, z.y, z.z);
    }
    Mat6::from_columns(&cols)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ur5_flange_at_zero() {
        let c = Chain::ur5();
        let p = c.flange(&Vec6::zeros()).unwrap().t;
        assert!(
            (p - Vec3::new(-0.81725, -0.19145, -0.00549)).norm() < 1e-5,
            "{p}"
        );
        let j = c.jacobian(&Vec6::zeros()).unwrap();
        // joint 1 turns about z0: its angular column is (0, 0, 1)
        assert!((j.fixed_view::<3, 1>(3, 0) - Vec3::z()).norm() < 1e-15);
    }

    #[test]
    fn nan_is_an_error() {
        let c = Chain::ur5();
        let mut q = Vec6::zeros();
        q[2] = f64::NAN;
        assert_eq!(c.jacobian(&q), Err(crate::Error::NonFinite));
        assert_eq!(
            c.jacobian_dot(&q, &Vec6::zeros()),
            Err(crate::Error::NonFinite)
        );
        assert_eq!(
            c.jdot_qdot(&Vec6::zeros(), &q),
            Err(crate::Error::NonFinite)
        );
    }
}
