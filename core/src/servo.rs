//! Kinematic P control laws (docs/method.md §5, §6; paper eq 13 and Sec IV-A). Each law turns a
//! stereo marker observation into the **object twist** `[v; w]` in frame 0 (`v` = velocity of the
//! marker centre o in m/s, `w` spatial angular velocity in rad/s).
//!
//! Every law is a fixed-size value with `step(&obs) -> Result<Twist>`; nothing allocates. On an
//! error the caller must command [`Twist::ZERO`] and report the error (docs/method.md §2.4).

use crate::camera::StereoRig;
use crate::error::{Error, Result, finite};
use crate::ibvs::{self, LhatVariant};
use crate::marker::{CORNERS, StereoObservation};
use crate::orientation::{
    ErrorKind, FrameKind, checked_frame, orientation_error, tri_log_error, visual_frame,
    zyz_sin_theta,
};
use crate::vcc::{JwOption, MarkerFeatures, VccModel};
use crate::{Mat3, Vec2, Vec3, Vec6};
use nalgebra::{SMatrix, SVector};

/// An object twist in frame 0: `v` (m/s) of the reference point o and spatial `w` (rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Twist {
    /// Linear velocity of o, m/s, frame 0.
    pub v: Vec3,
    /// Angular velocity, rad/s, frame 0 (spatial).
    pub w: Vec3,
}

impl Twist {
    /// The zero twist (commanded on any error).
    pub const ZERO: Twist = Twist {
        v: Vec3::new(0.0, 0.0, 0.0),
        w: Vec3::new(0.0, 0.0, 0.0),
    };

    /// `[v; w]` as a 6-vector.
    pub fn to_vec6(&self) -> Vec6 {
        Vec6::new(self.v.x, self.v.y, self.v.z, self.w.x, self.w.y, self.w.z)
    }

    /// True if all six components are finite.
    #[inline]
    pub fn is_finite(&self) -> bool {
        let (v, w) = (&self.v, &self.w);
        v.x.is_finite()
            && v.y.is_finite()
            && v.z.is_finite()
            && w.x.is_finite()
            && w.y.is_finite()
            && w.z.is_finite()
    }
}

/// Configuration of a VCC law (docs/method.md §6): frame construction, orientation error, `J_w` and
/// gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VccConfig {
    /// How `R_s` is built (§4.2).
    pub frame: FrameKind,
    /// How `e_w` is formed (§4.3).
    pub error: ErrorKind,
    /// The angular Jacobian (§4.1).
    pub jw: JwOption,
    /// If true and the rig has no paper frame, `J_w` falls back to `I` (presets that use the
    /// printed eq 12 do this, labelled in [`VccLaw::jw_fell_back`]); if false it is an error.
    pub jw_fallback_identity: bool,
    /// Sign of the visual y axis (`-1` = eq 15's `-y`).
    pub ysign: f64,
    /// Position gain `lambda`, 1/s.
    pub lambda: f64,
    /// Orientation gain `lambda_w`, 1/s (docs/method.md: `lambda_w = lambda`).
    pub lambda_w: f64,
}

/// The named presets of docs/method.md §6 (all with `ysign = -1`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum VccPreset {
    /// Raw eq (15) frame, printed `B`, printed eq (12) `J_w`: the paper as printed.
    PaperPrinted,
    /// Gram-Schmidt frame, correct `T`, printed eq (12) `J_w`.
    PaperT,
    /// Gram-Schmidt frame, log error, `J_w = I`.
    Log,
    /// Undistorted (first-order metric) frame, log error, `J_w = I`.
    UndistLog,
    /// Triangulated frame, `T` error, `J_w = I`.
    TriEulerT,
    /// Triangulated frame, log error, `J_w = I` (the default).
    #[default]
    TriLog,
}

impl VccPreset {
    /// All presets, in the order of docs/method.md §6.
    pub const ALL: [VccPreset; 6] = [
        VccPreset::PaperPrinted,
        VccPreset::PaperT,
        VccPreset::Log,
        VccPreset::UndistLog,
        VccPreset::TriEulerT,
        VccPreset::TriLog,
    ];

