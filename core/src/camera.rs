//! Pinhole cameras with skew, Brown-Conrady distortion and stereo rigs (docs/method.md §1, §2.5;
//! paper eqs 2-3).
//!
//! A [`Camera`] has centre `c_c` (m, frame 0) and rotation `R_c0` whose rows are the camera axes in
//! frame 0 (x right, y down, z forward), so `p_c = R_c0 (p - c_c)`.

use crate::error::{Error, Result, finite};
use crate::so3::check_rotation;
use crate::{Mat3, Vec2, Vec3};

/// Smallest depth (m) at which [`Camera::project`] still projects; below it the point is
/// reported behind the camera. Validity margins for control are larger (see `vcc::Limits`).
pub const PROJECTION_MIN_DEPTH: f64 = 1e-9;

/// Pinhole intrinsics `K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]` (px), docs/method.md §1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x, px.
    pub fx: f64,
    /// Focal length along y, px.
    pub fy: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// Skew `s`, px (0 for ordinary webcams).
    pub skew: f64,
}

impl Intrinsics {
    /// Builds intrinsics; [`Error::NonFinite`] for non-finite values and
    /// [`Error::InvalidParameter`] unless `fx > 0` and `fy > 0`.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, skew: f64) -> Result<Self> {
        if ![fx, fy, cx, cy, skew].iter().all(|v| v.is_finite()) {
            return Err(Error::NonFinite);
        }
        if fx <= 0.0 || fy <= 0.0 {
            return Err(Error::InvalidParameter);
        }
        Ok(Self {
            fx,
            fy,
            cx,
            cy,
            skew,
        })
    }

    /// The matrix `K`.
    pub fn matrix(&self) -> Mat3 {
        Mat3::new(
            self.fx, self.skew, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0,
        )
    }

    /// The inverse `K^-1` (closed form; `K` is upper triangular).
    pub fn inverse_matrix(&self) -> Mat3 {
        let (fx, fy, s, cx, cy) = (self.fx, self.fy, self.skew, self.cx, self.cy);
        Mat3::new(
            1.0 / fx,
            -s / (fx * fy),
            (s * cy - cx * fy) / (fx * fy),
            0.0,
            1.0 / fy,
            -cy / fy,
            0.0,
            0.0,
            1.0,
        )
    }

    /// Pixel `(u, v)` (px) of normalised coordinates `(x, y) = (X/Z, Y/Z)`:
    /// `u = fx x + s y + cx`, `v = fy y + cy`.
    pub fn to_pixel(&self, n: &Vec2) -> Vec2 {
        Vec2::new(
            self.fx * n.x + self.skew * n.y + self.cx,
            self.fy * n.y + self.cy,
        )
    }

    /// Normalised coordinates of a pixel (inverse of [`Intrinsics::to_pixel`]).
    pub fn to_normalized(&self, px: &Vec2) -> Vec2 {
        let y = (px.y - self.cy) / self.fy;
        Vec2::new((px.x - self.cx - self.skew * y) / self.fx, y)
    }
}

/// Brown-Conrady lens distortion in OpenCV order `(k1, k2, p1, p2, k3)` on normalised coordinates
/// (docs/method.md §2.5).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    /// Radial coefficient of `r^2`.
    pub k1: f64,
    /// Radial coefficient of `r^4`.
    pub k2: f64,
    /// First tangential coefficient.
    pub p1: f64,
    /// Second tangential coefficient.
    pub p2: f64,
    /// Radial coefficient of `r^6`.
    pub k3: f64,
}

/// Iteration budget of [`Distortion::undistort`] (docs/method.md §2.5).
pub const UNDISTORT_MAX_ITER: usize = 20;
/// Step size below which [`Distortion::undistort`] stops (normalised units).
pub const UNDISTORT_TOL: f64 = 1e-12;

impl Distortion {
    /// No distortion.
    pub const NONE: Distortion = Distortion {
        k1: 0.0,
        k2: 0.0,
        p1: 0.0,
        p2: 0.0,
        k3: 0.0,
    };

    /// True if every coefficient is zero (then undistortion is the identity).
    pub fn is_none(&self) -> bool {
        *self == Self::NONE
    }

    fn parts(&self, x: f64, y: f64) -> (f64, f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let dx = 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let dy = self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (radial, dx, dy)
    }

    /// Distorts normalised coordinates: `x_d = x radial + dx`, `y_d = y radial + dy`.
    pub fn distort(&self, n: &Vec2) -> Vec2 {
        let (radial, dx, dy) = self.parts(n.x, n.y);
        Vec2::new(n.x * radial + dx, n.y * radial + dy)
    }

