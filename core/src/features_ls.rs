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

/// The switching (hybrid) law of docs/method.md §6.1 (LS-6): far from the goal the
/// triangulated features of `vcc_kabsch_log` (no spurious equilibria under a calibration error),
/// near it the pixel-space fit, warm-started from the previous frame (no jumps between the two
/// minima of the planar-marker fit under noise). The distance to the goal is that of the
/// low-pass filtered triangulated pose error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwitchConfig {
    /// Position radius of the near region, m (distance `d` = the larger of the centre error over
    /// `r_pos` and the rotation angle over `r_ang`).
    pub r_pos: f64,
    /// Angle radius of the near region, rad.
    pub r_ang: f64,
    /// The near mode is entered at `d < 1` and left at `d > hysteresis` (> 1).
    pub hysteresis: f64,
    /// Per-frame gain `a` in (0, 1] of the low-pass filter of the triangulated error
    /// (`ebar += a (e - ebar)`; 1 = unfiltered).
    pub smoothing: f64,
    /// Gauss-Newton iterations per frame in the near mode, from the previous frame's pose (1..=8).
    pub warm_iters: u8,
    /// After this many exits from the near mode the law stays in the far mode (a latch: at most
    /// `2 max_exits` switches, so the far law's convergence decides the end of every run).
    pub max_exits: u8,
    /// The consistency test of the near mode: it is also left when, for `persist` frames in a
    /// row, the filtered triangulated distance exceeds `floor` and `ratio` times the fit's own
    /// (unfiltered) distance to its goal: the fit sits at or creeps towards an equilibrium that
    /// the triangulated features do not share (a second minimum of the pixel fit under a
    /// calibration error). Under noise the unfiltered fit distance fluctuates frame by frame, so
    /// the test does not hold for long.
    pub floor: f64,
    /// See [`SwitchConfig::floor`] (> 1).
    pub ratio: f64,
    /// See [`SwitchConfig::floor`], frames (>= 1).
    pub persist: u16,
    /// The progress test of the near mode: it is also left when the filtered triangulated
    /// distance `d` has not fallen below `stall_ratio` times its value at the last progress mark
    /// for `stall_frames` frames in a row while `d > stall_floor`. Under a calibration error the
    /// pixel fit's pose and the true pose are coupled (a rotation about the marker centre moves
    /// the fitted centre), and on some poses the near-mode loop is an undamped oscillation
    /// (docs/method.md §6.1 LS-6); the far law has no such coupling. A converging near mode
    /// halves `d` every `ln 2 / lambda` (0.14 s at 5 1/s), so it does not trip the test; pixel
    /// noise does not either, because a frame counts only while `d` also exceeds the noise level
    /// of [`SwitchConfig::stall_noise`] (the preset's floor is 0.02; session 12 had 0.3 without
    /// the noise term, which left oscillations below 0.3 unconverged and fired on 1 px noise).
    pub stall_floor: f64,
    /// See [`SwitchConfig::stall_floor`], in (0, 1).
    pub stall_ratio: f64,
    /// See [`SwitchConfig::stall_floor`], frames (>= 1).
    pub stall_frames: u16,
    /// The noise-aware progress test (docs/method.md §6.1 LS-6b): the test counts a frame as
    /// stalled only while `d` also exceeds `stall_noise` times the noise level of `d`, estimated
    /// from the second differences of the unfiltered triangulated error (a smooth motion has
    /// nearly none, i.i.d. pixel noise gives `6 sigma^2`). `0` = the plain test of session 12
    /// (finite, >= 0).
    pub stall_noise: f64,
    /// The progress test looks at a peak-hold envelope of `d` rather than `d` itself (LS-6b):
    /// `env = max(d, stall_decay env)` per frame in the near mode, so that an oscillation whose
    /// `d` passes near zero every half period does not reset the test; `0` = `d` itself, in
    /// [0, 1). A converging near mode still halves `env` every `ln 2 / -ln stall_decay` frames.
    pub stall_decay: f64,
    /// The near-mode pose filter (LS-6b): per frame the previous filtered pose is moved by the
    /// twist the law commanded at the previous frame, applied for `frame_period`, and corrected
    /// by `near_gain` times the residual to the warm fit. `1` = no filter (the fit itself), in
    /// (0, 1].
    pub near_gain: f64,
    /// The period between the law's frames, during which the commanded twist is applied, s
    /// (> 0; the preset: 10 ms, the Monte Carlo protocol's; the kinematic simulator sets its
    /// step through [`Law::set_frame_period`](crate::servo::Law::set_frame_period)). Used by
    /// the near-mode filter only.
    pub frame_period: f64,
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
    /// The far/near switching of LS-6, if any (then `centre` is [`CentreSource::AllRays`],
    /// `filter` is `None` and `gauss_newton_iters` is the cold fit's count on entering the near
    /// mode and on the taught observation).
    pub switch: Option<SwitchConfig>,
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
    /// The switching law (LS-6): [`LsqPreset::Kabsch`]'s features while the filtered
    /// triangulated error exceeds 20 mm or 8 deg (left at 1.5 times that), else the pixel-space
    /// fit (six cold Gauss-Newton steps on entering, then two per frame from the previous pose),
    /// low-pass filtered with gain 0.1 per frame around the motion the law commanded (LS-6b,
    /// frame period 10 ms), with the noise-aware progress test.
    Hybrid,
}

