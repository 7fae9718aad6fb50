//! Rigid transforms between frames (docs/method.md §1).

use crate::error::{Result, finite};
use crate::so3::check_rotation;
use crate::{Mat3, Vec3};

/// A rigid transform `T_ab`: maps coordinates in frame b to frame a, `p_a = r p_b + t`.
///
/// The task-frame transform of docs/method.md §1 is `T_0W` (`p_0 = R_0W p_W + t_0W`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Rotation `R_ab` (columns = axes of b in a).
    pub r: Mat3,
    /// Translation `t_ab` in m, in frame a.
    pub t: Vec3,
}

impl Pose {
    /// The identity transform.
    pub const IDENTITY: Pose = Pose {
        r: Mat3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        t: Vec3::new(0.0, 0.0, 0.0),
    };

    /// Builds a transform, checking that `r` is a rotation (tolerance 1e-6) and `t` is finite.
    pub fn new(r: Mat3, t: Vec3) -> Result<Self> {
        check_rotation(&r, 1e-6)?;
        finite(&t)?;
        Ok(Self { r, t })
    }

    /// Maps a point from frame b to frame a.
    pub fn apply(&self, p: &Vec3) -> Vec3 {
        self.r * p + self.t
    }

    /// The inverse transform `T_ba`.
    pub fn inverse(&self) -> Pose {
        let rt = self.r.transpose();
        Pose {
            r: rt,
            t: -(rt * self.t),
        }
    }

    /// Composition `self * other` (`T_ab T_bc = T_ac`).
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            r: self.r * other.r,
            t: self.r * other.t + self.t,
        }
    }
}