    /// The preset's name as used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            VccPreset::PaperPrinted => "vcc_paper_printed",
            VccPreset::PaperT => "vcc_paper_T",
            VccPreset::Log => "vcc_log",
            VccPreset::UndistLog => "vcc_undist_log",
            VccPreset::TriEulerT => "vcc_tri_eulerT",
            VccPreset::TriLog => "vcc_tri_log",
        }
    }

    /// The preset of a name (see [`VccPreset::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The configuration with gain `lambda` (1/s) for both channels.
    pub fn config(self, lambda: f64) -> VccConfig {
        let (frame, error, jw) = match self {
            VccPreset::PaperPrinted => (
                FrameKind::PaperPrintedRaw,
                ErrorKind::PaperPrintedB,
                JwOption::PaperPrintedJw,
            ),
            VccPreset::PaperT => (FrameKind::Gs, ErrorKind::EulerT, JwOption::PaperPrintedJw),
            VccPreset::Log => (FrameKind::Gs, ErrorKind::Log, JwOption::Identity),
            VccPreset::UndistLog => (FrameKind::Undist, ErrorKind::Log, JwOption::Identity),
            VccPreset::TriEulerT => (FrameKind::Tri, ErrorKind::EulerT, JwOption::Identity),
            VccPreset::TriLog => (FrameKind::Tri, ErrorKind::Log, JwOption::Identity),
        };
        VccConfig {
            frame,
            error,
            jw,
            jw_fallback_identity: true,
            ysign: -1.0,
            lambda,
            lambda_w: lambda,
        }
    }
}

/// What the last successful [`VccLaw::step`] measured.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VccDiagnostics {
    /// `cond(J_X(p_o))`.
    pub cond: f64,
    /// `cond > warn_cond` (docs/method.md §2.4).
    pub near_singular: bool,
    /// Smallest left depth `Z` over o and the corners, m.
    pub min_depth: f64,
    /// Smallest virtual depth `D` over o and the corners, m.
    pub min_virtual_depth: f64,
    /// Visual error `[X_s(o) - X_sd(o); e_w]` (px, px, px, rad, rad, rad).
    pub error: Vec6,
    /// `sin theta_s` of the current visual frame's ZYZ angles (docs/method.md §4.3).
    pub sin_theta: f64,
    /// Triangulated centre `p_o`, m, frame 0.
    pub p_o: Vec3,
}

/// The VCC kinematic P-law (eq 13): `v = -lambda J_X(p_o)^-1 (X_s(o) - X_sd(o))`,
/// `w = -lambda_w J_w^-1 e_w`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VccLaw {
    model: VccModel,
    cfg: VccConfig,
    j_w: Mat3,
    j_w_inv: Mat3,
    jw_fell_back: bool,
    xs_d: Vec3,
    r_sd: Mat3,
    /// `R_sd^T` (for [`tri_log_error`]).
    r_sd_t: Mat3,
    diag: VccDiagnostics,
}

fn check_gains(lambda: f64, lambda_w: f64) -> Result<()> {
    if !(lambda.is_finite() && lambda_w.is_finite()) {
        return Err(Error::NonFinite);
    }
    if !(lambda > 0.0 && lambda_w > 0.0) {
        return Err(Error::InvalidParameter);
    }
    Ok(())
}

impl VccLaw {
    /// A law for the model, configuration and desired (taught) observation.
    pub fn new(model: VccModel, cfg: VccConfig, desired: &StereoObservation) -> Result<Self> {
        let f = model.marker_features(desired)?;
        Self::from_features(model, cfg, &f)
    }

