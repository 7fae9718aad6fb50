//! Least-squares marker features for the VCC law (docs/method.md §6.1): the orientation from all
//! four triangulated corners (a weighted least-squares rotation, Kabsch/Horn), the centre from all
//! eight rays, and a constant-velocity (alpha-beta) filter of both between camera frames.
//!
//! The existing presets (docs/method.md §6) use the centre's three composite coordinates
//! `X_s(o)` (from the diagonal intersections) and three corners, each triangulated from three of
//! its four pixel coordinates (`u_l`, `v_l`, `u_rv`). The laws here use every pixel coordinate:
//! each corner is triangulated by the midpoint of its two rays (all four coordinates), the
//! marker's rotation relative to the taught pose is the weighted least-squares rotation of the
//! four corners, and the centre follows from the same fit. The law itself is still eq (13) and
//! the log orientation law: `v = -lambda J_X(p_o)^-1 (X_s(p_o) - X_sd)`, `w = -lambda_w e_w`.
//!
//! Nothing here allocates or panics: every fallible function returns [`Error`].

use crate::error::{Error, Result, finite};
use crate::ibvs::{jacobi_svd, object_rows_labelled};
use crate::linalg::Lu;
use crate::marker::{CORNERS, StereoObservation};
use crate::servo::{Twist, VccDiagnostics};
use crate::so3::{exp, log, orthonormalize, zyz_from_rotation};
use crate::vcc::VccModel;
use crate::{Mat3, Vec2, Vec3, Vec6};

/// Where the law's centre `p_o` comes from (docs/method.md §6.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CentreSource {
    /// As the existing presets: `X_s(o)` of the diagonal intersections, triangulated (§2.3).
    Diagonals,
    /// The least-squares pose fit of all four corners, each triangulated from both rays
    /// (`p_o = pbar_w - R_s qbar_w`, eq LS-3); `X_s(o) = X_s(p_o)` (§2.1).
    AllRays,
}

/// The constant-velocity (alpha-beta) filter of the pose estimate between frames (docs/method.md
/// §6.1). Velocities are per frame, so no frame period is needed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterConfig {
    /// Position/orientation correction gain `alpha` in (0, 1] (1 = no smoothing).
    pub alpha: f64,
    /// Velocity correction gain `beta` in [0, 2 - alpha) (per frame, 0 = no velocity).
    pub beta: f64,
}

/// Configuration of a least-squares VCC law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LsqConfig {
    /// Where the centre comes from.
    pub centre: CentreSource,
    /// Gauss-Newton iterations of the pixel-space pose fit after the Kabsch start (eq LS-4;
    /// 0 = the Kabsch pose itself). Used with [`CentreSource::AllRays`] only.
    pub gauss_newton_iters: u8,
    /// The pose filter, if any.
    pub filter: Option<FilterConfig>,
    /// Position gain `lambda`, 1/s.
    pub lambda: f64,
    /// Orientation gain `lambda_w`, 1/s.
    pub lambda_w: f64,
}

/// The least-squares presets (docs/method.md §6.1), beside those of [`crate::servo::VccPreset`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LsqPreset {
    /// Orientation from all four corners (weighted Kabsch), centre as the existing presets.
    Kabsch,
    /// The pose (orientation and centre) from all rays: the Kabsch pose refined by two
    /// Gauss-Newton steps on the 16 pixel residuals (eq LS-4).
    Lsq,
    /// [`LsqPreset::Lsq`] with the constant-velocity filter (`alpha = 0.5`, `beta = 0.1`).
    LsqFiltered,
}

impl LsqPreset {
    /// All least-squares presets.
    pub const ALL: [LsqPreset; 3] = [LsqPreset::Kabsch, LsqPreset::Lsq, LsqPreset::LsqFiltered];

    /// The preset's name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            LsqPreset::Kabsch => "vcc_kabsch_log",
            LsqPreset::Lsq => "vcc_lsq_log",
            LsqPreset::LsqFiltered => "vcc_lsq_filt",
        }
    }

    /// The configuration with gain `lambda` (1/s) for both channels.
    pub fn config(self, lambda: f64) -> LsqConfig {
        let (centre, gauss_newton_iters, filter) = match self {
            LsqPreset::Kabsch => (CentreSource::Diagonals, 0, None),
            LsqPreset::Lsq => (CentreSource::AllRays, 2, None),
            LsqPreset::LsqFiltered => (
                CentreSource::AllRays,
                2,
                Some(FilterConfig {
                    alpha: 0.5,
                    beta: 0.1,
                }),
            ),
        };
        LsqConfig {
            centre,
            gauss_newton_iters,
            filter,
            lambda,
            lambda_w: lambda,
        }
    }
}

