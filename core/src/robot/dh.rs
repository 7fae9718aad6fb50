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

/// The kind of a joint: what `q_i` moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// `q_i` (rad) turns about `z_{i-1}`.
    Revolute,
    /// `q_i` (m) slides along `z_{i-1}`.
    Prismatic,
}

/// A general joint of the chain: `T_{i-1,i}(q) = M(q + offset) F`, where the motion `M` is
/// `Rz(q + offset)` (revolute, rad) or `Tz(q + offset)` (prismatic, m) about/along `z_{i-1}`, and
/// `F` is a constant rigid transform from link frame {i} to the moved frame.
///
/// A standard DH joint is the special case `F = Tz(d) Tx(a) Rx(alpha)` ([`Joint::from_dh`]);
/// URDF joints and modified DH tables are brought to this form by the std-side readers (vcc-arm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joint {
    /// What the joint variable moves.
    pub kind: JointKind,
    /// Offset added to `q_i` (rad for revolute, m for prismatic).
    pub offset: f64,
    /// The constant part `F` (rotation and translation in m, frame {i} -> moved {i-1}).
    pub fixed: Pose,
}

impl Joint {
    /// The revolute standard-DH joint `j` (`F = Tz(d) Tx(a) Rx(alpha)`).
    pub fn from_dh(j: &DhJoint) -> Self {
        let (sa, ca) = libm::sincos(j.alpha);
        Self {
            kind: JointKind::Revolute,
            offset: j.offset,
            fixed: Pose {
                r: Mat3::new(1.0, 0.0, 0.0, 0.0, ca, -sa, 0.0, sa, ca),
                t: Vec3::new(j.a, 0.0, j.d),
            },
        }
    }

    /// True if every number is finite.
    pub fn is_finite(&self) -> bool {
        self.offset.is_finite()
            && self.fixed.r.iter().all(|x| x.is_finite())
            && self.fixed.t.iter().all(|x| x.is_finite())
    }

    /// The link transform `T_{i-1,i}(q)` for the joint variable `q` (rad or m).
    pub fn transform(&self, q: f64) -> Pose {
        let (r, p) = JointConst::from_joint(self, None).local(q);
        Pose { r, t: p }
    }
}

/// The constant part of a joint, cached for the recursions: the standard-DH fast path (bit-for-bit
/// the arithmetic of the original DH-only chain) or a general transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum FixedPart {
    /// `F = Tz(d) Tx(a) Rx(alpha)` with `sin alpha`, `cos alpha`.
    Dh { sa: f64, ca: f64, a: f64, d: f64 },
    /// Any `F`.
    General { r: Mat3, p: Vec3 },
}

/// The per-joint constants that the recursions need, cached at chain construction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct JointConst {
    pub kind: JointKind,
    pub offset: f64,
    pub fixed: FixedPart,
    /// `o_i - o_{i-1}` in {i} axes at `q + offset = 0` (m); constant for a revolute joint; a
    /// prismatic joint adds `(q + offset) axis`.
    pub p_star: Vec3,
    /// The joint axis `z_{i-1}` in {i} axes (constant).
    pub axis: Vec3,
}

impl JointConst {
    /// From a DH joint: the fast path.
    pub fn from_dh(j: &DhJoint) -> Self {
        let (sa, ca) = libm::sincos(j.alpha);
        Self {
            kind: JointKind::Revolute,
            offset: j.offset,
            fixed: FixedPart::Dh {
                sa,
                ca,
                a: j.a,
                d: j.d,
            },
            p_star: Vec3::new(j.a, j.d * sa, j.d * ca),
            axis: Vec3::new(0.0, sa, ca),
        }
    }

    /// From a general joint (`dh` given: use the fast path with these DH parameters instead).
    pub fn from_joint(j: &Joint, dh: Option<&DhJoint>) -> Self {
        if let (Some(d), JointKind::Revolute) = (dh, j.kind) {
            return Self::from_dh(d);
        }
        let rt = j.fixed.r.transpose();
        Self {
            kind: j.kind,
            offset: j.offset,
            fixed: FixedPart::General {
                r: j.fixed.r,
                p: j.fixed.t,
            },
            p_star: rt * j.fixed.t,
            axis: rt.column(2).into_owned(),
        }
    }

    /// `(R_{i-1,i}, o_i - o_{i-1})` in {i-1} for the joint variable `q` (rad or m).
    #[inline]
    pub fn local(&self, q: f64) -> (Mat3, Vec3) {
        match (self.kind, self.fixed) {
            (JointKind::Revolute, FixedPart::Dh { sa, ca, a, d }) => {
                let (st, ct) = libm::sincos(q + self.offset);
                let r = Mat3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca);
                (r, Vec3::new(a * ct, a * st, d))
            }
            (JointKind::Revolute, FixedPart::General { r, p }) => {
                let rz = crate::so3::rz(q + self.offset);
                (rz * r, rz * p)
            }
            (JointKind::Prismatic, _) => {
                let (r, p) = self.fixed_rp();
                (r, Vec3::new(p.x, p.y, p.z + q + self.offset))
            }
        }
    }

    /// The constant part `F` as `(rotation, translation)`.
    pub fn fixed_rp(&self) -> (Mat3, Vec3) {
        match self.fixed {
            FixedPart::Dh { sa, ca, a, d } => (
                Mat3::new(1.0, 0.0, 0.0, 0.0, ca, -sa, 0.0, sa, ca),
                Vec3::new(a, 0.0, d),
            ),
            FixedPart::General { r, p } => (r, p),
        }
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