    /// A law from the desired composite features directly.
    pub fn from_features(
        model: VccModel,
        cfg: VccConfig,
        desired: &MarkerFeatures,
    ) -> Result<Self> {
        check_gains(cfg.lambda, cfg.lambda_w)?;
        if !(cfg.ysign == 1.0 || cfg.ysign == -1.0) {
            return Err(Error::InvalidParameter);
        }
        let (j_w, jw_fell_back) = match model.j_w(cfg.jw) {
            Ok(j) => (j, false),
            Err(Error::NoPaperFrame) if cfg.jw_fallback_identity => (Mat3::identity(), true),
            Err(e) => return Err(e),
        };
        let r_sd = visual_frame(&model, desired, cfg.frame, cfg.ysign)?;
        let j_w_inv = crate::linalg::Lu::<3>::new(&j_w)?.inverse();
        Ok(Self {
            model,
            cfg,
            j_w,
            j_w_inv,
            jw_fell_back,
            xs_d: desired.centre,
            r_sd,
            r_sd_t: r_sd.transpose(),
            diag: VccDiagnostics::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &VccConfig {
        &self.cfg
    }

    /// The VCC model used by the law.
    pub fn model(&self) -> &VccModel {
        &self.model
    }

    /// The `J_w` in use.
    pub fn j_w(&self) -> &Mat3 {
        &self.j_w
    }

    /// True if the configured `J_w` needed a paper frame the rig lacks and `I` is used instead.
    pub fn jw_fell_back(&self) -> bool {
        self.jw_fell_back
    }

    /// Desired centre feature `X_sd(o)`, px.
    pub fn desired_centre(&self) -> &Vec3 {
        &self.xs_d
    }

    /// Desired visual frame `R_sd`.
    pub fn desired_frame(&self) -> &Mat3 {
        &self.r_sd
    }

    /// Diagnostics of the last successful step.
    pub fn diagnostics(&self) -> &VccDiagnostics {
        &self.diag
    }

    /// One control step from measured pixels. Checks `Z` and `D` of o and every corner and the
    /// conditioning of `J_X` (docs/method.md §2.4) before inverting; returns the twist, never a
    /// non-finite one.
    pub fn step(&mut self, obs: &StereoObservation) -> Result<Twist> {
        let f = self.model.marker_features(obs)?;
        self.step_features(&f)
    }

    /// One control step from composite features.
    ///
    /// With [`FrameKind::Tri`] and [`ErrorKind::Log`] the frame, the orientation error and
    /// `sin theta_s` come from [`tri_log_error`] (the same values and errors as
    /// [`checked_frame`], [`orientation_error`] and [`zyz_sin_theta`]).
    pub fn step_features(&mut self, f: &MarkerFeatures) -> Result<Twist> {
        let m = self.model.check_marker(f)?;
        let e_p = f.centre - self.xs_d;
        let v = -(m.j_x_inv * e_p * self.cfg.lambda);
        let (e_w, sin_theta) =
            if self.cfg.frame == FrameKind::Tri && self.cfg.error == ErrorKind::Log {
                let [p1, p2, p3, _] = m.corners;
                tri_log_error(&[p1, p2, p3], self.cfg.ysign, &self.r_sd_t)?
            } else {
                let r_s = checked_frame(&self.model, f, &m, self.cfg.frame, self.cfg.ysign)?;
                let e_w = orientation_error(self.cfg.error, &r_s, &self.r_sd)?;
                (e_w, zyz_sin_theta(&r_s))
            };
        let w = -(self.j_w_inv * e_w * self.cfg.lambda_w);
        let t = Twist { v, w };
        if !t.is_finite() {
            return Err(Error::NonFinite);
        }
        self.diag = VccDiagnostics {
            cond: m.check.cond,
            near_singular: m.check.near_singular,
            min_depth: m.min_depth,
            min_virtual_depth: m.min_virtual_depth,
            error: Vec6::new(e_p.x, e_p.y, e_p.z, e_w.x, e_w.y, e_w.z),
            sin_theta,
            p_o: m.p_o,
        };
        Ok(t)
    }
}

/// What the last successful [`ClassicalLaw::step_points`] measured.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ClassicalDiagnostics {
    /// `cond(L_hat)` (`s_max / s_min`).
    pub cond: f64,
    /// `|s - s_d|`, px.
    pub error_norm: f64,
    /// Triangulated centre o (mean of the corners), m, frame 0.
    pub o: Vec3,
}

/// The classical stereo IBVS law (docs/method.md §5, Sec IV-A.1): `u = -lambda pinv(L_hat)(s - s_d)`
/// over `N` points seen by both cameras (`R = 4 N` feature rows, `(u_l, v_l, u_r, v_r)` per point).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClassicalLaw<const N: usize, const R: usize> {
    rig: StereoRig,
    lambda: f64,
    variant: LhatVariant,
    pinv_threshold: f64,
    s_d: SVector<f64, R>,
    l_d: SMatrix<f64, R, 6>,
    diag: ClassicalDiagnostics,
}

/// The classical law on the four marker corners (16 x 6 interaction matrix).
pub type ClassicalLaw4 = ClassicalLaw<CORNERS, { 4 * CORNERS }>;

/// Default relative singular-value threshold of the pseudo-inverse.
pub const PINV_THRESHOLD: f64 = 1e-9;

impl<const N: usize, const R: usize> ClassicalLaw<N, R>
where
    nalgebra::Const<R>: nalgebra::DimMin<nalgebra::Const<6>, Output = nalgebra::Const<6>>,
{
    /// A law for the estimated rig from desired measured pixels (`desired_left/right`, px).
    /// The desired interaction matrix uses the triangulated desired corners.
    pub fn new(
        rig: StereoRig,
        lambda: f64,
        variant: LhatVariant,
        desired_left: &[Vec2; N],
        desired_right: &[Vec2; N],
    ) -> Result<Self> {
        check_gains(lambda, lambda)?;
        let (l, r) = undistort_all(&rig, desired_left, desired_right)?;
        let (corners, o) = ibvs::triangulate_corners(&rig, &l, &r)?;
        let l_d = ibvs::stack::<N, R>(&rig, &corners, &o)?;
        let s_d = ibvs::feature_vector::<N, R>(&l, &r);
        Ok(Self {
            rig,
            lambda,
            variant,
            pinv_threshold: PINV_THRESHOLD,
            s_d,
            l_d,
            diag: ClassicalDiagnostics::default(),
        })
    }

    /// The `L_hat` variant.
    pub fn variant(&self) -> LhatVariant {
        self.variant
    }

    /// Diagnostics of the last successful step.
    pub fn diagnostics(&self) -> &ClassicalDiagnostics {
        &self.diag
    }

    /// One control step from measured pixels of the `N` points in both images.
    pub fn step_points(&mut self, left: &[Vec2; N], right: &[Vec2; N]) -> Result<Twist> {
        let (l, r) = undistort_all(&self.rig, left, right)?;
        let s = ibvs::feature_vector::<N, R>(&l, &r);
        let e = s - self.s_d;
        let l_hat = if self.variant == LhatVariant::Desired {
            self.l_d
        } else {
            let (corners, o) = ibvs::triangulate_corners(&self.rig, &l, &r)?;
            let l_c = ibvs::stack::<N, R>(&self.rig, &corners, &o)?;
            self.diag.o = o;
            ibvs::lhat(self.variant, &l_c, &self.l_d)
        };
        let (u, cond) = ibvs::pinv_solve(&l_hat, &e, self.pinv_threshold)?;
        let u = -(u * self.lambda);
        let t = Twist {
            v: Vec3::new(u.x, u.y, u.z),
            w: Vec3::new(u.w, u.a, u.b),
        };
        if !t.is_finite() {
            return Err(Error::NonFinite);
        }
        self.diag.cond = cond;
        self.diag.error_norm = e.norm();
        Ok(t)
    }
}

impl ClassicalLaw4 {
    /// A four-corner law from a desired marker observation.
    pub fn from_observation(
        rig: StereoRig,
        lambda: f64,
        variant: LhatVariant,
        desired: &StereoObservation,
    ) -> Result<Self> {
        Self::new(rig, lambda, variant, &desired.left, &desired.right)
    }