impl LsqPreset {
    /// All least-squares presets.
    pub const ALL: [LsqPreset; 4] = [
        LsqPreset::Kabsch,
        LsqPreset::Lsq,
        LsqPreset::LsqFiltered,
        LsqPreset::Hybrid,
    ];

    /// The preset's name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            LsqPreset::Kabsch => "vcc_kabsch_log",
            LsqPreset::Lsq => "vcc_lsq_log",
            LsqPreset::LsqFiltered => "vcc_lsq_filt",
            LsqPreset::Hybrid => "vcc_lsq_hyb",
        }
    }

    /// The configuration with gain `lambda` (1/s) for both channels.
    pub fn config(self, lambda: f64) -> LsqConfig {
        let switch = match self {
            LsqPreset::Hybrid => Some(SwitchConfig {
                r_pos: 0.02,
                r_ang: 8f64.to_radians(),
                hysteresis: 1.5,
                smoothing: 0.05,
                warm_iters: 2,
                max_exits: 1,
                floor: 0.05,
                ratio: 2.0,
                persist: 50,
                stall_floor: 0.02,
                stall_ratio: 0.5,
                stall_frames: 40,
                stall_noise: 3.0,
                stall_decay: 0.97,
                near_gain: 0.1,
                frame_period: 0.01,
            }),
            _ => None,
        };
        let (centre, gauss_newton_iters, filter) = match self {
            LsqPreset::Kabsch => (CentreSource::Diagonals, 0, None),
            LsqPreset::Lsq => (CentreSource::AllRays, 2, None),
            LsqPreset::Hybrid => (CentreSource::AllRays, 6, None),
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
            switch,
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
    /// The law's own measurement of the taught centre, m, frame 0 (LS-6's consistency test).
    p_d: Vec3,
    /// `R_sd`: the rotation the same estimator measures on the taught observation (`I` up to
    /// rounding with the true rig; not `I` under a calibration error).
    r_sd: Mat3,
    state: Option<FilterState>,
    /// LS-6: the taught values of the far (triangulated) features and the switching state.
    far: FarGoal,
    sw: SwitchState,
    diag: VccDiagnostics,
}

/// The taught values of the far features of LS-6 (those of `vcc_kabsch_log`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct FarGoal {
    /// `X_sd(o)` of the diagonals, px.
    xs_d: Vec3,
    /// The triangulated taught centre, m, frame 0.
    p_d: Vec3,
    /// The Kabsch rotation of the taught observation.
    r_sd: Mat3,
}