    /// Inverts [`Distortion::distort`] by the fixed point `x <- (x_d - dx(x)) / radial(x)`, starting
    /// from `x_d`, at most [`UNDISTORT_MAX_ITER`] iterations or until a step below
    /// [`UNDISTORT_TOL`]. Returns [`Error::UndistortionDiverged`] if it does not converge.
    pub fn undistort(&self, d: &Vec2) -> Result<Vec2> {
        finite(d)?;
        if self.is_none() {
            return Ok(*d);
        }
        let mut x = *d;
        for _ in 0..UNDISTORT_MAX_ITER {
            let (radial, dx, dy) = self.parts(x.x, x.y);
            if !(radial.is_finite() && radial.abs() > 1e-12) {
                return Err(Error::UndistortionDiverged);
            }
            let next = Vec2::new((d.x - dx) / radial, (d.y - dy) / radial);
            let step = (next - x).norm();
            x = next;
            if !step.is_finite() {
                return Err(Error::UndistortionDiverged);
            }
            if step < UNDISTORT_TOL {
                return Ok(x);
            }
        }
        // Accept the last iterate only if it reproduces the input to a tight tolerance.
        if (self.distort(&x) - d).norm() < 1e-9 {
            Ok(x)
        } else {
            Err(Error::UndistortionDiverged)
        }
    }
}

/// A calibrated camera: intrinsics, distortion, pose in frame 0 and image size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Pinhole intrinsics (px).
    pub intrinsics: Intrinsics,
    /// Lens distortion (normalised coordinates).
    pub distortion: Distortion,
    /// `R_c0`: rows are the camera axes in frame 0.
    pub r_c0: Mat3,
    /// Camera centre `c_c` in frame 0, m.
    pub centre: Vec3,
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
}

impl Camera {
    /// Builds a camera, checking that `r_c0` is a rotation (tolerance 1e-6), `centre` is finite and
    /// the image is non-empty.
    pub fn new(
        intrinsics: Intrinsics,
        distortion: Distortion,
        r_c0: Mat3,
        centre: Vec3,
        width: u32,
        height: u32,
    ) -> Result<Self> {
        check_rotation(&r_c0, 1e-6)?;
        finite(&centre)?;
        let d = [
            distortion.k1,
            distortion.k2,
            distortion.p1,
            distortion.p2,
            distortion.k3,
        ];
        if !d.iter().all(|v| v.is_finite()) {
            return Err(Error::NonFinite);
        }
        if width == 0 || height == 0 {
            return Err(Error::InvalidParameter);
        }
        Ok(Self {
            intrinsics,
            distortion,
            r_c0,
            centre,
            width,
            height,
        })
    }

    /// Coordinates of a frame-0 point in this camera's frame, `p_c = R_c0 (p - c_c)` (m).
    pub fn to_camera(&self, p: &Vec3) -> Vec3 {
        self.r_c0 * (p - self.centre)
    }

    /// Depth `Z` (m) of a frame-0 point along the optical axis.
    pub fn depth(&self, p: &Vec3) -> f64 {
        self.r_c0.row(2).transpose().dot(&(p - self.centre))
    }

    /// Ideal (undistorted) pixel of a frame-0 point (paper eqs 2-3). [`Error::BehindCamera`] if its
    /// depth is below [`PROJECTION_MIN_DEPTH`]; `camera_id` labels the error (0 left, 1 right).
    pub fn project_ideal_labelled(&self, p: &Vec3, camera_id: u8) -> Result<Vec2> {
        finite(p)?;
        let pc = self.to_camera(p);
        if !(pc.z > PROJECTION_MIN_DEPTH) {
            return Err(Error::BehindCamera {
                camera: camera_id,
                depth: pc.z,
            });
        }
        Ok(self
            .intrinsics
            .to_pixel(&Vec2::new(pc.x / pc.z, pc.y / pc.z)))
    }

    /// Ideal (undistorted) pixel of a frame-0 point; see [`Camera::project_ideal_labelled`].
    pub fn project_ideal(&self, p: &Vec3) -> Result<Vec2> {
        self.project_ideal_labelled(p, 0)
    }

    /// Pixel as the real, distorting lens images a frame-0 point.
    pub fn project(&self, p: &Vec3) -> Result<Vec2> {
        finite(p)?;
        let pc = self.to_camera(p);
        if !(pc.z > PROJECTION_MIN_DEPTH) {
            return Err(Error::BehindCamera {
                camera: 0,
                depth: pc.z,
            });
        }
        let n = self
            .distortion
            .distort(&Vec2::new(pc.x / pc.z, pc.y / pc.z));
        Ok(self.intrinsics.to_pixel(&n))
    }

    /// Maps a measured (distorted) pixel to the ideal pixel with the same `K` (docs/method.md §2.5).
    pub fn undistort_pixel(&self, px: &Vec2) -> Result<Vec2> {
        finite(px)?;
        if self.distortion.is_none() {
            return Ok(*px);
        }
        let n = self
            .distortion
            .undistort(&self.intrinsics.to_normalized(px))?;
        Ok(self.intrinsics.to_pixel(&n))
    }

