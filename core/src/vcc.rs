//! The Virtual Composite Camera (paper eqs 4-12; docs/method.md §2, §4.1).
//!
//! The right camera's image is re-projected by the homography `H = K_v R_vr K_r^-1` into a virtual
//! camera at the right centre whose rotation is `R_v0 = R_vl R_l0` (default `R_vl = Ry(pi/2)`), so
//! that the composite feature `X_s = (u_l, v_l, u_rv)` (px, eq 6) behaves like a 3-D position.
//! `K_v = K_r` (footnote 3).

use crate::camera::{Intrinsics, StereoRig};
use crate::error::{Error, Result, finite};
use crate::linalg::{CondKind, inverse_cond_bounded3};
use crate::marker::{CORNERS, StereoObservation, diagonal_intersection};
use crate::rigs::RigSetup;
use crate::so3::check_rotation;
use crate::{Mat3, Vec2, Vec3};

/// Validity margins of docs/method.md §2.4.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Minimum depth `Z` in either real camera, m (default 0.05).
    pub min_depth: f64,
    /// Minimum virtual depth `D`, m (default 0.02): the margin to the virtual focal plane.
    pub min_virtual_depth: f64,
    /// `cond(J_X)` above which the Jacobian is refused (default 1e6).
    pub max_cond: f64,
    /// `cond(J_X)` above which a point is flagged near-singular (default 1e3).
    pub warn_cond: f64,
    /// The lowest conditioning threshold the caller compares `cond(J_X)` with (default 0: none).
    ///
    /// The exact `cond(J_X)` (two eigenvalue solves, a third of a VCC step) is computed only when
    /// the Frobenius bound `||J_X||_F ||J_X^-1||_F >= cond(J_X)` is not below
    /// `min(cond_exact_above, warn_cond, max_cond)`; below it [`PointCheck::cond`] is the bound
    /// ([`PointCheck::cond_is_bound`]). Every decision `cond > T` (or `>=`, `<`, `<=`) with `T`
    /// at or above that minimum (`warn_cond`, `max_cond`, a supervisor's thresholds) is then the
    /// same as with the exact value. 0 computes the exact value always (the reported `cond` is
    /// then the same as before this option existed).
    pub cond_exact_above: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            min_depth: 0.05,
            min_virtual_depth: 0.02,
            max_cond: 1e6,
            warn_cond: 1e3,
            cond_exact_above: 0.0,
        }
    }
}

/// The paper frame's distances (docs/method.md §2.1): `z_l = b_z`, `z_rv = b_x` with
/// `b = R_l0 (c_r - c_l)`; it exists only when `b_y = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperFrame {
    /// Distance of the left centre from the origin of `0_w` along the left optical axis, m.
    pub z_l: f64,
    /// Distance of the right (virtual) centre from the origin along the virtual optical axis, m.
    pub z_rv: f64,
}

/// The angular Jacobian `J_w` options (docs/method.md §4.1, paper eqs 10-12). `J_w` is a constant
/// positive diagonal gain on the orientation channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum JwOption {
    /// `J_w = I` (default).
    #[default]
    Identity,
    /// Eq (12) without the `+1`: `diag(a3/a2, a3/a1, a2/a1)`, `a = (f_xl/z_l, f_yl/z_l, f_xv/z_rv)`.
    PaperCorrected,
    /// `diag(k)`, `k_k = (a_i/a_j + a_j/a_i)/2` for cyclic `(i, j, k)`.
    LsqSkew,
    /// As printed: `F_s^-1 F_0` with `F_0 = diag(f_xr/z_rv, f_xr/z_rv, f_yl/z_l)` and
    /// `F_s = diag(f_yl/(z_l+1), f_xl/(z_l+1), f_xl/z_l)` (unit-dependent, docs/method.md §3 item 9).
    PaperPrintedJw,
}

