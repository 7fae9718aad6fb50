//! The Virtual Composite Camera (paper eqs 4-12; docs/method.md §2, §4.1).
//!
//! The right camera's image is re-projected by the homography `H = K_v R_vr K_r^-1` into a virtual
//! camera at the right centre whose rotation is `R_v0 = R_vl R_l0` (default `R_vl = Ry(pi/2)`), so
//! that the composite feature `X_s = (u_l, v_l, u_rv)` (px, eq 6) behaves like a 3-D position.
//! `K_v = K_r` (footnote 3).

use crate::camera::{Intrinsics, StereoRig};
use crate::error::{Error, Result, finite};
use crate::linalg::{CondKind, inverse_cond_bounded3};
use crate::marker::{CORNERS, StereoObservation};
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
    /// `f_xv r1 + s_v r2` of [`VccModel::triangulate`]'s plane normal (constant per rig).
    tri_normal_base: Vec3,
    /// `c_r - c_l`, m, frame 0.
    baseline: Vec3,
    /// Both cameras have no distortion (undistortion is the identity).
    ideal_pixels: bool,
    /// The constants of [`VccModel::check_marker`] as scalars (built once here, not per call).
    tri: Tri,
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
        // Exactly the sub-expressions `triangulate` evaluated per call, in the same order, so its
        // results are unchanged to the last bit.
        let tri_normal_base = r_v0.row(0).transpose() * k_v.fx + r_v0.row(1).transpose() * k_v.skew;
        let mut model = Self {
            rig,
            r_vl,
            r_v0,
            k_v,
            h,
            limits,
            tri_normal_base,
            baseline: rig.right.centre - rig.left.centre,
            ideal_pixels: rig.left.distortion.is_none() && rig.right.distortion.is_none(),
            tri: Tri::EMPTY,
        };
        model.tri = Tri::of(&model);
        Ok(model)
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
        self.depths_checked(p).map(|_| ())
    }

    /// [`VccModel::check_depths`] returning the left depth `Z` and the virtual depth `D`, m.
    fn depths_checked(&self, p: &Vec3) -> Result<(f64, f64)> {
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
        Ok((z, d))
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
        let (z, d) = self.depths_checked(p)?;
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
                z,
                d,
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
        let nrm = self.tri_normal_base - self.r_v0.row(2).transpose() * (xs.z - kv.cx);
        let den = nrm.dot(&m);
        if !(den.abs() >= 1e-9 * nrm.norm() * m.norm()) {
            return Err(Error::ParallelRays);
        }
        let lambda = nrm.dot(&self.baseline) / den;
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
    ///
    /// The same value and the same first error as undistorting each pixel
    /// ([`crate::camera::Camera::undistort_pixel`]), [`VccModel::features_from_ideal_pixels`] of
    /// every corner, [`crate::marker::diagonal_intersection`] of each image and the centre's
    /// [`VccModel::features_from_ideal_pixels`] (`tests::fused_step_matches_the_composition`);
    /// written out as scalar code.
    pub fn marker_features(&self, obs: &StereoObservation) -> Result<MarkerFeatures> {
        let (li, ri) = if self.ideal_pixels {
            // Undistortion is the identity: only its finiteness check remains (the same error,
            // before any other, as the general path).
            // x * 0 is 0 for a finite x and NaN for an infinite or NaN one
            let zero = obs
                .left
                .iter()
                .chain(obs.right.iter())
                .fold(0.0, |s, p| s + p.x * 0.0 + p.y * 0.0);
            if zero != 0.0 {
                return Err(Error::NonFinite);
            }
            (obs.left, obs.right)
        } else {
            let mut li = [Vec2::zeros(); CORNERS];
            let mut ri = [Vec2::zeros(); CORNERS];
            for (i, (l, r)) in obs.left.iter().zip(obs.right.iter()).enumerate() {
                if let (Some(a), Some(b)) = (li.get_mut(i), ri.get_mut(i)) {
                    *a = self.rig.left.undistort_pixel(l)?;
                    *b = self.rig.right.undistort_pixel(r)?;
                }
            }
            (li, ri)
        };
        let h = &self.h;
        let u = |r: &Vec2| -> Result<f64> {
            // x~_v = H (x, y, 1): rows 1 and 3 (nalgebra's column order of the sums)
            let x = h.m11 * r.x + h.m12 * r.y + h.m13;
            let z = h.m31 * r.x + h.m32 * r.y + h.m33;
            if !(z > 1e-12) {
                return Err(Error::BeyondVirtualFocalPlane { depth: z });
            }
            Ok(x / z)
        };
        let [l1, l2, l3, l4] = &li;
        let [r1, r2, r3, r4] = &ri;
        let corners = if self.ideal_pixels {
            [
                Vec3::new(l1.x, l1.y, u(r1)?),
                Vec3::new(l2.x, l2.y, u(r2)?),
                Vec3::new(l3.x, l3.y, u(r3)?),
                Vec3::new(l4.x, l4.y, u(r4)?),
            ]
        } else {
            // undistortion may in principle return a non-finite pixel: check each as before
            let mut corners = [Vec3::zeros(); CORNERS];
            for ((c, l), r) in corners.iter_mut().zip(li.iter()).zip(ri.iter()) {
                *c = self.features_from_ideal_pixels(l, r)?;
            }
            corners
        };
        let lc = diagonals(l1, l2, l3, l4)?;
        let rc = diagonals(r1, r2, r3, r4)?;
        if !(lc.x.is_finite() && lc.y.is_finite() && rc.x.is_finite() && rc.y.is_finite()) {
            return Err(Error::NonFinite);
        }
        Ok(MarkerFeatures {
            corners,
            centre: Vec3::new(lc.x, lc.y, u(&rc)?),
        })
    }
}