    /// Back-projection: the frame-0 direction `m = R_c0^T K^-1 (u, v, 1)^T` of an ideal pixel,
    /// scaled so that its depth component is 1 (`z_c . m = 1`, docs/method.md §2.3). A point on the
    /// ray is `c_c + Z m` for depth `Z`.
    pub fn ray(&self, px_ideal: &Vec2) -> Vec3 {
        let n = self.intrinsics.to_normalized(px_ideal);
        self.r_c0.transpose() * Vec3::new(n.x, n.y, 1.0)
    }

    /// True if the pixel lies in `[margin, width - margin] x [margin, height - margin]`.
    pub fn in_image(&self, px: &Vec2, margin: f64) -> bool {
        px.x >= margin
            && px.y >= margin
            && px.x <= f64::from(self.width) - margin
            && px.y <= f64::from(self.height) - margin
    }
}

/// `R_c0` of a camera at `c` looking at `t` (docs/method.md §9): `z = n(t - c)`,
/// `y = n(d - (d.z) z)` with `d = (0, 1, 0)`, `x = y x z`, rows `[x; y; z]`.
/// [`Error::InvalidParameter`] if `t = c` or the view direction is vertical.
pub fn look_at(c: &Vec3, t: &Vec3) -> Result<Mat3> {
    finite(c)?;
    finite(t)?;
    let dz = t - c;
    let n = dz.norm();
    if n < 1e-12 {
        return Err(Error::InvalidParameter);
    }
    let z = dz / n;
    let d = Vec3::new(0.0, 1.0, 0.0);
    let y0 = d - z * d.dot(&z);
    let ny = y0.norm();
    if ny < 1e-9 {
        return Err(Error::InvalidParameter);
    }
    let y = y0 / ny;
    let x = y.cross(&z);
    Ok(Mat3::from_rows(&[
        x.transpose(),
        y.transpose(),
        z.transpose(),
    ]))
}

/// A calibrated stereo pair, both cameras expressed in frame 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoRig {
    /// The left camera (the VCC model's reference camera).
    pub left: Camera,
    /// The right camera (re-projected into the virtual camera).
    pub right: Camera,
}

impl StereoRig {
    /// A rig from two cameras; [`Error::InvalidParameter`] if the centres coincide (< 1 mm).
    pub fn new(left: Camera, right: Camera) -> Result<Self> {
        if (left.centre - right.centre).norm() < 1e-3 {
            return Err(Error::InvalidParameter);
        }
        Ok(Self { left, right })
    }

    /// A rig from OpenCV `stereoCalibrate` output `(R, T)` with `p_r = R p_l + T` (m), placed so
    /// that the left camera has rotation `r_l0` and centre `c_l` in frame 0 (docs/method.md §1):
    /// `R_r0 = R R_l0`, `c_r = c_l - R_l0^T R^T T`. Use `Mat3::identity()`, `Vec3::zeros()` for
    /// frame 0 = the left camera frame.
    #[allow(clippy::too_many_arguments)]
    pub fn from_opencv(
        left_intrinsics: Intrinsics,
        left_distortion: Distortion,
        right_intrinsics: Intrinsics,
        right_distortion: Distortion,
        r: &Mat3,
        t: &Vec3,
        size: (u32, u32),
        r_l0: &Mat3,
        c_l: &Vec3,
    ) -> Result<Self> {
        check_rotation(r, 1e-6)?;
        finite(t)?;
        let left = Camera::new(
            left_intrinsics,
            left_distortion,
            *r_l0,
            *c_l,
            size.0,
            size.1,
        )?;
        let r_r0 = r * r_l0;
        let c_r = c_l - r_l0.transpose() * r.transpose() * t;
        let right = Camera::new(
            right_intrinsics,
            right_distortion,
            r_r0,
            c_r,
            size.0,
            size.1,
        )?;
        Self::new(left, right)
    }

    /// The OpenCV `(R, T)` of this rig (`p_r = R p_l + T`): `R = R_r0 R_l0^T`,
    /// `T = -R R_l0 (c_r - c_l)`.
    pub fn to_opencv(&self) -> (Mat3, Vec3) {
        let r = self.right.r_c0 * self.left.r_c0.transpose();
        let t = -(r * self.left.r_c0 * (self.right.centre - self.left.centre));
        (r, t)
    }

    /// The baseline `b = R_l0 (c_r - c_l)`: the right centre in left-camera coordinates (m).
    pub fn baseline_left(&self) -> Vec3 {
        self.left.r_c0 * (self.right.centre - self.left.centre)
    }

