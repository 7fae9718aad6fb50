//! Forward kinematics, the flange's geometric Jacobian and `Jdot qdot` (docs/method.md §7, §8).
//!
//! All results are in the base frame b; the flange is frame {N} (DH {6} for the 6-joint arms);
//! twists are `[v; w]` (linear rows first, `v` the velocity of the flange origin in m/s, `w` in
//! rad/s). Generic in the joint count `N`; the `[Pose; 7]` form [`Frames`] is the 6-joint API.

use super::{Chain, JOINTS, Jacobian, JointKind, JointVec};
use crate::error::{Result, finite};
use crate::linalg::cond6;
use crate::pose::Pose;
use crate::{Mat3, Mat6, Vec3, Vec6};

/// The link frames `T_0i`, i = 0..6 ({0} = base b, {6} = flange) returned by
/// [`Chain::forward_kinematics`]: `frames[i].r = R_0i`, `frames[i].t = p_i` (m, in b).
pub type Frames = [Pose; JOINTS + 1];

/// The link frames of an `N`-joint chain: frame {0} (`base`, `T_b0` in the base frame b) and
/// frames {1}..{N} (`links[i - 1]`), each as `(R_bi, p_i)` with `p_i` in m in b. Frame {N} is
/// the flange.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkFrames<const N: usize> {
    /// Frame {0}: `T_b0`.
    pub base: Pose,
    /// Frames {1}..{N}.
    pub links: [Pose; N],
}

impl<const N: usize> LinkFrames<N> {
    /// Frame {i}, i = 0..=N (`None` above N).
    pub fn get(&self, i: usize) -> Option<&Pose> {
        if i == 0 {
            Some(&self.base)
        } else {
            self.links.get(i - 1)
        }
    }

    /// The flange frame {N} (frame {0} for a chain without joints).
    pub fn flange(&self) -> &Pose {
        self.links.last().unwrap_or(&self.base)
    }

    /// Frames {0}..{N} in order.
    pub fn iter(&self) -> impl Iterator<Item = &Pose> + Clone {
        core::iter::once(&self.base).chain(self.links.iter())
    }
}

impl<const N: usize> Chain<N> {
    /// `(R_{i-1,i}, o_i - o_{i-1} in {i-1})` for each joint, no checks.
    #[inline]
    pub(crate) fn locals(&self, q: &JointVec<N>) -> [(Mat3, Vec3); N] {
        let mut out = [(Mat3::identity(), Vec3::zeros()); N];
        for ((o, j), qi) in out.iter_mut().zip(self.joints.iter()).zip(q.iter()) {
            *o = j.local(*qi);
        }
        out
    }

    /// Composes the local transforms into `T_bi` (starting from the base transform `T_b0`), no
    /// checks.
    #[inline]
    pub(crate) fn link_frames_from_locals(&self, locals: &[(Mat3, Vec3); N]) -> LinkFrames<N> {
        let mut links = [Pose::IDENTITY; N];
        let start = if self.base_identity {
            Pose::IDENTITY
        } else {
            self.base
        };
        let mut cur = start;
        for (o, (r, p)) in links.iter_mut().zip(locals.iter()) {
            cur = Pose {
                r: cur.r * r,
                t: cur.r * p + cur.t,
            };
            *o = cur;
        }
        LinkFrames { base: start, links }
    }

    /// Forward kinematics of an `N`-joint chain: frames {0}..{N} (see [`LinkFrames`]) for the
    /// joint variables `q` (rad or m). [`Error::NonFinite`](crate::Error::NonFinite) for a
    /// non-finite `q`.
    pub fn link_frames(&self, q: &JointVec<N>) -> Result<LinkFrames<N>> {
        finite(q)?;
        Ok(self.link_frames_from_locals(&self.locals(q)))
    }

    /// The flange pose `T_bN` (rotation, position in m, base frame b). For the UR5 at `q = 0`
    /// the position is `(-0.81725, -0.19145, -0.00549)` m (docs/method.md §8).
    pub fn flange(&self, q: &JointVec<N>) -> Result<Pose> {
        Ok(*self.link_frames(q)?.flange())
    }