/// Result of the validity check of one point (docs/method.md §2.4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointCheck {
    /// Left depth `Z`, m.
    pub z: f64,
    /// Virtual depth `D`, m.
    pub d: f64,
    /// `cond(J_X)` at the point: the exact 2-norm value, or its Frobenius upper bound when that
    /// is below [`Limits::cond_exact_above`] (see [`PointCheck::cond_is_bound`]).
    pub cond: f64,
    /// True if `cond > Limits::warn_cond`.
    pub near_singular: bool,
    /// True if `cond` is the Frobenius bound (below every threshold), not the exact value.
    pub cond_is_bound: bool,
}

/// The VCC model of one stereo rig: the virtual camera, the homography, the composite features,
/// their Jacobian and its inverse.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VccModel {
    rig: StereoRig,
    r_vl: Mat3,
    r_v0: Mat3,
    k_v: Intrinsics,
    h: Mat3,
    limits: Limits,
}

impl VccModel {
    /// Builds the model of `rig` with virtual rotation `r_vl` (eqs 4-7).
    ///
    /// Errors: [`Error::InvalidParameter`] if `r_vl` is not a rotation or a limit is not positive;
    /// [`Error::DegenerateRig`] if the baseline is parallel to the virtual y axis (`J_X` singular
    /// everywhere, docs/method.md §2.4).
    pub fn new(rig: StereoRig, r_vl: Mat3, limits: Limits) -> Result<Self> {
        check_rotation(&r_vl, 1e-6)?;
        let l = [
            limits.min_depth,
            limits.min_virtual_depth,
            limits.max_cond,
            limits.warn_cond,
        ];
        if !l.iter().all(|v| v.is_finite() && *v > 0.0) || !(limits.cond_exact_above >= 0.0) {
            return Err(Error::InvalidParameter);
        }
        let r_v0 = r_vl * rig.left.r_c0;
        let base = (rig.right.centre - rig.left.centre).normalize();
        if base.cross(&r_v0.row(1).transpose()).norm() < 1e-6 {
            return Err(Error::DegenerateRig);
        }
        let k_v = rig.right.intrinsics;
        let h = k_v.matrix()
            * r_v0
            * rig.right.r_c0.transpose()
            * rig.right.intrinsics.inverse_matrix();
        Ok(Self {
            rig,
            r_vl,
            r_v0,
            k_v,
            h,
            limits,
        })
    }

    /// Builds the model of a [`RigSetup`] with the default [`Limits`].
    pub fn from_setup(setup: &RigSetup) -> Result<Self> {
        Self::new(setup.rig, setup.r_vl, Limits::default())
    }

    /// The stereo rig.
    pub fn rig(&self) -> &StereoRig {
        &self.rig
    }

    /// The validity limits.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// The model with [`Limits::cond_exact_above`] set to `t` (the lowest conditioning threshold
    /// the caller compares `cond(J_X)` with). [`Error::InvalidParameter`] if `t` is negative or
    /// NaN.
    pub fn with_cond_exact_above(mut self, t: f64) -> Result<Self> {
        if !(t >= 0.0) {
            return Err(Error::InvalidParameter);
        }
        self.limits.cond_exact_above = t;
        Ok(self)
    }

    /// `R_vl`, the virtual rotation relative to the left camera.
    pub fn r_vl(&self) -> &Mat3 {
        &self.r_vl
    }

    /// `R_v0 = R_vl R_l0`: rows are the virtual camera's axes in frame 0.
    pub fn r_v0(&self) -> &Mat3 {
        &self.r_v0
    }

    /// Virtual intrinsics `K_v = K_r` (footnote 3).
    pub fn k_v(&self) -> &Intrinsics {
        &self.k_v
    }

    /// The homography `H = K_v R_v0 R_r0^T K_r^-1` from ideal right pixels to virtual pixels
    /// (docs/method.md §2.1, §3 item 2).
    pub fn homography(&self) -> &Mat3 {
        &self.h
    }

    /// Left depth `Z = l3 . (p - c_l)` of a frame-0 point, m.
    pub fn left_depth(&self, p: &Vec3) -> f64 {
        self.rig.left.depth(p)
    }

