//! Standard Denavit-Hartenberg joints (docs/method.md §8): the transform from DH frame {i} to {i-1} is
//! `A_i(q_i) = Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)` (revolute joint i turns about
//! `z_{i-1}`).

use crate::pose::Pose;
use crate::{Mat3, Vec3};

/// Standard DH parameters of one revolute joint (docs/method.md §8).
///
/// `A_i = Rz(q_i + offset) Tz(d) Tx(a) Rx(alpha)` maps coordinates in DH frame {i} to {i-1}.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhJoint {
    /// Offset along `z_{i-1}`, m.
    pub d: f64,
    /// Length along `x_i` (the common normal), m.
    pub a: f64,
    /// Twist about `x_i`, rad.
    pub alpha: f64,
    /// Joint-angle offset added to `q_i`, rad (0 for the UR5).
    pub offset: f64,
}

impl DhJoint {
    /// A joint from `(d, a, alpha, offset)` in (m, m, rad, rad).
    pub const fn new(d: f64, a: f64, alpha: f64, offset: f64) -> Self {
        Self {
            d,
            a,
            alpha,
            offset,
        }
    }

    /// True if all four parameters are finite.
    pub fn is_finite(&self) -> bool {
        self.d.is_finite()
            && self.a.is_finite()
            && self.alpha.is_finite()
            && self.offset.is_finite()
    }

    /// The link transform `T_{i-1,i} = A_i(q)` for a joint angle `q` (rad): rotation
    /// `Rz(q + offset) Rx(alpha)` and translation `(a cos th, a sin th, d)` m in {i-1}.
    pub fn transform(&self, q: f64) -> Pose {
        let (r, p) = JointConst::from_dh(self).local(q);
        Pose { r, t: p }
    }
}

/// The per-joint constants that the recursions need, cached at chain construction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct JointConst {
    /// `sin alpha`, `cos alpha`.
    pub sa: f64,
    pub ca: f64,
    pub d: f64,
    pub a: f64,
    pub offset: f64,
    /// `o_i - o_{i-1}` in {i} axes: `(a, d sin alpha, d cos alpha)` m (constant).
    pub p_star: Vec3,
    /// The joint axis `z_{i-1}` in {i} axes: `(0, sin alpha, cos alpha)`.
    pub axis: Vec3,
}

impl JointConst {
    pub fn from_dh(j: &DhJoint) -> Self {
        let (sa, ca) = libm::sincos(j.alpha);
        Self {
            sa,
            ca,
            d: j.d,
            a: j.a,
            offset: j.offset,
            p_star: Vec3::new(j.a, j.d * sa, j.d * ca),
            axis: Vec3::new(0.0, sa, ca),
        }
    }

    /// `(R_{i-1,i}, o_i - o_{i-1})` in {i-1} for the joint angle `q` (rad).
    #[inline]
    pub fn local(&self, q: f64) -> (Mat3, Vec3) {
        let (st, ct) = libm::sincos(q + self.offset);
        let (sa, ca) = (self.sa, self.ca);
        let r = Mat3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca);
        (r, Vec3::new(self.a * ct, self.a * st, self.d))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::so3::{rx, rz};

    #[test]
    fn transform_is_the_dh_product() {
        let j = DhJoint::new(0.3, -0.2, 0.7, 0.25);
        let q = -1.1;
        let t = j.transform(q);
        // Rz(q + offset) Tz(d) Tx(a) Rx(alpha)
        let r = rz(q + 0.25) * rx(0.7);
        let p = rz(q + 0.25) * Vec3::new(-0.2, 0.0, 0.3);
        assert!((t.r - r).abs().max() < 1e-15);
        assert!((t.t - p).norm() < 1e-15);
        let c = JointConst::from_dh(&j);
        assert!((t.r.transpose() * t.t - c.p_star).norm() < 1e-15);
        assert!((t.r.transpose() * Vec3::z() - c.axis).norm() < 1e-15);
    }
}