    /// The flange's geometric Jacobian `J(q)` (6 x N) in the base frame b, linear rows first
    /// (docs/method.md §7, §8): column j = `[z_{j-1} x (p_N - p_{j-1}); z_{j-1}]` (revolute) or
    /// `[z_{j-1}; 0]` (prismatic), so that `[v_N; w_N] = J qdot` (m/s of the flange origin;
    /// rad/s).
    pub fn jacobian(&self, q: &JointVec<N>) -> Result<Jacobian<N>> {
        Ok(self.jacobian_of_link_frames(&self.link_frames(q)?))
    }

    /// The flange Jacobian from frames already computed by [`Chain::link_frames`].
    pub fn jacobian_of_link_frames(&self, frames: &LinkFrames<N>) -> Jacobian<N> {
        self.point_jacobian(frames, N)
    }

    /// `J(q) x` (flange twist `[v_N; w_N]` in b, m/s and rad/s, for joint velocities `x`) from
    /// frames already computed by [`Chain::link_frames`], without forming `J`: the columns of
    /// [`Chain::jacobian_of_link_frames`] weighted by `x` and summed in column order, i.e. the
    /// matrix-vector product's result bit for bit.
    pub fn jacobian_mul(&self, frames: &LinkFrames<N>, x: &JointVec<N>) -> Vec6 {
        let pn = frames.flange().t;
        let mut out = Vec6::zeros();
        for ((f, jc), xk) in frames.iter().zip(self.joints.iter()).zip(x.iter()) {
            let z = f.r.column(2).into_owned();
            let col = if jc.kind == JointKind::Prismatic {
                Vec6::new(z.x, z.y, z.z, 0.0, 0.0, 0.0)
            } else {
                let v = z.cross(&(pn - f.t));
                Vec6::new(v.x, v.y, v.z, z.x, z.y, z.z)
            };
            out += col * *xk;
        }
        out
    }

    /// `Jdot(q, qdot) x` (base frame b, linear rows first) from frames already computed by
    /// [`Chain::link_frames`], without forming [`Chain::jacobian_dot`]: its columns weighted by
    /// `x` (same recursion; equal to `jacobian_dot(q, qdot) * x` up to rounding).
    pub fn jacobian_dot_mul(
        &self,
        frames: &LinkFrames<N>,
        qdot: &JointVec<N>,
        x: &JointVec<N>,
    ) -> Vec6 {
        let mut w = [Vec3::zeros(); N];
        let mut v = [Vec3::zeros(); N];
        let (mut wc, mut vc) = (Vec3::zeros(), Vec3::zeros());
        for (((((wi, vi), prev), cur), qd), jc) in w
            .iter_mut()
            .zip(v.iter_mut())
            .zip(frames.iter())
            .zip(frames.links.iter())
            .zip(qdot.iter())
            .zip(self.joints.iter())
        {
            if jc.kind == JointKind::Prismatic {
                vc += wc.cross(&(cur.t - prev.t)) + prev.r.column(2) * *qd;
            } else {
                wc += prev.r.column(2) * *qd;
                vc += wc.cross(&(cur.t - prev.t));
            }
            *wi = wc;
            *vi = vc;
        }
        let pn = frames.flange().t;
        let vn = v.last().copied().unwrap_or(Vec3::zeros());
        let zero = Vec3::zeros();
        let mut out = Vec6::zeros();
        for (((((fj, wj), vj), jc), xj), _) in frames
            .iter()
            .zip(core::iter::once(&zero).chain(w.iter()))
            .zip(core::iter::once(&zero).chain(v.iter()))
            .zip(self.joints.iter())
            .zip(x.iter())
            .zip(0..N)
        {
            let z = fj.r.column(2).into_owned();
            let zd = wj.cross(&z);
            let col = if jc.kind == JointKind::Prismatic {
                Vec6::new(zd.x, zd.y, zd.z, 0.0, 0.0, 0.0)
            } else {
                let lin = zd.cross(&(pn - fj.t)) + z.cross(&(vn - vj));
                Vec6::new(lin.x, lin.y, lin.z, zd.x, zd.y, zd.z)
            };
            out += col * *xj;
        }
        out
    }