    /// Virtual depth `D = r3 . (p - c_r)` of a frame-0 point, m. `D = 0` is the virtual focal plane.
    pub fn virtual_depth(&self, p: &Vec3) -> f64 {
        self.r_v0
            .row(2)
            .transpose()
            .dot(&(p - self.rig.right.centre))
    }

    /// The paper frame `0_w` of this rig (docs/method.md §2.1), if `b_y = 0` (to 1e-9 of `|b|`).
    pub fn paper_frame(&self) -> Option<PaperFrame> {
        let b = self.rig.baseline_left();
        if b.y.abs() <= 1e-9 * b.norm() {
            Some(PaperFrame {
                z_l: b.z,
                z_rv: b.x,
            })
        } else {
            None
        }
    }

    /// Checks the margins of docs/method.md §2.4 at a point: finite, left and right depth
    /// `>= min_depth` ([`Error::BehindCamera`]), `D >= min_virtual_depth`
    /// ([`Error::BeyondVirtualFocalPlane`]).
    pub fn check_depths(&self, p: &Vec3) -> Result<()> {
        finite(p)?;
        let z = self.left_depth(p);
        if !(z >= self.limits.min_depth) {
            return Err(Error::BehindCamera {
                camera: 0,
                depth: z,
            });
        }
        let zr = self.rig.right.depth(p);
        if !(zr >= self.limits.min_depth) {
            return Err(Error::BehindCamera {
                camera: 1,
                depth: zr,
            });
        }
        let d = self.virtual_depth(p);
        if !(d >= self.limits.min_virtual_depth) {
            return Err(Error::BeyondVirtualFocalPlane { depth: d });
        }
        Ok(())
    }

    /// Composite feature of a frame-0 point by the direct (model) route (docs/method.md §2.1, eqs 4-7):
    /// `(u_l, v_l)` from the left camera and `u_rv = (f_xv p_v1 + s_v p_v2)/p_v3 + c_xv` with
    /// `p_v = R_v0 (p - c_r)`. Needs only `Z > 0` and `D > 0` (the poles); margins are
    /// checked by [`VccModel::check_depths`].
    pub fn features_from_point(&self, p: &Vec3) -> Result<Vec3> {
        let lp = self.rig.left.project_ideal_labelled(p, 0)?;
        let pv = self.r_v0 * (p - self.rig.right.centre);
        if !(pv.z > 1e-12) {
            return Err(Error::BeyondVirtualFocalPlane { depth: pv.z });
        }
        let k = &self.k_v;
        let u_rv = (k.fx * pv.x + k.skew * pv.y) / pv.z + k.cx;
        Ok(Vec3::new(lp.x, lp.y, u_rv))
    }

    /// `u_rv` of an ideal (undistorted) right pixel through `H` (docs/method.md §2.1, measured route).
    /// [`Error::BeyondVirtualFocalPlane`] (with `depth` = the homogeneous scale `x~_v3`, whose sign
    /// is that of `D`) if the pixel maps to or behind the virtual focal plane.
    pub fn virtual_u(&self, right_ideal: &Vec2) -> Result<f64> {
        finite(right_ideal)?;
        let xv = self.h * Vec3::new(right_ideal.x, right_ideal.y, 1.0);
        if !(xv.z > 1e-12) {
            return Err(Error::BeyondVirtualFocalPlane { depth: xv.z });
        }
        Ok(xv.x / xv.z)
    }

    /// Composite feature from *ideal* (already undistorted) left and right pixels.
    pub fn features_from_ideal_pixels(&self, left: &Vec2, right: &Vec2) -> Result<Vec3> {
        finite(left)?;
        Ok(Vec3::new(left.x, left.y, self.virtual_u(right)?))
    }

    /// Composite feature from *measured* pixels (docs/method.md §2.1 measured route): undistort both
    /// (§2.5), then `u_rv = x~_v1 / x~_v3` with `x~_v = H x~_r`.
    pub fn features_from_pixels(&self, left: &Vec2, right: &Vec2) -> Result<Vec3> {
        let l = self.rig.left.undistort_pixel(left)?;
        let r = self.rig.right.undistort_pixel(right)?;
        self.features_from_ideal_pixels(&l, &r)
    }