    /// One control step from a marker observation.
    pub fn step(&mut self, obs: &StereoObservation) -> Result<Twist> {
        self.step_points(&obs.left, &obs.right)
    }
}

fn undistort_all<const N: usize>(
    rig: &StereoRig,
    left: &[Vec2; N],
    right: &[Vec2; N],
) -> Result<([Vec2; N], [Vec2; N])> {
    let mut l = *left;
    let mut r = *right;
    for (x, y) in l.iter_mut().zip(r.iter_mut()) {
        finite(x)?;
        finite(y)?;
        *x = rig.left.undistort_pixel(x)?;
        *y = rig.right.undistort_pixel(y)?;
    }
    Ok((l, r))
}

/// Any of the kinematic laws, as one fixed-size value (no boxing), for simulators and the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
// vcc-core has no heap, so the large variant cannot be boxed; a `Law` is built once per run.
#[allow(clippy::large_enum_variant)]
pub enum Law {
    /// The classical stereo IBVS baseline on four corners.
    Classical(ClassicalLaw4),
    /// A VCC law.
    Vcc(VccLaw),
    /// A least-squares VCC law (docs/method.md §6.1).
    Lsq(crate::features_ls::LsqLaw),
}

impl Law {
    /// One control step; see [`VccLaw::step`] and [`ClassicalLaw::step_points`].
    ///
    /// Instructions per step of every law (the VCC laws with `Limits::cond_exact_above` = 300,
    /// as in vcc-rt; `vcc bench count`):
    ///
    /// <!-- step-counts:begin -->
    /// | law | instructions per step |
    /// |---|---|
    /// | `classical` | 32,407 |
    /// | `classical_current` | 31,678 |
    /// | `classical_desired` | 28,821 |
    /// | `vcc_paper_printed` | 3,282 |
    /// | `vcc_paper_T` | 3,312 |
    /// | `vcc_log` | 2,581 |
    /// | `vcc_undist_log` | 3,261 |
    /// | `vcc_tri_eulerT` | 3,295 |
    /// | `vcc_tri_log` | 2,413 |
    /// | `vcc_kabsch_log` | 10,635 |
    /// | `vcc_lsq_log` | 24,101 |
    /// | `vcc_lsq_filt` | 25,410 |
    /// | `vcc_lsq_hyb` | 11,077 |
    ///
    /// Measured by `bash scripts/step-counts.sh`: 2000 steps of the `vcc bench worst-case` inputs
    /// under callgrind, commit 98d8a4a, rustc 1.95.0, valgrind-3.19.0.
    /// <!-- step-counts:end -->
    pub fn step(&mut self, obs: &StereoObservation) -> Result<Twist> {
        match self {
            Law::Classical(l) => l.step(obs),
            Law::Vcc(l) => l.step(obs),
            Law::Lsq(l) => l.step(obs),
        }
    }