    /// Geometric Jacobian of the origin of frame {i} (i = 0..N) in b: column j <= i is
    /// `[z_{j-1} x (p_i - p_{j-1}); z_{j-1}]` (revolute) or `[z_{j-1}; 0]` (prismatic), later
    /// columns are zero.
    pub(crate) fn point_jacobian(&self, frames: &LinkFrames<N>, i: usize) -> Jacobian<N> {
        let pi = frames.get(i).map_or(Vec3::zeros(), |f| f.t);
        let mut j: Jacobian<N> = point_jacobian_of(frames.iter(), &pi, i);
        for (k, (jc, f)) in self.joints.iter().zip(frames.iter()).enumerate().take(i) {
            if jc.kind == JointKind::Prismatic {
                let z = f.r.column(2).into_owned();
                j.set_column(k, &Vec6::new(z.x, z.y, z.z, 0.0, 0.0, 0.0));
            }
        }
        j
    }

    /// `Jdot(q, qdot) qdot` in the base frame b, linear rows first (m/s^2; rad/s^2): the flange
    /// acceleration `[a_N; dw_N]` when `qddot = 0`.
    ///
    /// Computed **analytically** (exact up to rounding) by the forward velocity/acceleration
    /// recursion in b: `dw_i = dw_{i-1} + w_{i-1} x z_{i-1} qdot_i`, `w_i = w_{i-1} + z_{i-1}
    /// qdot_i`, `a_i = a_{i-1} + dw_i x r_i + w_i x (w_i x r_i)` with `r_i = p_i - p_{i-1}`.
    pub fn jdot_qdot(&self, q: &JointVec<N>, qdot: &JointVec<N>) -> Result<Vec6> {
        finite(qdot)?;
        let f = self.link_frames(q)?;
        let (mut w, mut dw, mut a) = (Vec3::zeros(), Vec3::zeros(), Vec3::zeros());
        for (((prev, cur), qd), jc) in f
            .iter()
            .zip(f.links.iter())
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

    /// The time derivative `Jdot(q, qdot)` (6 x N) of [`Chain::jacobian`] (base frame b, linear
    /// rows first; per unit of `qdot`), so that `Jdot x` for any `x` (e.g. `Jdot qdot_r`,
    /// docs/method.md §7 step 5) is a matrix-vector product; `Jdot qdot` equals
    /// [`Chain::jdot_qdot`].
    ///
    /// **Analytic** (exact up to rounding): column j is
    /// `[zdot x (p_N - p_{j-1}) + z_{j-1} x (v_N - v_{j-1}); zdot]` with
    /// `zdot = w_{j-1} x z_{j-1}`, `w_{j-1}` the angular velocity of frame {j-1} and `v_i` the
    /// velocity of the {i} origin (`v_i = v_{i-1} + w_i x (p_i - p_{i-1})`).
    pub fn jacobian_dot(&self, q: &JointVec<N>, qdot: &JointVec<N>) -> Result<Jacobian<N>> {
        finite(qdot)?;
        let f = self.link_frames(q)?;
        // angular velocity w_i and origin velocity v_i of frames {1}..{N} ({0} is at rest)
        let mut w = [Vec3::zeros(); N];
        let mut v = [Vec3::zeros(); N];
        let (mut wc, mut vc) = (Vec3::zeros(), Vec3::zeros());
        for (((((wi, vi), prev), cur), qd), jc) in w
            .iter_mut()
            .zip(v.iter_mut())
            .zip(f.iter())
            .zip(f.links.iter())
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
        let pn = f.flange().t;
        let vn = v.last().copied().unwrap_or(Vec3::zeros());
        let mut cols = [Vec6::zeros(); N];
        let zero = Vec3::zeros();
        for ((((c, fj), wj), vj), jc) in cols
            .iter_mut()
            .zip(f.iter())
            .zip(core::iter::once(&zero).chain(w.iter()))
            .zip(core::iter::once(&zero).chain(v.iter()))
            .zip(self.joints.iter())
        {
            let z = fj.r.column(2).into_owned();
            let zd = wj.cross(&z);
            if jc.kind == JointKind::Prismatic {
                *c = Vec6::new(zd.x, zd.y, zd.z, 0.0, 0.0, 0.0);
                continue;
            }
            let lin = zd.cross(&(pn - fj.t)) + z.cross(&(vn - vj));
            *c = Vec6::new(lin.x, lin.y, lin.z, zd.x, zd.y, zd.z);
        }
        Ok(Jacobian::<N>::from_columns(&cols))
    }
}

impl Chain<JOINTS> {
    /// Forward kinematics (docs/method.md §8): all seven frames `T_0i = A_1(q_1) ... A_i(q_i)`,
    /// i = 0..6, as `(R_0i, p_i)` with `p_i` in m in the base frame b. `q` in rad.
    /// [`Error::NonFinite`](crate::Error::NonFinite) for a non-finite `q`. (Any joint count:
    /// [`Chain::link_frames`].)
    pub fn forward_kinematics(&self, q: &Vec6) -> Result<Frames> {
        Ok(to_frames(&self.link_frames(q)?))
    }