    /// Midpoint triangulation of two ideal pixels (docs/method.md §5): the midpoint of the common
    /// perpendicular of the two rays. [`Error::ParallelRays`] if the rays are parallel.
    pub fn triangulate_midpoint(&self, left_px: &Vec2, right_px: &Vec2) -> Result<Vec3> {
        finite(left_px)?;
        finite(right_px)?;
        let d1 = self.left.ray(left_px).normalize();
        let d2 = self.right.ray(right_px).normalize();
        let w0 = self.left.centre - self.right.centre;
        let b = d1.dot(&d2);
        let d = d1.dot(&w0);
        let e = d2.dot(&w0);
        let den = 1.0 - b * b;
        if den < 1e-12 {
            return Err(Error::ParallelRays);
        }
        let s = (b * e - d) / den;
        let t = (e - b * d) / den;
        Ok(((self.left.centre + d1 * s) + (self.right.centre + d2 * t)) * 0.5)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera::new(
            Intrinsics::new(600.0, 590.0, 320.0, 240.0, 1.5).unwrap(),
            Distortion {
                k1: -0.2,
                k2: 0.05,
                p1: 0.001,
                p2: -0.0005,
                k3: 0.01,
            },
            crate::so3::ry(0.2) * crate::so3::rx(-0.1),
            Vec3::new(0.1, -0.2, -1.0),
            640,
            480,
        )
        .unwrap()
    }

    #[test]
    fn k_inverse_is_inverse() {
        let k = cam().intrinsics;
        assert!(
            (k.matrix() * k.inverse_matrix() - Mat3::identity())
                .abs()
                .max()
                < 1e-12
        );
        let px = Vec2::new(100.0, 400.0);
        assert!((k.to_pixel(&k.to_normalized(&px)) - px).norm() < 1e-10);
    }

    #[test]
    fn undistort_inverts_distort() {
        let c = cam();
        for &(x, y) in &[(0.0, 0.0), (0.3, -0.2), (-0.4, 0.35), (0.5, 0.4)] {
            let n = Vec2::new(x, y);
            let back = c.distortion.undistort(&c.distortion.distort(&n)).unwrap();
            assert!((back - n).norm() < 1e-10, "{n} -> {back}");
        }
        // absurd coefficients do not converge and say so
        let bad = Distortion {
            k1: 50.0,
            ..Distortion::NONE
        };
        assert_eq!(
            bad.undistort(&Vec2::new(2.0, 2.0)),
            Err(Error::UndistortionDiverged)
        );
        assert_eq!(
            c.undistort_pixel(&Vec2::new(f64::NAN, 0.0)),
            Err(Error::NonFinite)
        );
    }

    #[test]
    fn ray_back_projects_the_projection() {
        let c = cam();
        let p = Vec3::new(0.2, 0.1, 0.8);
        let px = c.project_ideal(&p).unwrap();
        let m = c.ray(&px);
        let z = c.depth(&p);
        assert!((c.centre + m * z - p).norm() < 1e-12);
        let behind = c.centre - c.r_c0.row(2).transpose();
        assert!(matches!(
            c.project_ideal(&behind),
            Err(Error::BehindCamera { .. })
        ));
    }

    #[test]
    fn opencv_round_trip_and_midpoint() {
        let c = cam();
        let k = c.intrinsics;
        let r = crate::so3::ry(-0.3);
        let t = Vec3::new(-0.3, 0.01, 0.05);
        let rig = StereoRig::from_opencv(
            k,
            Distortion::NONE,
            k,
            Distortion::NONE,
            &r,
            &t,
            (640, 480),
            &c.r_c0,
            &c.centre,
        )
        .unwrap();
        // p_r = R p_l + T for a point expressed in both camera frames
        let p = Vec3::new(0.3, 0.1, 0.9);
        let pl = rig.left.to_camera(&p);
        let pr = rig.right.to_camera(&p);
        assert!((pr - (r * pl + t)).norm() < 1e-12);
        let (r2, t2) = rig.to_opencv();
        assert!((r2 - r).abs().max() < 1e-12 && (t2 - t).norm() < 1e-12);
        let tri = rig
            .triangulate_midpoint(
                &rig.left.project_ideal(&p).unwrap(),
                &rig.right.project_ideal(&p).unwrap(),
            )
            .unwrap();
        assert!((tri - p).norm() < 1e-9);
    }

    #[test]
    fn look_at_points_z_at_target() {
        let c = Vec3::new(1.5, 0.0, 0.0);
        let t = Vec3::new(0.0, 0.0, 0.3);
        let r = look_at(&c, &t).unwrap();
        check_rotation(&r, 1e-12).unwrap();
        let z = r.row(2).transpose();
        assert!((z - (t - c).normalize()).norm() < 1e-12);
    }
}