    /// Sets the period between the law's frames, s: the sampling period of the observations the
    /// caller steps the law with, during which each returned twist is applied. Only laws whose
    /// step models that period use it: today `vcc_lsq_hyb`, whose near-mode filter predicts the
    /// pose with the twist it commanded over one period (docs/method.md §6.1 LS-6b; preset
    /// default 10 ms, the Monte Carlo protocol's). The other laws ignore it and are unchanged.
    ///
    /// Errors: [`Error::InvalidParameter`] for a period that is not finite and positive.
    pub fn set_frame_period(&mut self, period: f64) -> Result<()> {
        if !(period.is_finite() && period > 0.0) {
            return Err(Error::InvalidParameter);
        }
        match self {
            Law::Lsq(l) if l.config().switch.is_some() => l.set_frame_period(period),
            Law::Classical(_) | Law::Vcc(_) | Law::Lsq(_) => Ok(()),
        }
    }

    /// Condition number of the matrix inverted at the last successful step (`L_hat` or `J_X`).
    pub fn last_cond(&self) -> f64 {
        match self {
            Law::Classical(l) => l.diagnostics().cond,
            Law::Vcc(l) => l.diagnostics().cond,
            Law::Lsq(l) => l.diagnostics().cond,
        }
    }
}

/// Every kinematic law by name: the classical baseline in its three `L_hat` variants and the VCC
/// presets (docs/method.md §5, §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Classical stereo IBVS with the given `L_hat`.
    Classical(LhatVariant),
    /// A VCC preset.
    Vcc(VccPreset),
    /// A least-squares VCC preset (docs/method.md §6.1).
    Lsq(crate::features_ls::LsqPreset),
}

impl Method {
    /// All methods: `classical` (mean), `classical_current`, `classical_desired`, then the VCC
    /// presets in the order of docs/method.md §6, then the least-squares presets (§6.1).
    pub const ALL: [Method; 13] = [
        Method::Classical(LhatVariant::Mean),
        Method::Classical(LhatVariant::Current),
        Method::Classical(LhatVariant::Desired),
        Method::Vcc(VccPreset::PaperPrinted),
        Method::Vcc(VccPreset::PaperT),
        Method::Vcc(VccPreset::Log),
        Method::Vcc(VccPreset::UndistLog),
        Method::Vcc(VccPreset::TriEulerT),
        Method::Vcc(VccPreset::TriLog),
        Method::Lsq(crate::features_ls::LsqPreset::Kabsch),
        Method::Lsq(crate::features_ls::LsqPreset::Lsq),
        Method::Lsq(crate::features_ls::LsqPreset::LsqFiltered),
        Method::Lsq(crate::features_ls::LsqPreset::Hybrid),
    ];