    /// The flange Jacobian from frames already computed by [`Chain::forward_kinematics`]: as
    /// [`jacobian_from_frames`] for revolute joints; a prismatic joint's column is `[z_{j-1}; 0]`.
    pub fn jacobian_of_frames(&self, frames: &Frames) -> Mat6 {
        let pi = frames.last().map_or(Vec3::zeros(), |f| f.t);
        let mut j: Mat6 = point_jacobian_of(frames.iter(), &pi, JOINTS);
        for (k, (jc, f)) in self.joints.iter().zip(frames.iter()).enumerate() {
            if jc.kind == JointKind::Prismatic {
                let z = f.r.column(2).into_owned();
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
}

/// The `[Pose; 7]` form of the frames of a 6-joint chain.
#[inline]
fn to_frames(f: &LinkFrames<JOINTS>) -> Frames {
    let mut out = [Pose::IDENTITY; JOINTS + 1];
    for (o, p) in out.iter_mut().zip(f.iter()) {
        *o = *p;
    }
    out
}

/// The flange Jacobian (docs/method.md §8) from frames already computed by
/// [`Chain::forward_kinematics`]: column j = `[z_{j-1} x (p_6 - p_{j-1}); z_{j-1}]`, base frame b.
/// Revolute joints only; [`Chain::jacobian_of_frames`] handles prismatic joints too.
pub fn jacobian_from_frames(frames: &Frames) -> Mat6 {
    let pi = frames.last().map_or(Vec3::zeros(), |f| f.t);
    point_jacobian_of(frames.iter(), &pi, JOINTS)
}

/// Geometric Jacobian (revolute joints) of the point `pi` (m, in b) moved by joints 1..=i whose
/// frames {0}..{i-1} `frames` yields: column j < i is `[z_j x (pi - p_j); z_j]`, later columns
/// are zero.
#[inline]
fn point_jacobian_of<'a, const N: usize>(
    frames: impl Iterator<Item = &'a Pose>,
    pi: &Vec3,
    i: usize,
) -> Jacobian<N> {
    let mut cols = [Vec6::zeros(); N];
    for (c, f) in cols.iter_mut().zip(frames).take(i) {
        let z = f.r.column(2).into_owned();
        let v = z.cross(&(pi - f.t));
        *c = Vec6::new(v.x, v.y, v.z, z.x, z.y, z.z);
    }
    Jacobian::<N>::from_columns(&cols)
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
    fn jacobian_mul_is_the_matrix_product_bit_for_bit() {
        let c = Chain::ur5();
        for k in 0..50 {
            let t = f64::from(k);
            let q = Vec6::from_fn(|i, _| libm::sin(1.3 * t + i as f64) * 3.0);
            let x = Vec6::from_fn(|i, _| libm::cos(0.7 * t - 2.0 * i as f64) * 2.0);
            let f = c.link_frames(&q).unwrap();
            let a = c.jacobian_mul(&f, &x);
            let b = c.jacobian_of_link_frames(&f) * x;
            assert_eq!(a, b);
            assert!(b.norm() > 0.0);
        }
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