    /// The analytic linear Jacobian `J_X = dX_s/dp` (px/m, frame-0 columns) for a general rig
    /// (docs/method.md §2.2, eqs 8-9):
    /// rows `(f_xl (l2 x q_l) - s_l (l1 x q_l))/Z^2`, `-f_yl (l1 x q_l)/Z^2`,
    /// `(f_xv (r2 x q) - s_v (r1 x q))/D^2`. Needs `Z > 0` and `D > 0` (strict); margins and
    /// conditioning are checked by [`VccModel::jacobian_checked`]. For W columns use `J_X R_0W`.
    pub fn jacobian(&self, p: &Vec3) -> Result<Mat3> {
        finite(p)?;
        let lr = &self.rig.left.r_c0;
        let (l1, l2, l3) = (
            lr.row(0).transpose(),
            lr.row(1).transpose(),
            lr.row(2).transpose(),
        );
        let (r1, r2, r3) = (
            self.r_v0.row(0).transpose(),
            self.r_v0.row(1).transpose(),
            self.r_v0.row(2).transpose(),
        );
        let ql = p - self.rig.left.centre;
        let q = p - self.rig.right.centre;
        let z = l3.dot(&ql);
        let d = r3.dot(&q);
        if !(z > 1e-12) {
            return Err(Error::BehindCamera {
                camera: 0,
                depth: z,
            });
        }
        if !(d > 1e-12) {
            return Err(Error::BeyondVirtualFocalPlane { depth: d });
        }
        let kl = &self.rig.left.intrinsics;
        let kv = &self.k_v;
        let row1 = (l2.cross(&ql) * kl.fx - l1.cross(&ql) * kl.skew) / (z * z);
        let row2 = l1.cross(&ql) * (-kl.fy / (z * z));
        let row3 = (r2.cross(&q) * kv.fx - r1.cross(&q) * kv.skew) / (d * d);
        Ok(Mat3::from_rows(&[
            row1.transpose(),
            row2.transpose(),
            row3.transpose(),
        ]))
    }

    /// [`VccModel::jacobian`] after the checks of docs/method.md §2.4: depth margins
    /// ([`VccModel::check_depths`]) and `cond(J_X) <= max_cond` ([`Error::IllConditioned`]).
    /// Returns the Jacobian and the check summary (with the near-singular flag).
    pub fn jacobian_checked(&self, p: &Vec3) -> Result<(Mat3, PointCheck)> {
        self.jacobian_checked_inverse(p).map(|(j, _, chk)| (j, chk))
    }

    /// [`VccModel::jacobian_checked`] that also returns `J_X^-1` (computed for the condition
    /// number anyway): `(J_X, J_X^-1, check)`.
    pub fn jacobian_checked_inverse(&self, p: &Vec3) -> Result<(Mat3, Mat3, PointCheck)> {
        self.check_depths(p)?;
        let j = self.jacobian(p)?;
        let exact_from = self
            .limits
            .cond_exact_above
            .min(self.limits.warn_cond)
            .min(self.limits.max_cond);
        let (inv, cond, kind) = match inverse_cond_bounded3(&j, exact_from) {
            Ok(x) => x,
            Err(Error::Singular) => {
                return Err(Error::IllConditioned {
                    cond: f64::INFINITY,
                });
            }
            Err(e) => return Err(e),
        };
        if !(cond <= self.limits.max_cond) {
            return Err(Error::IllConditioned { cond });
        }
        Ok((
            j,
            inv,
            PointCheck {
                z: self.left_depth(p),
                d: self.virtual_depth(p),
                cond,
                near_singular: cond > self.limits.warn_cond,
                cond_is_bound: kind == CondKind::Bound,
            },
        ))
    }