/// The four corners of an observation triangulated by the midpoint of their two rays (m, frame
/// 0, from undistorted pixels), with the weight of each (eq LS-1): `w_i = 1 / tr((A_i^T A_i)^-1)`
/// where `A_i` (4x3, px/m) stacks both cameras' pixel Jacobians at `p_i`, so `(A_i^T A_i)^-1` is
/// the triangulation covariance for 1 px i.i.d. pixel noise (m^2).
///
/// Errors: non-finite pixels, undistortion, parallel rays, a corner behind a camera or the virtual
/// focal plane ([`VccModel::check_depths`]), [`Error::Singular`] for a degenerate `A_i^T A_i`.
pub fn triangulate_weighted(
    model: &VccModel,
    obs: &StereoObservation,
) -> Result<([Vec3; CORNERS], [f64; CORNERS])> {
    let (l, r) = undistorted(model, obs)?;
    triangulate_weighted_ideal(model, &l, &r)
}

/// The undistorted (ideal) corner pixels of both images, px.
fn undistorted(
    model: &VccModel,
    obs: &StereoObservation,
) -> Result<([Vec2; CORNERS], [Vec2; CORNERS])> {
    let rig = model.rig();
    let mut l = [Vec2::zeros(); CORNERS];
    let mut r = [Vec2::zeros(); CORNERS];
    for ((li, ri), (lo, ro)) in l
        .iter_mut()
        .zip(r.iter_mut())
        .zip(obs.left.iter().zip(obs.right.iter()))
    {
        *li = rig.left.undistort_pixel(lo)?;
        *ri = rig.right.undistort_pixel(ro)?;
    }
    Ok((l, r))
}

/// [`triangulate_weighted`] from undistorted pixels.
fn triangulate_weighted_ideal(
    model: &VccModel,
    left: &[Vec2; CORNERS],
    right: &[Vec2; CORNERS],
) -> Result<([Vec3; CORNERS], [f64; CORNERS])> {
    let rig = model.rig();
    let mut p = [Vec3::zeros(); CORNERS];
    let mut w = [0.0; CORNERS];
    for ((pi, wi), (li, ri)) in p
        .iter_mut()
        .zip(w.iter_mut())
        .zip(left.iter().zip(right.iter()))
    {
        *pi = rig.triangulate_midpoint(li, ri)?;
        model.check_depths(pi)?;
        let a_l = object_rows_labelled(&rig.left, pi, pi, 0)?;
        let a_r = object_rows_labelled(&rig.right, pi, pi, 1)?;
        let a_l = a_l.fixed_columns::<3>(0);
        let a_r = a_r.fixed_columns::<3>(0);
        let n: Mat3 = a_l.transpose() * a_l + a_r.transpose() * a_r;
        let cov = Lu::<3>::new(&n)?.inverse();
        let tr = cov.trace();
        if !(tr > 0.0 && tr.is_finite()) {
            return Err(Error::Singular);
        }
        *wi = 1.0 / tr;
    }
    Ok((p, w))
}