/// [`crate::marker::diagonal_intersection`] of `[c1, c2, c3, c4]` written out (`(x, y, 1)` cross products with
/// the exact products by 1 left out: the same bits).
#[inline(always)]
fn diagonals(c1: &Vec2, c2: &Vec2, c3: &Vec2, c4: &Vec2) -> Result<Vec2> {
    let d1 = [c1.y - c3.y, c3.x - c1.x, c1.x * c3.y - c1.y * c3.x];
    let d2 = [c2.y - c4.y, c4.x - c2.x, c2.x * c4.y - c2.y * c4.x];
    let x = cross(&d1, &d2);
    let scale = norm(&d1) * norm(&d2);
    if !(x[2].abs() > 1e-12 * scale) {
        return Err(Error::DegenerateFrame);
    }
    Ok(Vec2::new(x[0] / x[2], x[1] / x[2]))
}

type V3 = [f64; 3];

/// `a . b` in nalgebra's order (`(a0 b0 + a1 b1) + a2 b2`).
#[inline(always)]
fn dot(a: &V3, b: &V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `a x b` (nalgebra's formula).
#[inline(always)]
fn cross(a: &V3, b: &V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `|a|`.
#[inline(always)]
fn norm(a: &V3) -> f64 {
    libm::sqrt(dot(a, a))
}

#[inline(always)]
fn sub(a: &V3, b: &V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline(always)]
fn arr(v: &Vec3) -> V3 {
    [v.x, v.y, v.z]
}

#[inline(always)]
fn rows(m: &Mat3) -> [V3; 3] {
    [
        [m.m11, m.m12, m.m13],
        [m.m21, m.m22, m.m23],
        [m.m31, m.m32, m.m33],
    ]
}

/// The constants of [`VccModel::check_marker`] as scalars (copies of `VccModel` fields).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tri {
    cl: V3,
    cr: V3,
    /// Rows of `R_l0`.
    l: [V3; 3],
    /// Row 3 of `R_r0`.
    rr3: V3,
    /// Rows of `R_v0`.
    v: [V3; 3],
    base: V3,
    tri: V3,
    /// `(fx, fy, skew, cx, cy)` of the left camera.
    kl: [f64; 5],
    /// `c_xv`.
    cxv: f64,
    min_depth: f64,
    min_virtual_depth: f64,
}

impl Tri {
    const EMPTY: Tri = Tri {
        cl: [0.0; 3],
        cr: [0.0; 3],
        l: [[0.0; 3]; 3],
        rr3: [0.0; 3],
        v: [[0.0; 3]; 3],
        base: [0.0; 3],
        tri: [0.0; 3],
        kl: [0.0; 5],
        cxv: 0.0,
        min_depth: 0.0,
        min_virtual_depth: 0.0,
    };

    fn of(m: &VccModel) -> Self {
        let k = &m.rig.left.intrinsics;
        Self {
            cl: arr(&m.rig.left.centre),
            cr: arr(&m.rig.right.centre),
            l: rows(&m.rig.left.r_c0),
            rr3: [
                m.rig.right.r_c0.m31,
                m.rig.right.r_c0.m32,
                m.rig.right.r_c0.m33,
            ],
            v: rows(&m.r_v0),
            base: arr(&m.baseline),
            tri: arr(&m.tri_normal_base),
            kl: [k.fx, k.fy, k.skew, k.cx, k.cy],
            cxv: m.k_v.cx,
            min_depth: m.limits.min_depth,
            min_virtual_depth: m.limits.min_virtual_depth,
        }
    }

    /// [`VccModel::triangulate`].
    #[inline(always)]
    fn triangulate(&self, xs: &Vec3) -> Result<V3> {
        if !(xs.x.is_finite() && xs.y.is_finite() && xs.z.is_finite()) {
            return Err(Error::NonFinite);
        }
        let [fx, fy, skew, cx, cy] = self.kl;
        let ny = (xs.y - cy) / fy;
        let nx = (xs.x - cx - skew * ny) / fx;
        let [l1, l2, l3] = &self.l;
        // R_l0^T (nx, ny, 1): the columns of R_l0^T are the rows of R_l0
        let m = [
            l1[0] * nx + l2[0] * ny + l3[0],
            l1[1] * nx + l2[1] * ny + l3[1],
            l1[2] * nx + l2[2] * ny + l3[2],
        ];
        let w = xs.z - self.cxv;
        let r3 = &self.v[2];
        let nrm = [
            self.tri[0] - r3[0] * w,
            self.tri[1] - r3[1] * w,
            self.tri[2] - r3[2] * w,
        ];
        let den = dot(&nrm, &m);
        if !(den.abs() >= 1e-9 * norm(&nrm) * norm(&m)) {
            return Err(Error::ParallelRays);
        }
        let lambda = dot(&nrm, &self.base) / den;
        Ok([
            self.cl[0] + m[0] * lambda,
            self.cl[1] + m[1] * lambda,
            self.cl[2] + m[2] * lambda,
        ])
    }

    /// [`VccModel::depths_checked`]: `(Z, D)`.
    #[inline(always)]
    fn depths(&self, p: &V3) -> Result<(f64, f64)> {
        if !p.iter().all(|x| x.is_finite()) {
            return Err(Error::NonFinite);
        }
        let z = dot(&self.l[2], &sub(p, &self.cl));
        if !(z >= self.min_depth) {
            return Err(Error::BehindCamera {
                camera: 0,
                depth: z,
            });
        }
        let q = sub(p, &self.cr);
        let zr = dot(&self.rr3, &q);
        if !(zr >= self.min_depth) {
            return Err(Error::BehindCamera {
                camera: 1,
                depth: zr,
            });
        }
        let d = dot(&self.v[2], &q);
        if !(d >= self.min_virtual_depth) {
            return Err(Error::BeyondVirtualFocalPlane { depth: d });
        }
        Ok((z, d))
    }
}

impl VccModel {
    /// [`VccModel::jacobian`] at a point that passed [`Tri::depths`] (finite, `Z` and `D` its
    /// depths).
    #[inline(always)]
    fn jacobian_at(&self, t: &Tri, p: &V3, z: f64, d: f64) -> Result<Mat3> {
        if !(z > 1e-12) {
            return Err(Error::BehindCamera {
                camera: 0,
                depth: z,
            });
        }
        if !(d > 1e-12) {
            return Err(Error::BeyondVirtualFocalPlane { depth: d });
        }
        let ql = sub(p, &t.cl);
        let q = sub(p, &t.cr);
        let [fx, fy, skew, _, _] = t.kl;
        let (fxv, sv) = (self.k_v.fx, self.k_v.skew);
        let [l1, l2, _] = &t.l;
        let [r1, r2, _] = &t.v;
        let (a, b) = (cross(l2, &ql), cross(l1, &ql));
        let zz = z * z;
        let g = -fy / zz;
        let (c, e) = (cross(r2, &q), cross(r1, &q));
        let dd = d * d;
        Ok(Mat3::new(
            (a[0] * fx - b[0] * skew) / zz,
            (a[1] * fx - b[1] * skew) / zz,
            (a[2] * fx - b[2] * skew) / zz,
            b[0] * g,
            b[1] * g,
            b[2] * g,
            (c[0] * fxv - e[0] * sv) / dd,
            (c[1] * fxv - e[1] * sv) / dd,
            (c[2] * fxv - e[2] * sv) / dd,
        ))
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
    ///
    /// The same value and the same first error as [`VccModel::triangulate`] and
    /// [`VccModel::jacobian_checked_inverse`] of the centre, then [`VccModel::triangulate`] and
    /// [`VccModel::check_depths`] of each corner in order
    /// (`tests::fused_step_matches_the_composition`); written out as scalar code.
    #[inline]
    pub fn check_marker(&self, f: &MarkerFeatures) -> Result<CheckedMarker> {
        let t = &self.tri;
        let p_o = t.triangulate(&f.centre)?;
        let (z, d) = t.depths(&p_o)?;
        let j_x = self.jacobian_at(t, &p_o, z, d)?;
        let exact_from = self
            .limits
            .cond_exact_above
            .min(self.limits.warn_cond)
            .min(self.limits.max_cond);
        let (j_x_inv, cond, kind) = match inverse_cond_bounded3(&j_x, exact_from) {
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
        let [c1, c2, c3, c4] = &f.corners;
        let p1 = t.triangulate(c1)?;
        let (z1, d1) = t.depths(&p1)?;
        let p2 = t.triangulate(c2)?;
        let (z2, d2) = t.depths(&p2)?;
        let p3 = t.triangulate(c3)?;
        let (z3, d3) = t.depths(&p3)?;
        let p4 = t.triangulate(c4)?;
        let (z4, d4) = t.depths(&p4)?;
        let v = |p: V3| Vec3::new(p[0], p[1], p[2]);
        Ok(CheckedMarker {
            p_o: v(p_o),
            corners: [v(p1), v(p2), v(p3), v(p4)],
            j_x,
            j_x_inv,
            check: PointCheck {
                z,
                d,
                cond,
                near_singular: cond > self.limits.warn_cond,
                cond_is_bound: kind == CondKind::Bound,
            },
            min_depth: z.min(z1).min(z2).min(z3).min(z4),
            min_virtual_depth: d.min(d1).min(d2).min(d3).min(d4),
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

#[cfg(test)]
mod fast_path_tests {
    use super::*;
    use crate::marker::SquareMarker;
    use crate::rigs::rig_o;

    /// The undistorted fast path of `marker_features` and the cached sub-expressions of
    /// `triangulate` and `check_marker` give the bits of the composable public functions.
    #[test]
    fn marker_features_and_check_marker_match_the_composed_functions_bit_for_bit() {
        let setup = rig_o().unwrap();
        let model = VccModel::from_setup(&setup).unwrap();
        let mut n = 0;
        for k in 0..200 {
            let t = f64::from(k);
            let p = setup.world.apply(&Vec3::new(
                0.4 + 0.3 * libm::sin(t),
                0.6 + 0.2 * libm::cos(1.7 * t),
                1.3 + 0.3 * libm::sin(0.3 * t),
            ));
            let r = crate::so3::exp(&Vec3::new(
                0.3 * libm::sin(2.1 * t),
                0.2,
                0.4 * libm::cos(t),
            )) * setup.world.r;
            let Ok(obs) = StereoObservation::project(&setup.rig, &SquareMarker::default(), &p, &r)
            else {
                continue;
            };
            let Ok(f) = model.marker_features(&obs) else {
                continue;
            };
            for (i, c) in f.corners.iter().enumerate() {
                let want = model
                    .features_from_pixels(&obs.left[i], &obs.right[i])
                    .unwrap();
                assert_eq!(c.map(f64::to_bits), want.map(f64::to_bits));
            }
            let Ok(m) = model.check_marker(&f) else {
                continue;
            };
            n += 1;
            let m_o = model.rig().left.ray(&Vec2::new(f.centre.x, f.centre.y));
            let kv = model.k_v();
            let r0 = model.r_v0();
            let nrm = r0.row(0).transpose() * kv.fx + r0.row(1).transpose() * kv.skew
                - r0.row(2).transpose() * (f.centre.z - kv.cx);
            let rig = model.rig();
            let lambda = nrm.dot(&(rig.right.centre - rig.left.centre)) / nrm.dot(&m_o);
            let p_o = rig.left.centre + m_o * lambda;
            assert_eq!(m.p_o.map(f64::to_bits), p_o.map(f64::to_bits));
            let mut zmin = model.left_depth(&p_o);
            let mut dmin = model.virtual_depth(&p_o);
            assert_eq!(m.check.z.to_bits(), zmin.to_bits());
            assert_eq!(m.check.d.to_bits(), dmin.to_bits());
            for c in &m.corners {
                zmin = zmin.min(model.left_depth(c));
                dmin = dmin.min(model.virtual_depth(c));
            }
            assert_eq!(m.min_depth.to_bits(), zmin.to_bits());
            assert_eq!(m.min_virtual_depth.to_bits(), dmin.to_bits());
        }
        assert!(n > 100, "{n}");
        let mut bad = StereoObservation::project(
            &setup.rig,
            &SquareMarker::default(),
            &setup.world.apply(&Vec3::new(0.5, 0.6, 1.4)),
            &setup.world.r,
        )
        .unwrap();
        bad.right[3].x = f64::NAN;
        assert_eq!(model.marker_features(&bad), Err(Error::NonFinite));
    }
}

/// The compositions of public functions that [`VccModel::marker_features`] and
/// [`VccModel::check_marker`] were before they were written out as scalar code (the reference of
/// `fused_step_tests`, also used by the law's test in `servo`).
#[cfg(test)]
pub(crate) mod reference {
    use super::*;
    use crate::marker::diagonal_intersection;

    /// `marker_features` as the composition of undistortion, `features_from_ideal_pixels` and
    /// `diagonal_intersection`.
    pub(crate) fn marker_features(
        model: &VccModel,
        obs: &StereoObservation,
    ) -> Result<MarkerFeatures> {
        let mut li = [Vec2::zeros(); CORNERS];
        let mut ri = [Vec2::zeros(); CORNERS];
        for i in 0..CORNERS {
            li[i] = model.rig().left.undistort_pixel(&obs.left[i])?;
            ri[i] = model.rig().right.undistort_pixel(&obs.right[i])?;
        }
        let mut corners = [Vec3::zeros(); CORNERS];
        for i in 0..CORNERS {
            corners[i] = model.features_from_ideal_pixels(&li[i], &ri[i])?;
        }
        let lc = diagonal_intersection(&li)?;
        let rc = diagonal_intersection(&ri)?;
        Ok(MarkerFeatures {
            corners,
            centre: model.features_from_ideal_pixels(&lc, &rc)?,
        })
    }

    /// `check_marker` as the composition of `triangulate`, `jacobian_checked_inverse` and
    /// `check_depths`.
    pub(crate) fn check_marker(model: &VccModel, f: &MarkerFeatures) -> Result<CheckedMarker> {
        let p_o = model.triangulate(&f.centre)?;
        let (j_x, j_x_inv, check) = model.jacobian_checked_inverse(&p_o)?;
        let mut min_depth = check.z;
        let mut min_virtual_depth = check.d;
        let mut corners = [Vec3::zeros(); CORNERS];
        for (pi, c) in corners.iter_mut().zip(f.corners.iter()) {
            *pi = model.triangulate(c)?;
            model.check_depths(pi)?;
            min_depth = min_depth.min(model.left_depth(pi));
            min_virtual_depth = min_virtual_depth.min(model.virtual_depth(pi));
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

#[cfg(test)]
pub(crate) mod fused_step_tests {
    extern crate std;
    use super::*;
    use crate::marker::SquareMarker;
    use std::format;
    use std::string::String;
    use std::vec::Vec;

    /// A xorshift generator of uniform numbers in `[-1, 1)`.
    pub(crate) struct Rng(pub(crate) u64);

    impl Rng {
        pub(crate) fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
    }

    /// Bits of every number of a result (or its error, `Debug` distinguishes every value).
    pub(crate) fn bits<T>(r: &Result<T>, nums: impl Fn(&T) -> Vec<f64>) -> String {
        match r {
            Ok(x) => format!(
                "{:x?}",
                nums(x).iter().map(|v| v.to_bits()).collect::<Vec<_>>()
            ),
            Err(e) => format!("{e:?}"),
        }
    }

    fn checked_nums(m: &CheckedMarker) -> Vec<f64> {
        let mut v: Vec<f64> = m.p_o.iter().copied().collect();
        for c in &m.corners {
            v.extend(c.iter());
        }
        v.extend(m.j_x.iter());
        v.extend(m.j_x_inv.iter());
        let c = &m.check;
        v.extend([c.z, c.d, c.cond, m.min_depth, m.min_virtual_depth]);
        v.extend([
            f64::from(u8::from(c.near_singular)),
            f64::from(u8::from(c.cond_is_bound)),
        ]);
        v
    }

    fn feature_nums(f: &MarkerFeatures) -> Vec<f64> {
        let mut v: Vec<f64> = f.centre.iter().copied().collect();
        for c in &f.corners {
            v.extend(c.iter());
        }
        v
    }

    /// The built-in rigs, one with lens distortion, under several limits (including ones that
    /// make the conditioning, near-singular and depth decisions fire).
    pub(crate) fn models() -> Vec<(crate::rigs::RigSetup, VccModel)> {
        let mut out = Vec::new();
        let mut distorted = crate::rigs::rig_o().unwrap();
        distorted.rig.left.distortion.k1 = -0.12;
        distorted.rig.left.distortion.p2 = 0.001;
        distorted.rig.right.distortion.k1 = 0.08;
        let setups = [
            crate::rigs::rig_o().unwrap(),
            crate::rigs::rig_a().unwrap(),
            crate::rigs::rig_tripod().unwrap(),
            crate::rigs::rig_parallel().unwrap(),
            distorted,
        ];
        let limits = [
            Limits::default(),
            Limits {
                cond_exact_above: 300.0,
                ..Limits::default()
            },
            Limits {
                max_cond: 40.0,
                warn_cond: 8.0,
                cond_exact_above: 1e9,
                ..Limits::default()
            },
            Limits {
                min_depth: 1e-13,
                min_virtual_depth: 1e-13,
                ..Limits::default()
            },
            Limits {
                min_depth: 0.9,
                min_virtual_depth: 0.5,
                ..Limits::default()
            },
        ];
        for s in setups {
            for l in limits {
                out.push((s, VccModel::new(s.rig, s.r_vl, l).unwrap()));
            }
        }
        out
    }

    /// An observation of a random marker pose around the rig's workspace (often partly invalid:
    /// behind a camera, beyond the virtual focal plane, near-singular), or random pixels, then
    /// sometimes corrupted (NaN, infinite, huge, degenerate).
    pub(crate) fn observation(setup: &crate::rigs::RigSetup, r: &mut Rng) -> StereoObservation {
        let p = setup
            .world
            .apply(&Vec3::new(0.6 * r.next(), 0.6 * r.next(), 0.8 * r.next()));
        let rot = crate::so3::exp(&(Vec3::new(r.next(), r.next(), r.next()) * 1.5)) * setup.world.r;
        let marker = SquareMarker {
            half: 0.01 + 0.2 * (r.next() + 1.0),
        };
        let mut obs = StereoObservation::project(&setup.rig, &marker, &p, &rot).unwrap_or(
            StereoObservation {
                left: [Vec2::zeros(); CORNERS].map(|_| Vec2::new(r.next(), r.next()) * 900.0),
                right: [Vec2::zeros(); CORNERS].map(|_| Vec2::new(r.next(), r.next()) * 900.0),
            },
        );
        let k = ((r.next() + 1.0) * 20.0) as usize;
        let i = k % CORNERS;
        let bad = [f64::NAN, f64::INFINITY, -1e300, 1e200, 1e-300][k % 5];
        match k {
            0..=1 => obs.left[i].x = bad,
            2..=3 => obs.right[i].y = bad,
            4 => obs.left = [obs.left[0]; CORNERS],
            5 => obs.right.swap(0, 1),
            6..=8 => {
                for px in obs.left.iter_mut().chain(obs.right.iter_mut()) {
                    *px += Vec2::new(r.next(), r.next()) * 3.0;
                }
            }
            _ => {}
        }
        obs
    }

    /// Features perturbed so that triangulation and the checks fail in every way.
    fn corrupt(f: &MarkerFeatures, r: &mut Rng) -> MarkerFeatures {
        let mut g = *f;
        let k = ((r.next() + 1.0) * 10.0) as usize;
        match k {
            0 => g.centre.z = f64::NAN,
            1 => g.corners[k % CORNERS].y = f64::INFINITY,
            2 => g.centre.z += 1e4 * r.next(),
            3 => g.corners[2].z -= 3e3 * r.next(),
            4 => g.centre = g.corners[1],
            5 => g.corners[0] = g.corners[2],
            6 => g.centre.x = 1e200,
            _ => {}
        }
        g
    }

    #[test]
    fn fused_step_matches_the_composition() {
        let mut r = Rng(0x5eed_1234_abcd_0001);
        let mut n_ok = 0;
        let mut errors = std::collections::BTreeMap::<String, usize>::new();
        for (setup, model) in models() {
            for _ in 0..1500 {
                let obs = observation(&setup, &mut r);
                let fa = model.marker_features(&obs);
                let fb = reference::marker_features(&model, &obs);
                assert_eq!(bits(&fa, feature_nums), bits(&fb, feature_nums), "{obs:?}");
                let Ok(f) = fa else {
                    let name = format!("{:?}", fa.err());
                    let name = name.split([' ', '{', ')']).next().unwrap_or("");
                    *errors.entry(format!("f {name}")).or_default() += 1;
                    continue;
                };
                for g in [f, corrupt(&f, &mut r)] {
                    let a = model.check_marker(&g);
                    let b = reference::check_marker(&model, &g);
                    assert_eq!(bits(&a, checked_nums), bits(&b, checked_nums), "{g:?}");
                    match a {
                        Ok(m) => {
                            n_ok += 1;
                            let kind = match (m.check.near_singular, m.check.cond_is_bound) {
                                (true, _) => "ok near-singular",
                                (false, true) => "ok bound",
                                (false, false) => "ok exact",
                            };
                            *errors.entry(String::from(kind)).or_default() += 1;
                        }
                        Err(e) => {
                            let name = format!("{e:?}");
                            let name = name.split([' ', '{', '(']).next().unwrap_or("");
                            *errors.entry(String::from(name)).or_default() += 1;
                        }
                    }
                }
            }
        }
        std::println!("{errors:?}");
        assert!(n_ok > 5000, "{n_ok}");
        // every decision is exercised
        for kind in [
            "ok near-singular",
            "ok bound",
            "ok exact",
            "BehindCamera",
            "BeyondVirtualFocalPlane",
            "IllConditioned",
            "NonFinite",
            "ParallelRays",
        ] {
            assert!(
                errors.get(kind).copied().unwrap_or(0) > 0,
                "{kind}: {errors:?}"
            );
        }
        assert!(
            errors.keys().any(|k| k.starts_with("f Some(NonFinite")),
            "{errors:?}"
        );
        assert!(
            errors
                .keys()
                .any(|k| k.starts_with("f Some(DegenerateFrame")),
            "{errors:?}"
        );
    }
}