    /// Closed-form determinant (docs/method.md §2.4, Remark 1 corrected), valid for zero virtual skew:
    /// `det J_X = -f_xl f_yl f_xv r2.((p - c_l) x (p - c_r)) / (Z^3 D^2)`. Poles at `Z = 0`, `D = 0`
    /// (returns a non-finite value there); zero on the plane through both centres containing `r2`.
    pub fn determinant(&self, p: &Vec3) -> f64 {
        let ql = p - self.rig.left.centre;
        let q = p - self.rig.right.centre;
        let z = self.left_depth(p);
        let d = self.virtual_depth(p);
        let kl = &self.rig.left.intrinsics;
        -kl.fx * kl.fy * self.k_v.fx * self.r_v0.row(1).transpose().dot(&ql.cross(&q))
            / (z * z * z * d * d)
    }

    /// Exact triangulation of a frame-0 point from its composite feature (docs/method.md §2.3):
    /// `m = R_l0^T K_l^-1 (u_l, v_l, 1)`, `nrm = f_xv r1 + s_v r2 - (u_rv - c_xv) r3`,
    /// `lambda = nrm.(c_r - c_l)/nrm.m`, `p = c_l + lambda m` (and `Z = lambda`).
    /// [`Error::ParallelRays`] if `|nrm.m| < 1e-9 |nrm||m|`.
    pub fn triangulate(&self, xs: &Vec3) -> Result<Vec3> {
        finite(xs)?;
        let m = self.rig.left.ray(&Vec2::new(xs.x, xs.y));
        let kv = &self.k_v;
        let nrm = self.r_v0.row(0).transpose() * kv.fx + self.r_v0.row(1).transpose() * kv.skew
            - self.r_v0.row(2).transpose() * (xs.z - kv.cx);
        let den = nrm.dot(&m);
        if !(den.abs() >= 1e-9 * nrm.norm() * m.norm()) {
            return Err(Error::ParallelRays);
        }
        let lambda = nrm.dot(&(self.rig.right.centre - self.rig.left.centre)) / den;
        Ok(self.rig.left.centre + m * lambda)
    }

    /// The angular Jacobian `J_w` (docs/method.md §4.1, eqs 10-12). Every option but
    /// [`JwOption::Identity`] needs the paper frame with `z_l, z_rv > 0`, else
    /// [`Error::NoPaperFrame`].
    pub fn j_w(&self, option: JwOption) -> Result<Mat3> {
        if option == JwOption::Identity {
            return Ok(Mat3::identity());
        }
        let pf = self.paper_frame().ok_or(Error::NoPaperFrame)?;
        if !(pf.z_l > 0.0 && pf.z_rv > 0.0) {
            return Err(Error::NoPaperFrame);
        }
        let kl = &self.rig.left.intrinsics;
        let a = [kl.fx / pf.z_l, kl.fy / pf.z_l, self.k_v.fx / pf.z_rv];
        let [a1, a2, a3] = a;
        let d = match option {
            JwOption::Identity => Vec3::new(1.0, 1.0, 1.0),
            JwOption::PaperCorrected => Vec3::new(a3 / a2, a3 / a1, a2 / a1),
            JwOption::LsqSkew => Vec3::new(
                (a2 / a3 + a3 / a2) * 0.5,
                (a3 / a1 + a1 / a3) * 0.5,
                (a1 / a2 + a2 / a1) * 0.5,
            ),
            JwOption::PaperPrintedJw => {
                let f_xr = self.rig.right.intrinsics.fx;
                let f0 = Vec3::new(f_xr / pf.z_rv, f_xr / pf.z_rv, kl.fy / pf.z_l);
                let fs = Vec3::new(
                    kl.fy / (pf.z_l + 1.0),
                    kl.fx / (pf.z_l + 1.0),
                    kl.fx / pf.z_l,
                );
                f0.component_div(&fs)
            }
        };
        Ok(Mat3::from_diagonal(&d))
    }