/// The weighted least-squares rotation (Kabsch/Horn, eq LS-2): the `R` in SO(3) minimising
/// `sum_i w_i |R (q_i - qbar) - (p_i - pbar)|^2` with `pbar`, `qbar` the `w`-weighted centroids of
/// `p` (current, m) and `q` (reference, m). With `H = sum_i w_i (p_i - pbar)(q_i - qbar)^T =
/// U S V^T` ([`jacobi_svd`]) and the columns ordered by decreasing `s`,
/// `R = u_1 v_1^T + u_2 v_2^T + (u_1 x u_2)(v_1 x v_2)^T` (the `diag(1, 1, det)` correction of
/// Kabsch written so that a planar marker, `s_3 = 0`, needs no third singular vector).
/// Returns `(R, pbar, qbar)`.
///
/// Errors: [`Error::NonFinite`]; [`Error::InvalidParameter`] for negative or all-zero weights;
/// [`Error::DegenerateFrame`] if the points are collinear (`s_2 <= 1e-9 s_1`).
pub fn weighted_kabsch(
    p: &[Vec3; CORNERS],
    q: &[Vec3; CORNERS],
    w: &[f64; CORNERS],
) -> Result<(Mat3, Vec3, Vec3)> {
    let mut wsum = 0.0;
    let mut pbar = Vec3::zeros();
    let mut qbar = Vec3::zeros();
    for ((pi, qi), &wi) in p.iter().zip(q.iter()).zip(w.iter()) {
        finite(pi)?;
        finite(qi)?;
        if !wi.is_finite() {
            return Err(Error::NonFinite);
        }
        if wi < 0.0 {
            return Err(Error::InvalidParameter);
        }
        wsum += wi;
        pbar += pi * wi;
        qbar += qi * wi;
    }
    if !(wsum > 0.0) {
        return Err(Error::InvalidParameter);
    }
    pbar /= wsum;
    qbar /= wsum;
    let mut h = Mat3::zeros();
    for ((pi, qi), &wi) in p.iter().zip(q.iter()).zip(w.iter()) {
        h += (pi - pbar) * (qi - qbar).transpose() * (wi / wsum);
    }
    let (wm, s, v) = jacobi_svd(&h)?;
    // order the singular values: i1 >= i2 >= the third
    let mut idx = [0usize, 1, 2];
    idx.sort_unstable_by(|&a, &b| {
        let sa = s.get(a).copied().unwrap_or(0.0);
        let sb = s.get(b).copied().unwrap_or(0.0);
        sb.total_cmp(&sa)
    });
    let [i1, i2, _] = idx;
    let s1 = s.get(i1).copied().unwrap_or(0.0);
    let s2 = s.get(i2).copied().unwrap_or(0.0);
    if !(s1 > 0.0 && s2 > 1e-9 * s1) {
        return Err(Error::DegenerateFrame);
    }
    let u1: Vec3 = wm.column(i1) / s1;
    let u2: Vec3 = wm.column(i2) / s2;
    let v1: Vec3 = v.column(i1).into_owned();
    let v2: Vec3 = v.column(i2).into_owned();
    let r = u1 * v1.transpose() + u2 * v2.transpose() + u1.cross(&u2) * v1.cross(&v2).transpose();
    finite(&r)?;
    Ok((orthonormalize(&r), pbar, qbar))
}

/// The pose of the marker relative to the taught one from an observation (docs/method.md §6.1):
/// `R_s` = [`weighted_kabsch`] of the reference corners `q` onto the triangulated ones, and the
/// all-rays centre `p_o = pbar_w + R_s (0 - qbar_w)` (eq LS-3; the reference corners are centred
/// on the taught centre, so the reference centre is 0); then `iters` Gauss-Newton steps of
/// [`refine_pose`]. Returns `(R_s, p_o)`.
///
/// Errors: those of [`triangulate_weighted`], [`weighted_kabsch`] and [`refine_pose`].
pub fn ls_pose(
    model: &VccModel,
    obs: &StereoObservation,
    q: &[Vec3; CORNERS],
    iters: u8,
) -> Result<(Mat3, Vec3)> {
    let (l, r) = undistorted(model, obs)?;
    let (p, w) = triangulate_weighted_ideal(model, &l, &r)?;
    let (rot, pbar, qbar) = weighted_kabsch(&p, q, &w)?;
    let p_o = pbar - rot * qbar;
    finite(&p_o)?;
    refine_pose(model, &l, &r, q, rot, p_o, iters)
}

