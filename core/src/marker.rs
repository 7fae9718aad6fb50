//! The square target marker (docs/method.md §9, "Target") and its stereo observation: four corners
//! `c1..c4` (c2 is the axis corner) and the centre o as the intersection of the image diagonals
//! (docs/method.md §3 item 10).

use crate::camera::StereoRig;
use crate::error::{Error, Result, finite};
use crate::{Mat3, Vec2, Vec3};

/// Number of marker corners.
pub const CORNERS: usize = 4;

/// A square marker of side `2 * half` (m). In the object frame the corners are
/// `c1 = (+h,-h,0)`, `c2 = (-h,-h,0)` (axis corner), `c3 = (-h,+h,0)`, `c4 = (+h,+h,0)`, so
/// `x_o = c1 - c2`, `y_o = c3 - c2`, and o (the centre) is the origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SquareMarker {
    /// Half the side length `h`, m (0.075 for the reference target).
    pub half: f64,
}

impl Default for SquareMarker {
    fn default() -> Self {
        Self { half: 0.075 }
    }
}

impl SquareMarker {
    /// Corner coordinates in the object frame (m).
    pub fn corners_object(&self) -> [Vec3; CORNERS] {
        let h = self.half;
        [
            Vec3::new(h, -h, 0.0),
            Vec3::new(-h, -h, 0.0),
            Vec3::new(-h, h, 0.0),
            Vec3::new(h, h, 0.0),
        ]
    }

    /// Corner positions in frame 0 for the object pose `(p, R_0o)`: `p + R_0o c_i` (docs/method.md §1).
    pub fn corners(&self, p: &Vec3, r_0o: &Mat3) -> [Vec3; CORNERS] {
        self.corners_object().map(|c| p + r_0o * c)
    }
}

/// Measured pixels (px, as the lenses image them, i.e. distorted) of the four corners in both
/// images, in corner order `c1..c4`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoObservation {
    /// Left-image corners (px).
    pub left: [Vec2; CORNERS],
    /// Right-image corners (px).
    pub right: [Vec2; CORNERS],
}

impl StereoObservation {
    /// Projects a marker at pose `(p, R_0o)` through a rig (noise-free, with lens distortion).
    pub fn project(rig: &StereoRig, marker: &SquareMarker, p: &Vec3, r_0o: &Mat3) -> Result<Self> {
        let c = marker.corners(p, r_0o);
        let mut left = [Vec2::zeros(); CORNERS];
        let mut right = [Vec2::zeros(); CORNERS];
        for ((pt, l), r) in c.iter().zip(left.iter_mut()).zip(right.iter_mut()) {
            *l = rig.left.project(pt)?;
            *r = rig.right.project(pt).map_err(|e| match e {
                Error::BehindCamera { depth, .. } => Error::BehindCamera { camera: 1, depth },
                other => other,
            })?;
        }
        Ok(Self { left, right })
    }

    /// Returns [`Error::NonFinite`] unless every pixel is finite.
    pub fn check_finite(&self) -> Result<()> {
        for p in self.left.iter().chain(self.right.iter()) {
            finite(p)?;
        }
        Ok(())
    }
}

/// Intersection of the diagonals `c1-c3` and `c2-c4` of a quadrilateral (px): the image of the
/// square's centre, exact under any projective map (docs/method.md §3 item 10).
/// [`Error::DegenerateFrame`] if the diagonals are parallel.
pub fn diagonal_intersection(c: &[Vec2; CORNERS]) -> Result<Vec2> {
    let h = |p: &Vec2| Vec3::new(p.x, p.y, 1.0);
    let [c1, c2, c3, c4] = c;
    let d1 = h(c1).cross(&h(c3));
    let d2 = h(c2).cross(&h(c4));
    let x = d1.cross(&d2);
    let scale = d1.norm() * d2.norm();
    if !(x.z.abs() > 1e-12 * scale) {
        return Err(Error::DegenerateFrame);
    }
    Ok(Vec2::new(x.x / x.z, x.y / x.z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagonals_of_a_square() {
        let c = [
            Vec2::new(10.0, 0.0),
            Vec2::new(0.0, 0.0),
            Vec2::new(0.0, 10.0),
            Vec2::new(10.0, 10.0),
        ];
        assert!((diagonal_intersection(&c).unwrap() - Vec2::new(5.0, 5.0)).norm() < 1e-12);
        let degenerate = [Vec2::new(1.0, 1.0); 4];
        assert_eq!(
            diagonal_intersection(&degenerate),
            Err(Error::DegenerateFrame)
        );
    }
}