    /// Composite features of a whole marker observation (measured route): every corner's `X_s`
    /// and the centre's, from the intersection of the undistorted diagonals in each image
    /// (docs/method.md §3 item 10).
    pub fn marker_features(&self, obs: &StereoObservation) -> Result<MarkerFeatures> {
        let mut li = [Vec2::zeros(); CORNERS];
        let mut ri = [Vec2::zeros(); CORNERS];
        for (i, (l, r)) in obs.left.iter().zip(obs.right.iter()).enumerate() {
            if let (Some(a), Some(b)) = (li.get_mut(i), ri.get_mut(i)) {
                *a = self.rig.left.undistort_pixel(l)?;
                *b = self.rig.right.undistort_pixel(r)?;
            }
        }
        let mut corners = [Vec3::zeros(); CORNERS];
        for ((c, l), r) in corners.iter_mut().zip(li.iter()).zip(ri.iter()) {
            *c = self.features_from_ideal_pixels(l, r)?;
        }
        let lc = diagonal_intersection(&li)?;
        let rc = diagonal_intersection(&ri)?;
        Ok(MarkerFeatures {
            corners,
            centre: self.features_from_ideal_pixels(&lc, &rc)?,
        })
    }
}

/// A marker observation after the validity checks of docs/method.md §2.4: the triangulated centre and
/// corners (m, frame 0), `J_X(p_o)` and its inverse, and the smallest depths. Built by
/// [`VccModel::check_marker`]; shared by the kinematic VCC laws and the robot visual chain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckedMarker {
    /// Triangulated centre `p_o`, m, frame 0 (§2.3).
    pub p_o: Vec3,
    /// Triangulated corners `p_1..p_4`, m, frame 0.
    pub corners: [Vec3; CORNERS],
    /// `J_X(p_o)`, px/m.
    pub j_x: Mat3,
    /// `J_X(p_o)^-1`, m/px.
    pub j_x_inv: Mat3,
    /// The check of the centre (depths, condition number, near-singular flag).
    pub check: PointCheck,
    /// Smallest left depth `Z` over o and the corners, m.
    pub min_depth: f64,
    /// Smallest virtual depth `D` over o and the corners, m.
    pub min_virtual_depth: f64,
}

impl VccModel {
    /// Triangulates the centre and every corner of a marker and checks them (docs/method.md §2.4: `Z`
    /// and `D` of o and of every corner, `cond(J_X(p_o))`), returning everything a control law
    /// needs from them.
    pub fn check_marker(&self, f: &MarkerFeatures) -> Result<CheckedMarker> {
        let p_o = self.triangulate(&f.centre)?;
        let (j_x, j_x_inv, check) = self.jacobian_checked_inverse(&p_o)?;
        let mut min_depth = check.z;
        let mut min_virtual_depth = check.d;
        let mut corners = [Vec3::zeros(); CORNERS];
        for (pi, c) in corners.iter_mut().zip(f.corners.iter()) {
            *pi = self.triangulate(c)?;
            self.check_depths(pi)?;
            min_depth = min_depth.min(self.left_depth(pi));
            min_virtual_depth = min_virtual_depth.min(self.virtual_depth(pi));
        }
        Ok(CheckedMarker {
            p_o,
            corners,
            j_x,
            j_x_inv,
            check,
            min_depth,
            min_virtual_depth,
        })
    }
}

/// The composite features of a marker (px): each corner `X_sj` and the centre `X_s(o)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerFeatures {
    /// `X_s` of corners `c1..c4`.
    pub corners: [Vec3; CORNERS],
    /// `X_s(o)` of the centre (diagonal intersection).
    pub centre: Vec3,
}

/// Central finite-difference Jacobian of `f` at `p` with step `h` (m); used by tests and by the
/// `vcc jacobian` diagnostics.
pub fn finite_difference_jacobian(
    f: impl Fn(&Vec3) -> Result<Vec3>,
    p: &Vec3,
    h: f64,
) -> Result<Mat3> {
    let mut j = Mat3::zeros();
    for k in 0..3 {
        let mut e = Vec3::zeros();
        if let Some(x) = e.get_mut(k) {
            *x = h;
        }
        let d = (f(&(p + e))? - f(&(p - e))?) / (2.0 * h);
        j.set_column(k, &d);
    }
    Ok(j)
}