/// Gauss-Newton on the 16 pixel residuals (eq LS-4): with the corners `c_i = p_o + R q_i`, the
/// predicted ideal pixels `s(R, p_o)` in the order of [`crate::ibvs::feature_vector`] and
/// `L = ` [`crate::ibvs::stack`]`(c, p_o)` (their Jacobian with respect to the twist `[v; w]`),
/// each step solves `(L^T L) [dv; dw] = L^T (s_meas - s)` (6x6 LU) and updates
/// `p_o += dv`, `R = exp(dw) R`. Under i.i.d. pixel noise this is the maximum-likelihood pose, the
/// same fit the classical law's equilibrium makes. Returns `(R, p_o)`.
///
/// Errors: a corner behind a camera, non-finite values, [`Error::Singular`].
pub fn refine_pose(
    model: &VccModel,
    left: &[Vec2; CORNERS],
    right: &[Vec2; CORNERS],
    q: &[Vec3; CORNERS],
    r0: Mat3,
    p0: Vec3,
    iters: u8,
) -> Result<(Mat3, Vec3)> {
    let rig = model.rig();
    let s_meas = crate::ibvs::feature_vector::<CORNERS, 16>(left, right);
    let (mut r, mut p) = (r0, p0);
    for _ in 0..iters {
        let mut c = [Vec3::zeros(); CORNERS];
        let mut pl = [Vec2::zeros(); CORNERS];
        let mut pr = [Vec2::zeros(); CORNERS];
        for (((ci, qi), li), ri) in c
            .iter_mut()
            .zip(q.iter())
            .zip(pl.iter_mut())
            .zip(pr.iter_mut())
        {
            *ci = p + r * qi;
            *li = rig.left.project_ideal_labelled(ci, 0)?;
            *ri = rig.right.project_ideal_labelled(ci, 1)?;
        }
        let s = crate::ibvs::feature_vector::<CORNERS, 16>(&pl, &pr);
        let l = crate::ibvs::stack::<CORNERS, 16>(rig, &c, &p)?;
        let lt = l.transpose();
        let n: crate::Mat6 = lt * l;
        let b: Vec6 = lt * (s_meas - s);
        finite(&b)?;
        let d = crate::linalg::Lu::<6>::new(&n)?.solve(&b);
        finite(&d)?;
        p += Vec3::new(d.x, d.y, d.z);
        r = orthonormalize(&(exp(&Vec3::new(d.w, d.a, d.b)) * r));
    }
    Ok((r, p))
}

/// The state of the alpha-beta filter: pose and per-frame velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FilterState {
    p: Vec3,
    dp: Vec3,
    r: Mat3,
    dr: Vec3,
}

/// The least-squares VCC law (docs/method.md §6.1): eq (13) on `X_s(p_o)` and the log orientation
/// law on `e_w = log(R_s R_sd^T)`, `J_w = I`. `R_s` is the rotation from the taught pose, and
/// `X_sd`, `R_sd` are what the same estimator measures on the taught observation (`R_sd = I`
/// with a correct rig), so the taught pixels are an exact equilibrium even with a calibration
/// error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LsqLaw {
    model: VccModel,
    cfg: LsqConfig,
    /// Taught corners minus the taught centre (m, frame 0).
    q: [Vec3; CORNERS],
    /// `X_sd`, px.
    xs_d: Vec3,
    /// `R_sd`: the rotation the same estimator measures on the taught observation (`I` up to
    /// rounding with the true rig; not `I` under a calibration error).
    r_sd: Mat3,
    state: Option<FilterState>,
    diag: VccDiagnostics,
}

impl LsqLaw {
    /// A law for the model, configuration and taught observation. The reference corners are the
    /// taught corners (midpoint-triangulated) minus their mean; `X_sd` and `R_sd` are the law's own
    /// measurement of the taught observation.
    ///
    /// Errors: [`Error::NonFinite`] or [`Error::InvalidParameter`] for bad gains, filter gains
    /// (`alpha` in (0, 1], `beta` in [0, 2 - alpha)) or more than 8 Gauss-Newton iterations; those
    /// of the triangulation.
    pub fn new(model: VccModel, cfg: LsqConfig, desired: &StereoObservation) -> Result<Self> {
        if !(cfg.lambda.is_finite() && cfg.lambda_w.is_finite()) {
            return Err(Error::NonFinite);
        }
        if !(cfg.lambda > 0.0 && cfg.lambda_w > 0.0) {
            return Err(Error::InvalidParameter);
        }
        if let Some(f) = cfg.filter
            && !(f.alpha > 0.0 && f.alpha <= 1.0 && f.beta >= 0.0 && f.beta < 2.0 - f.alpha)
        {
            return Err(Error::InvalidParameter);
        }
        if cfg.gauss_newton_iters > 8 {
            return Err(Error::InvalidParameter);
        }
        let (p, _) = triangulate_weighted(&model, desired)?;
        let mean = p.iter().fold(Vec3::zeros(), |a, b| a + b) / CORNERS as f64;
        let mut q = p;
        for qi in q.iter_mut() {
            *qi -= mean;
        }
        let mut law = Self {
            model,
            cfg,
            q,
            xs_d: Vec3::zeros(),
            r_sd: Mat3::identity(),
            state: None,
            diag: VccDiagnostics::default(),
        };
        // the taught values come from the same estimator as the current ones, so that the taught
        // pixels give a zero error even with a wrong calibration (the goal is taught in the images)
        let (r_sd, p_d) = law.measure(desired)?;
        law.r_sd = r_sd;
        law.xs_d = match cfg.centre {
            CentreSource::AllRays => law.model.features_from_point(&p_d)?,
            CentreSource::Diagonals => law.model.marker_features(desired)?.centre,
        };
        Ok(law)
    }