    /// The method's name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Method::Classical(LhatVariant::Mean) => "classical",
            Method::Classical(LhatVariant::Current) => "classical_current",
            Method::Classical(LhatVariant::Desired) => "classical_desired",
            Method::Vcc(p) => p.name(),
            Method::Lsq(p) => p.name(),
        }
    }

    /// The method of a name (see [`Method::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }

    /// Builds the law for the controller's (estimated) set-up, gain `lambda` (1/s) and the taught
    /// observation of the goal.
    pub fn build(
        self,
        estimated: &crate::rigs::RigSetup,
        lambda: f64,
        desired: &StereoObservation,
    ) -> Result<Law> {
        match self {
            Method::Classical(v) => Ok(Law::Classical(ClassicalLaw4::from_observation(
                estimated.rig,
                lambda,
                v,
                desired,
            )?)),
            Method::Vcc(p) => {
                let model = VccModel::from_setup(estimated)?;
                Ok(Law::Vcc(VccLaw::new(model, p.config(lambda), desired)?))
            }
            Method::Lsq(p) => {
                let model = VccModel::from_setup(estimated)?;
                Ok(Law::Lsq(crate::features_ls::LsqLaw::new(
                    model,
                    p.config(lambda),
                    desired,
                )?))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::linalg::Lu;
    use crate::marker::SquareMarker;
    use crate::vcc::fused_step_tests::{Rng, bits, models, observation};
    use crate::vcc::reference;
    use std::vec::Vec;

    /// [`VccLaw::step`] as it was composed before the fused check and frame: the reference
    /// features and check, `checked_frame`, `orientation_error`, `zyz_sin_theta`.
    fn reference_step(law: &VccLaw, obs: &StereoObservation) -> Result<(Twist, VccDiagnostics)> {
        let model = law.model();
        let cfg = law.config();
        let f = reference::marker_features(model, obs)?;
        let m = reference::check_marker(model, &f)?;
        let e_p = f.centre - law.desired_centre();
        let v = -(m.j_x_inv * e_p * cfg.lambda);
        let r_s = checked_frame(model, &f, &m, cfg.frame, cfg.ysign)?;
        let e_w = orientation_error(cfg.error, &r_s, law.desired_frame())?;
        let w = -(Lu::<3>::new(law.j_w())?.inverse() * e_w * cfg.lambda_w);
        let t = Twist { v, w };
        if !t.is_finite() {
            return Err(Error::NonFinite);
        }
        Ok((
            t,
            VccDiagnostics {
                cond: m.check.cond,
                near_singular: m.check.near_singular,
                min_depth: m.min_depth,
                min_virtual_depth: m.min_virtual_depth,
                error: Vec6::new(e_p.x, e_p.y, e_p.z, e_w.x, e_w.y, e_w.z),
                sin_theta: zyz_sin_theta(&r_s),
                p_o: m.p_o,
            },
        ))
    }

    fn nums(x: &(Twist, VccDiagnostics)) -> Vec<f64> {
        let (t, d) = x;
        let mut v: Vec<f64> = t.to_vec6().iter().copied().collect();
        v.extend(d.error.iter());
        v.extend(d.p_o.iter());
        v.extend([d.cond, d.min_depth, d.min_virtual_depth, d.sin_theta]);
        v.push(f64::from(u8::from(d.near_singular)));
        v
    }

    /// Every VCC preset's step (the fused check for all, the fused frame and log error for
    /// `vcc_tri_log`) gives the bits and the errors of the composed step, on every built-in rig
    /// (one distorted) under several limits, over valid and invalid observations.
    #[test]
    fn vcc_step_matches_the_composed_step() {
        let mut r = Rng(0x0dd_ba11_cafe_f00d);
        let (mut ok, mut failed) = (0, 0);
        for (setup, model) in models() {
            let Ok(desired) = StereoObservation::project(
                &setup.rig,
                &SquareMarker::default(),
                &setup.world.apply(&Vec3::new(0.02, -0.03, 0.05)),
                &(crate::so3::exp(&Vec3::new(0.1, -0.2, 0.15)) * setup.world.r),
            ) else {
                continue;
            };
            for preset in VccPreset::ALL {
                let Ok(mut law) = VccLaw::new(model, preset.config(0.8), &desired) else {
                    continue;
                };
                for _ in 0..150 {
                    let obs = observation(&setup, &mut r);
                    let before = *law.diagnostics();
                    let got = law.step(&obs).map(|t| (t, *law.diagnostics()));
                    let want = reference_step(&law, &obs);
                    assert_eq!(bits(&got, nums), bits(&want, nums), "{preset:?} {obs:?}");
                    if got.is_ok() {
                        ok += 1;
                    } else {
                        failed += 1;
                        assert_eq!(*law.diagnostics(), before);
                    }
                }
            }
        }
        assert!(ok > 3000 && failed > 3000, "{ok} {failed}");
    }
}