/// The state of LS-6's switch.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct SwitchState {
    /// In the near mode.
    near: bool,
    /// The filtered triangulated error `[p - p_d; log(R R_sd^T)]` (m, rad), once initialised.
    ebar: Option<Vec6>,
    /// The previous near-mode pose `(R_s, p_o)` (the warm start).
    warm: Option<(Mat3, Vec3)>,
    /// Exits from the near mode so far.
    exits: u8,
    /// Consecutive near-mode frames that failed the consistency test.
    inconsistent: u16,
    /// The progress test: `d` at the last progress mark.
    mark: f64,
    /// The progress test: frames since the last progress mark.
    stalled: u16,
    /// The last two unfiltered triangulated errors (newest first), for the noise estimate.
    e_prev: [Option<Vec6>; 2],
    /// The low-pass filtered squared second differences of the triangulated error, position
    /// and angle channels, each over its radius squared (LS-6b).
    dd2: [f64; 2],
    /// The filtered near-mode pose `(R, p_o)` (LS-6b), while in the near mode.
    filt: Option<(Mat3, Vec3)>,
    /// The twist returned by the last step (zero after an error: the caller applies zero).
    last: Option<Twist>,
    /// The peak-hold envelope of `d` of the progress test (LS-6b).
    env: f64,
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
        if let Some(w) = cfg.switch {
            let ok = w.r_pos > 0.0
                && w.r_ang > 0.0
                && w.hysteresis > 1.0
                && w.smoothing > 0.0
                && w.smoothing <= 1.0
                && (1..=8).contains(&w.warm_iters)
                && w.r_pos.is_finite()
                && w.r_ang.is_finite()
                && w.hysteresis.is_finite()
                && w.floor.is_finite()
                && w.floor > 0.0
                && w.ratio.is_finite()
                && w.ratio > 1.0
                && w.persist >= 1
                && w.stall_floor.is_finite()
                && w.stall_floor > 0.0
                && w.stall_ratio > 0.0
                && w.stall_ratio < 1.0
                && w.stall_frames >= 1
                && w.stall_noise.is_finite()
                && w.stall_noise >= 0.0
                && w.stall_decay >= 0.0
                && w.stall_decay < 1.0
                && w.near_gain > 0.0
                && w.near_gain <= 1.0
                && w.frame_period.is_finite()
                && w.frame_period > 0.0
                && cfg.filter.is_none()
                && cfg.centre == CentreSource::AllRays;
            if !ok {
                return Err(Error::InvalidParameter);
            }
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
            p_d: Vec3::zeros(),
            r_sd: Mat3::identity(),
            state: None,
            far: FarGoal {
                xs_d: Vec3::zeros(),
                p_d: Vec3::zeros(),
                r_sd: Mat3::identity(),
            },
            sw: SwitchState::default(),
            diag: VccDiagnostics::default(),
        };
        if cfg.switch.is_some() {
            let (r_k, p_k, xs_k) = law.measure_far(desired)?;
            law.far = FarGoal {
                xs_d: xs_k,
                p_d: p_k,
                r_sd: r_k,
            };
        }
        // the taught values come from the same estimator as the current ones, so that the taught
        // pixels give a zero error even with a wrong calibration (the goal is taught in the images)
        let (r_sd, p_d) = law.measure(desired)?;
        law.r_sd = r_sd;
        law.p_d = p_d;
        law.xs_d = match cfg.centre {
            CentreSource::AllRays => law.model.features_from_point(&p_d)?,
            CentreSource::Diagonals => law.model.marker_features(desired)?.centre,
        };
        Ok(law)
    }

    /// The reference corners `q_i` (taught corners minus their mean, m, frame 0).
    pub fn q_ref(&self) -> [Vec3; CORNERS] {
        self.q
    }

    /// The configuration.
    pub fn config(&self) -> &LsqConfig {
        &self.cfg
    }

    /// Diagnostics of the last successful step (`sin_theta` is that of `R_s`'s ZYZ angles).
    pub fn diagnostics(&self) -> &VccDiagnostics {
        &self.diag
    }

    /// Forgets the filter and switch state (the next frame initialises it).
    pub fn reset(&mut self) {
        self.state = None;
        self.sw = SwitchState::default();
    }

    /// LS-6b: sets the period between frames during which the law's twist is applied (s), for
    /// a loop whose frame period is not the preset's 10 ms (the near-mode filter predicts the
    /// pose with it; a wrong period costs accuracy: docs/method.md §6.1 LS-6b).
    ///
    /// Errors: [`Error::InvalidParameter`] without a switch or for a period that is not finite
    /// and positive.
    pub fn set_frame_period(&mut self, period: f64) -> Result<()> {
        match self.cfg.switch.as_mut() {
            Some(w) if period.is_finite() && period > 0.0 => {
                w.frame_period = period;
                Ok(())
            }
            _ => Err(Error::InvalidParameter),
        }
    }

    /// LS-6: whether the last step used the near (pixel-space fit) mode; always `false` without
    /// a switch.
    pub fn near_mode(&self) -> bool {
        self.sw.near
    }

    /// The far features of LS-6 (those of `vcc_kabsch_log`): the weighted Kabsch rotation, the
    /// triangulated centre of the diagonals (m, frame 0) and its `X_s(o)` (px).
    fn measure_far(&self, obs: &StereoObservation) -> Result<(Mat3, Vec3, Vec3)> {
        let (r, _) = ls_pose(&self.model, obs, &self.q, 0)?;
        let f = self.model.marker_features(obs)?;
        let p = self.model.triangulate(&f.centre)?;
        Ok((r, p, f.centre))
    }

    /// One step of the LS-6 switching law.
    fn step_switch(&mut self, sw: SwitchConfig, obs: &StereoObservation) -> Result<Twist> {
        let (r_k, p_k, xs_k) = self.measure_far(obs)?;
        let e_w = log(&(r_k * self.far.r_sd.transpose()))?;
        let e_p = p_k - self.far.p_d;
        let e = Vec6::new(e_p.x, e_p.y, e_p.z, e_w.x, e_w.y, e_w.z);
        let ebar = match self.sw.ebar {
            Some(b) => b + (e - b) * sw.smoothing,
            None => e,
        };
        finite(&ebar)?;
        self.sw.ebar = Some(ebar);
        let d_p = Vec3::new(ebar.x, ebar.y, ebar.z).norm() / sw.r_pos;
        let d_w = Vec3::new(ebar.w, ebar.a, ebar.b).norm() / sw.r_ang;
        let d = d_p.max(d_w);
        // LS-6b: the noise level of d from the second differences of the raw error
        if let [Some(e1), Some(e2)] = self.sw.e_prev {
            let dd = e - e1 * 2.0 + e2;
            let q = [
                Vec3::new(dd.x, dd.y, dd.z).norm_squared() / (sw.r_pos * sw.r_pos),
                Vec3::new(dd.w, dd.a, dd.b).norm_squared() / (sw.r_ang * sw.r_ang),
            ];
            for (m, qi) in self.sw.dd2.iter_mut().zip(q) {
                *m += (qi - *m) * sw.smoothing;
            }
        }
        self.sw.e_prev = [Some(e), self.sw.e_prev[0]];
        let [m_p, m_w] = self.sw.dd2;
        let d_noise = libm::sqrt(m_p.max(m_w) / 6.0 * sw.smoothing / (2.0 - sw.smoothing));
        finite(&Vec3::new(m_p, m_w, d_noise))?;
        let stall_floor = sw.stall_floor.max(sw.stall_noise * d_noise);
        if self.sw.near {
            let env = d.max(self.sw.env * sw.stall_decay);
            self.sw.env = env;
            if env < sw.stall_ratio * self.sw.mark || env <= stall_floor {
                self.sw.mark = env;
                self.sw.stalled = 0;
            } else {
                self.sw.stalled = self.sw.stalled.saturating_add(1);
            }
        } else {
            self.sw.env = d;
            self.sw.mark = d;
            self.sw.stalled = 0;
        }
        let near = if self.sw.near {
            d <= sw.hysteresis
                && self.sw.inconsistent < sw.persist
                && self.sw.stalled < sw.stall_frames
        } else {
            d < 1.0 && self.sw.exits < sw.max_exits
        };
        if self.sw.near && !near {
            self.sw.exits = self.sw.exits.saturating_add(1);
        }
        if !near {
            self.sw.inconsistent = 0;
        }
        if near {
            let (l, r) = undistorted(&self.model, obs)?;
            let warm = match self.sw.warm.filter(|_| self.sw.near) {
                Some((r0, p0)) => {
                    refine_pose(&self.model, &l, &r, &self.q, r0, p0, sw.warm_iters).ok()
                }
                None => None,
            };
            let (r_s, p_o) = match warm {
                Some(v) => v,
                None => self.measure(obs)?,
            };
            self.sw.warm = Some((r_s, p_o));
            // LS-6b: the filtered pose, predicted with the previous command
            let (r_f, p_f) = match (self.sw.filt.filter(|_| self.sw.near), self.sw.last) {
                (Some((r0, p0)), Some(u)) if sw.near_gain < 1.0 => {
                    let t = sw.frame_period;
                    let p_pred = p0 + u.v * t;
                    let r_pred = orthonormalize(&(exp(&(u.w * t)) * r0));
                    let res_r = log(&(r_s * r_pred.transpose()))?;
                    let p_f = p_pred + (p_o - p_pred) * sw.near_gain;
                    let r_f = orthonormalize(&(exp(&(res_r * sw.near_gain)) * r_pred));
                    finite(&p_f)?;
                    finite(&r_f)?;
                    (r_f, p_f)
                }
                _ => (r_s, p_o),
            };
            self.sw.filt = Some((r_f, p_f));
            self.sw.near = true;
            // the consistency test: the fit's own distance to its goal
            let dl_p = (p_o - self.p_d).norm() / sw.r_pos;
            let dl_w = log(&(r_s * self.r_sd.transpose()))?.norm() / sw.r_ang;
            let d_l = dl_p.max(dl_w);
            if d > sw.floor && d > sw.ratio * d_l {
                self.sw.inconsistent = self.sw.inconsistent.saturating_add(1);
            } else {
                self.sw.inconsistent = 0;
            }
            let t = self.control(&r_f, &p_f)?;
            Ok(t)
        } else {
            self.sw.near = false;
            self.sw.warm = None;
            self.sw.filt = None;
            self.control_far(&r_k, &p_k, &xs_k)
        }
    }

    /// The far law of LS-6: eq (13) on the diagonals' `X_s(o)` and the log law on the Kabsch
    /// rotation, against their taught values.
    fn control_far(&mut self, r_s: &Mat3, p_o: &Vec3, xs: &Vec3) -> Result<Twist> {
        let (_, j_x_inv, check) = self.model.jacobian_checked_inverse(p_o)?;
        let e_p = xs - self.far.xs_d;
        let e_w = log(&(r_s * self.far.r_sd.transpose()))?;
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
        if let Some(sw) = self.cfg.switch {
            let t = self.step_switch(sw, obs);
            // the caller applies zero on an error
            self.sw.last = Some(*t.as_ref().unwrap_or(&Twist::ZERO));
            return t;
        }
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