    /// The configuration.
    pub fn config(&self) -> &LsqConfig {
        &self.cfg
    }

    /// Diagnostics of the last successful step (`sin_theta` is that of `R_s`'s ZYZ angles).
    pub fn diagnostics(&self) -> &VccDiagnostics {
        &self.diag
    }

    /// Forgets the filter state (the next frame initialises it).
    pub fn reset(&mut self) {
        self.state = None;
    }

    /// The measured pose `(R_s, p_o)` of one observation, before filtering.
    pub fn measure(&self, obs: &StereoObservation) -> Result<(Mat3, Vec3)> {
        let iters = match self.cfg.centre {
            CentreSource::AllRays => self.cfg.gauss_newton_iters,
            CentreSource::Diagonals => 0,
        };
        let (r, p_ls) = ls_pose(&self.model, obs, &self.q, iters)?;
        let p_o = match self.cfg.centre {
            CentreSource::AllRays => p_ls,
            CentreSource::Diagonals => {
                let f = self.model.marker_features(obs)?;
                self.model.triangulate(&f.centre)?
            }
        };
        Ok((r, p_o))
    }

    /// One control step from a new camera frame (for the filtered preset, one frame period after
    /// the previous one).
    pub fn step(&mut self, obs: &StereoObservation) -> Result<Twist> {
        let (r_m, p_m) = self.measure(obs)?;
        let (r, p) = match (self.cfg.filter, self.state) {
            (Some(f), Some(s)) => {
                let p_pred = s.p + s.dp;
                let r_pred = orthonormalize(&(exp(&s.dr) * s.r));
                let res_p = p_m - p_pred;
                let res_r = log(&(r_m * r_pred.transpose()))?;
                let next = FilterState {
                    p: p_pred + res_p * f.alpha,
                    dp: s.dp + res_p * f.beta,
                    r: orthonormalize(&(exp(&(res_r * f.alpha)) * r_pred)),
                    dr: s.dr + res_r * f.beta,
                };
                finite(&next.p)?;
                finite(&next.r)?;
                self.state = Some(next);
                (next.r, next.p)
            }
            (Some(_), None) => {
                self.state = Some(FilterState {
                    p: p_m,
                    dp: Vec3::zeros(),
                    r: r_m,
                    dr: Vec3::zeros(),
                });
                (r_m, p_m)
            }
            (None, _) => (r_m, p_m),
        };
        self.control(&r, &p)
    }

    /// One control step between camera frames: the filter predicts the pose `fraction` of a frame
    /// period ahead of its last estimate (constant velocity) without correcting it. Errors with
    /// [`Error::InvalidParameter`] if the law has no filter or no frame yet, or `fraction` is not
    /// in `[0, 1]`.
    pub fn step_predict(&mut self, fraction: f64) -> Result<Twist> {
        let (Some(_), Some(s)) = (self.cfg.filter, self.state) else {
            return Err(Error::InvalidParameter);
        };
        if !(0.0..=1.0).contains(&fraction) {
            return Err(Error::InvalidParameter);
        }
        let p = s.p + s.dp * fraction;
        let r = orthonormalize(&(exp(&(s.dr * fraction)) * s.r));
        self.control(&r, &p)
    }

    /// The law at pose estimate `(R_s, p_o)`: the §2.4 checks at `p_o`, then eq (13) and the log law.
    fn control(&mut self, r_s: &Mat3, p_o: &Vec3) -> Result<Twist> {
        let xs = self.model.features_from_point(p_o)?;
        let (_, j_x_inv, check) = self.model.jacobian_checked_inverse(p_o)?;
        let e_p = xs - self.xs_d;
        let e_w = log(&(r_s * self.r_sd.transpose()))?;
        let t = Twist {
            v: -(j_x_inv * e_p * self.cfg.lambda),
            w: -(e_w * self.cfg.lambda_w),
        };
        if !t.is_finite() {
            return Err(Error::NonFinite);
        }
        let a = zyz_from_rotation(r_s);
        self.diag = VccDiagnostics {
            cond: check.cond,
            near_singular: check.near_singular,
            min_depth: check.z,
            min_virtual_depth: check.d,
            error: Vec6::new(e_p.x, e_p.y, e_p.z, e_w.x, e_w.y, e_w.z),
            sin_theta: libm::sin(a.y),
            p_o: *p_o,
        };
        Ok(t)
    }
}
