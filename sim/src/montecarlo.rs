//! The Monte Carlo study of docs/method.md §9: random start/goal pairs per rig, five conditions
//! (nominal, calibration error, 0.5 px pixel noise, both, 1.0 px pixel noise), every method,
//! outcome rates with 95 % Wilson intervals, and statistics.
//!
//! Reproducibility: every random quantity is drawn from a ChaCha8 stream seeded by
//! `(seed, what, index)` through [`stream_seed`], never from a shared generator, so the results
//! for a seed are identical whatever the number of threads.

use crate::outcome::{MIN_DEPTH, Outcome};
use crate::scenario::{ObjectPose, RunConfig, run};
use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vcc_core::marker::SquareMarker;
use vcc_core::rigs::RigSetup;
use vcc_core::servo::Method;
use vcc_core::so3::{exp, ry, rz};
use vcc_core::vcc::VccModel;
use vcc_core::{Mat3, Vec3};

/// Condition of a Monte Carlo run (docs/method.md §9).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Condition {
    /// True rig for controller and plant, no noise.
    Nominal,
    /// The controller uses one of 20 perturbed rigs (focal lengths +-5 %, right rotation 1 deg).
    Calib,
    /// Gaussian pixel noise (0.5 px) on every corner coordinate at every step.
    Noise,
    /// Calibration error and pixel noise.
    Both,
    /// Gaussian pixel noise of [`StudyConfig::noise_px_high`] (1.0 px), nominal rig.
    Noise1,
}

impl Condition {
    /// All conditions in report order.
    pub const ALL: [Condition; 5] = [
        Condition::Nominal,
        Condition::Calib,
        Condition::Noise,
        Condition::Both,
        Condition::Noise1,
    ];

    /// The condition's name.
    pub fn name(self) -> &'static str {
        match self {
            Condition::Nominal => "nominal",
            Condition::Calib => "calib",
            Condition::Noise => "noise",
            Condition::Both => "both",
            Condition::Noise1 => "noise1",
        }
    }

    /// The condition of a name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == s)
    }

    fn calib(self) -> bool {
        matches!(self, Condition::Calib | Condition::Both)
    }

    /// The pixel-noise standard deviation of the condition, px.
    fn noise_px(self, cfg: &StudyConfig) -> f64 {
        match self {
            Condition::Noise | Condition::Both => cfg.noise_px,
            Condition::Noise1 => cfg.noise_px_high,
            Condition::Nominal | Condition::Calib => 0.0,
        }
    }

    /// The seed of the run's pixel-noise stream. The first four conditions keep the streams they
    /// had before the fifth was added (`(pair << 2) | index`), so their results are unchanged;
    /// [`Condition::Noise1`] has a stream of its own.
    fn noise_seed(self, seed: u64, pair: usize) -> u64 {
        let i = pair as u64;
        match self {
            Condition::Nominal => stream_seed(seed, STREAM_NOISE, i << 2),
            Condition::Calib => stream_seed(seed, STREAM_NOISE, (i << 2) | 1),
            Condition::Noise => stream_seed(seed, STREAM_NOISE, (i << 2) | 2),
            Condition::Both => stream_seed(seed, STREAM_NOISE, (i << 2) | 3),
            Condition::Noise1 => stream_seed(seed, STREAM_NOISE_HIGH, i),
        }
    }
}

/// The sampling region of poses (docs/method.md §9): positions uniform in a frame-0 box, orientations
/// `R = F Rz(psi) exp(S(tau (cos beta, sin beta, 0)))` with `psi ~ U(-pi, pi)`,
/// `beta ~ U(0, 2 pi)`, `tau = 35 deg sqrt(U(0, 1))`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseBox {
    /// Box centre, m, frame 0.
    pub centre: [f64; 3],
    /// Box half-widths, m.
    pub half: [f64; 3],
    /// ZYZ angles of the facing rotation `F`, deg.
    pub facing_zyz_deg: [f64; 3],
}

impl PoseBox {
    /// The box of a built-in rig (`o`, `a`, `tripod`), or `None`: the positions of
    /// [`vcc_core::rigs::builtin_workspace`], the facing rotation `F = Ry(-45 deg)` for rig O and
    /// `I` otherwise.
    ///
    /// The built-in `parallel` rig has no built-in pose box here (`None`): its box is
    /// [`vcc_core::rigs::builtin_workspace`] and its facing rotation is computed as for any rig
    /// file (`vcc montecarlo`), so it samples the poses `configs/parallel.toml` did.
    pub fn builtin(name: &str) -> Option<Self> {
        if name == "parallel" {
            return None;
        }
        let b = vcc_core::rigs::builtin_workspace(name)?;
        let facing_zyz_deg = if name == "o" {
            [0.0, -45.0, 0.0]
        } else {
            [0.0; 3]
        };
        Some(Self::from_workspace(&b, facing_zyz_deg))
    }

    /// The box `vcc montecarlo --rig NAME --seed S` samples for the built-in rig `name`, the
    /// `parallel` rig included: [`PoseBox::builtin`], or for `parallel` the rig's workspace with
    /// the facing rotation at the box centre ([`vcc_core::robot::placement::facing_pose`]) as
    /// for a rig file. `None` for an unknown name or without a facing rotation there.
    pub fn of_builtin_rig(name: &str) -> Option<Self> {
        if let Some(b) = Self::builtin(name) {
            return Some(b);
        }
        let truth = vcc_core::rigs::builtin(name)?;
        let ws = vcc_core::rigs::builtin_workspace(name)?;
        let f = vcc_core::robot::placement::facing_pose(&truth, &ws.centre).ok()?;
        let zyz = vcc_core::so3::zyz_from_rotation(&f.r).map(f64::to_degrees);
        Some(Self::from_workspace(&ws, zyz.into()))
    }

    /// The pose region over a position box (m, frame 0) with the facing rotation `F` given as ZYZ
    /// angles in deg.
    pub fn from_workspace(b: &vcc_core::rigs::WorkspaceBox, facing_zyz_deg: [f64; 3]) -> Self {
        Self {
            centre: b.centre.into(),
            half: b.half.into(),
            facing_zyz_deg,
        }
    }

    fn facing(&self) -> Mat3 {
        let [a, b, c] = self.facing_zyz_deg.map(f64::to_radians);
        rz(a) * ry(b) * rz(c)
    }
}

/// Settings of a study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyConfig {
    /// Number of start/goal pairs.
    pub n: usize,
    /// Master seed.
    pub seed: u64,
    /// Control period, s (docs/method.md: 10 ms).
    pub dt: f64,
    /// Duration, s (docs/method.md: 6 s).
    pub duration: f64,
    /// Gain, 1/s (docs/method.md: 5).
    pub lambda: f64,
    /// Pixel-noise standard deviation of the noise conditions, px (docs/method.md: 0.5).
    pub noise_px: f64,
    /// Pixel-noise standard deviation of the [`Condition::Noise1`] condition, px (1.0).
    #[serde(default = "default_noise_px_high")]
    pub noise_px_high: f64,
    /// Number of perturbed rigs of the calibration conditions (docs/method.md: 20).
    pub calib_rigs: usize,
    /// The pose region.
    pub pose_box: PoseBox,
}

impl StudyConfig {
    /// The protocol of docs/method.md §9 for `n` pairs.
    pub fn protocol(n: usize, seed: u64, pose_box: PoseBox) -> Self {
        Self {
            n,
            seed,
            dt: 0.01,
            duration: 6.0,
            lambda: 5.0,
            noise_px: 0.5,
            noise_px_high: default_noise_px_high(),
            calib_rigs: 20,
            pose_box,
        }
    }
}

fn default_noise_px_high() -> f64 {
    1.0
}

/// Seed of an independent random stream: a SplitMix64 finaliser over `(seed, what, index)`.
pub fn stream_seed(seed: u64, what: u64, index: u64) -> u64 {
    let mut z = seed
        ^ what.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ index.wrapping_mul(0xC2B2_AE3D_27D4_EB4F).rotate_left(17);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

const STREAM_POSES: u64 = 1;
const STREAM_RIGS: u64 = 2;
const STREAM_NOISE: u64 = 3;
const STREAM_NOISE_HIGH: u64 = 4;

/// Most draws per pose before the box is declared unusable.
pub const MAX_DRAWS: usize = 100_000;

/// The acceptance test of docs/method.md §9: every corner inside both images with a 10 px margin and
/// depth > 0.05 m, every corner with `D > 0.10` m, and the marker facing both cameras
/// (`z_o . n(p - c_c) > cos 75 deg`).
pub fn acceptable(setup: &RigSetup, model: &VccModel, pose: &ObjectPose) -> bool {
    let marker = SquareMarker::default();
    let z_o = pose.r.column(2).into_owned();
    let cos75 = 75f64.to_radians().cos();
    for cam in [&setup.rig.left, &setup.rig.right] {
        if z_o.dot(&(pose.p - cam.centre).normalize()) <= cos75 {
            return false;
        }
    }
    marker.corners(&pose.p, &pose.r).iter().all(|c| {
        model.virtual_depth(c) > 0.10
            && [&setup.rig.left, &setup.rig.right].iter().all(|cam| {
                cam.depth(c) > MIN_DEPTH && cam.project(c).is_ok_and(|px| cam.in_image(&px, 10.0))
            })
    })
}

fn draw_pose(rng: &mut ChaCha8Rng, b: &PoseBox) -> ObjectPose {
    let u = |rng: &mut ChaCha8Rng| rng.random_range(-1.0..1.0);
    let p = Vec3::new(
        b.centre[0] + b.half[0] * u(rng),
        b.centre[1] + b.half[1] * u(rng),
        b.centre[2] + b.half[2] * u(rng),
    );
    let psi = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let beta = rng.random_range(0.0..2.0 * std::f64::consts::PI);
    let tau = 35f64.to_radians() * rng.random_range(0.0f64..1.0).sqrt();
    let r = b.facing() * rz(psi) * exp(&Vec3::new(beta.cos(), beta.sin(), 0.0).scale(tau));
    ObjectPose { p, r }
}

/// Start/goal pair `i` of a study: drawn by rejection from the pair's own stream.
pub fn pose_pair(
    setup: &RigSetup,
    cfg: &StudyConfig,
    i: usize,
) -> crate::Result<(ObjectPose, ObjectPose)> {
    let model = VccModel::from_setup(setup)?;
    let mut rng = ChaCha8Rng::seed_from_u64(stream_seed(cfg.seed, STREAM_POSES, i as u64));
    let mut next = || {
        (0..MAX_DRAWS)
            .map(|_| draw_pose(&mut rng, &cfg.pose_box))
            .find(|p| acceptable(setup, &model, p))
            .ok_or_else(|| {
                crate::Error::invalid(
                    "pose box",
                    format!("no acceptable pose in {MAX_DRAWS} draws: the box is not seen by both cameras"),
                )
            })
    };
    let start = next()?;
    let goal = next()?;
    Ok((start, goal))
}

/// Perturbed rig `j` (docs/method.md §9 calibration error): `fx`, `fy` of both cameras times
/// `1 + U(-0.05, 0.05)` and `R_r0 exp(S(1 deg n))` with `n` a random unit vector.
pub fn perturbed_rig(truth: &RigSetup, seed: u64, j: usize) -> RigSetup {
    let mut rng = ChaCha8Rng::seed_from_u64(stream_seed(seed, STREAM_RIGS, j as u64));
    let mut est = *truth;
    for cam in [&mut est.rig.left, &mut est.rig.right] {
        cam.intrinsics.fx *= 1.0 + rng.random_range(-0.05..0.05);
        cam.intrinsics.fy *= 1.0 + rng.random_range(-0.05..0.05);
    }
    let n = loop {
        let v = Vec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let l = v.norm();
        if l > 1e-3 && l <= 1.0 {
            break v / l;
        }
    };
    est.rig.right.r_c0 *= exp(&(n * 1f64.to_radians()));
    est
}

/// The outcome of one run of a study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Pair index.
    pub pair: usize,
    /// Condition.
    pub condition: Condition,
    /// Method name.
    pub method: String,
    /// Outcome flags and final errors.
    pub outcome: Outcome,
    /// Steps at which the law returned an error.
    pub law_errors: usize,
}

/// Per-method, per-condition statistics (docs/method.md §9 "Report").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// Method name.
    pub method: String,
    /// Condition.
    pub condition: Condition,
    /// Runs.
    pub n: usize,
    /// Converged, %.
    pub converged_pct: f64,
    /// Converged without ever leaving the field of view, %.
    pub converged_in_fov_pct: f64,
    /// 95 % Wilson score interval of the convergence rate, % (low, high).
    #[serde(default)]
    pub converged_ci95_pct: (f64, f64),
    /// Stuck (not converged, twist ~0 over the last 0.5 s), %: the sum of the three below.
    pub stuck_pct: f64,
    /// Stuck because the run was frozen (diverged: non-finite pixels or a corner closer than
    /// 0.05 m), %.
    #[serde(default)]
    pub stuck_diverged_pct: f64,
    /// Stuck, not diverged, with the law refusing (returning an error, zero twist applied) at some
    /// step of the last 0.5 s, %.
    #[serde(default)]
    pub stuck_refused_pct: f64,
    /// Stuck in a local minimum: the law ran and commanded ~0, %.
    #[serde(default)]
    pub stuck_minimum_pct: f64,
    /// Left the field of view, %.
    pub left_fov_pct: f64,
    /// Crossed the virtual focal plane, %.
    pub crossed_virtual_plane_pct: f64,
    /// Near-singular, %.
    pub near_singular_pct: f64,
    /// Diverged, %.
    pub diverged_pct: f64,
    /// Median convergence time of the converged runs, s (None if none converged).
    pub median_convergence_s: Option<f64>,
    /// 95th percentile convergence time of the converged runs, s.
    pub p95_convergence_s: Option<f64>,
    /// 95th percentile final position error, mm.
    pub p95_final_pos_mm: f64,
    /// 95th percentile final orientation error, deg.
    pub p95_final_ang_deg: f64,
}

/// Everything a study produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyResult {
    /// Name of the rig.
    pub rig: String,
    /// The settings.
    pub config: StudyConfig,
    /// One entry per (method, condition), methods outer.
    pub stats: Vec<Stats>,
    /// Every run, in (pair, condition, method) order.
    pub runs: Vec<RunSummary>,
}

/// Percentile (nearest rank) of a sample; `None` if empty.
pub fn percentile(values: &mut [f64], q: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let rank = ((q / 100.0) * values.len() as f64).ceil() as usize;
    values.get(rank.clamp(1, values.len()) - 1).copied()
}

/// The 95 % Wilson score interval (`z = 1.96`) of a proportion `k / n`, as fractions (low, high);
/// `(0, 1)` for `n = 0`.
pub fn wilson95(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.959_963_984_540_054_f64;
    let nf = n as f64;
    let p = k as f64 / nf;
    let z2n = z * z / nf;
    let centre = (p + z2n / 2.0) / (1.0 + z2n);
    let half = z / (1.0 + z2n) * (p * (1.0 - p) / nf + z2n / (4.0 * nf)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

fn stats(method: &str, condition: Condition, runs: &[&RunSummary]) -> Stats {
    let n = runs.len();
    let pct = |f: &dyn Fn(&Outcome) -> bool| {
        if n == 0 {
            0.0
        } else {
            100.0 * runs.iter().filter(|r| f(&r.outcome)).count() as f64 / n as f64
        }
    };
    let mut times: Vec<f64> = runs
        .iter()
        .filter_map(|r| r.outcome.convergence_time)
        .collect();
    let mut pos: Vec<f64> = runs.iter().map(|r| r.outcome.final_pos_err * 1e3).collect();
    let mut ang: Vec<f64> = runs.iter().map(|r| r.outcome.final_ang_err_deg).collect();
    Stats {
        method: method.to_owned(),
        condition,
        n,
        converged_pct: pct(&|o| o.converged),
        converged_ci95_pct: {
            let (lo, hi) = wilson95(runs.iter().filter(|r| r.outcome.converged).count(), n);
            (100.0 * lo, 100.0 * hi)
        },
        stuck_diverged_pct: pct(&|o| o.stuck && o.diverged),
        stuck_refused_pct: pct(&|o| o.stuck && !o.diverged && o.refused_at_end),
        stuck_minimum_pct: pct(&|o| o.stuck && !o.diverged && !o.refused_at_end),
        converged_in_fov_pct: pct(&|o| o.converged && !o.left_fov),
        stuck_pct: pct(&|o| o.stuck),
        left_fov_pct: pct(&|o| o.left_fov),
        crossed_virtual_plane_pct: pct(&|o| o.crossed_virtual_plane),
        near_singular_pct: pct(&|o| o.near_singular),
        diverged_pct: pct(&|o| o.diverged),
        median_convergence_s: percentile(&mut times, 50.0),
        p95_convergence_s: percentile(&mut times, 95.0),
        p95_final_pos_mm: percentile(&mut pos, 95.0).unwrap_or(f64::NAN),
        p95_final_ang_deg: percentile(&mut ang, 95.0).unwrap_or(f64::NAN),
    }
}

/// Runs the study: every pair x condition x method, in parallel on the rayon pool.
/// `progress` is called once per finished run (from worker threads).
pub fn run_study(
    rig_name: &str,
    truth: &RigSetup,
    cfg: &StudyConfig,
    methods: &[Method],
    conditions: &[Condition],
    progress: &(dyn Fn() + Sync),
) -> crate::Result<StudyResult> {
    let pairs: Vec<(ObjectPose, ObjectPose)> = (0..cfg.n)
        .into_par_iter()
        .map(|i| pose_pair(truth, cfg, i))
        .collect::<crate::Result<_>>()?;
    let rigs: Vec<RigSetup> = (0..cfg.calib_rigs.max(1))
        .map(|j| perturbed_rig(truth, cfg.seed, j))
        .collect();
    let tasks: Vec<(usize, Condition, Method)> = (0..cfg.n)
        .flat_map(|i| {
            conditions
                .iter()
                .flat_map(move |&c| methods.iter().map(move |&m| (i, c, m)))
        })
        .collect();
    let runs: Vec<RunSummary> = tasks
        .par_iter()
        .map(|&(i, c, m)| {
            let (start, goal) = pairs
                .get(i)
                .copied()
                .ok_or_else(|| crate::Error::invalid("n", "pair index"))?;
            let est = if c.calib() {
                rigs.get(i % rigs.len()).copied().unwrap_or(*truth)
            } else {
                *truth
            };
            let rc = RunConfig {
                dt: cfg.dt,
                duration: cfg.duration,
                lambda: cfg.lambda,
                record_samples: false,
                noise_px: c.noise_px(cfg),
                noise_seed: c.noise_seed(cfg.seed, i),
            };
            let r = run(truth, &est, m, start, goal, &rc)?;
            progress();
            Ok(RunSummary {
                pair: i,
                condition: c,
                method: m.name().to_owned(),
                outcome: r.outcome,
                law_errors: r.law_errors,
            })
        })
        .collect::<crate::Result<_>>()?;
    let mut all_stats = Vec::new();
    for m in methods {
        for &c in conditions {
            let sel: Vec<&RunSummary> = runs
                .iter()
                .filter(|r| r.condition == c && r.method == m.name())
                .collect();
            all_stats.push(stats(m.name(), c, &sel));
        }
    }
    Ok(StudyResult {
        rig: rig_name.to_owned(),
        config: cfg.clone(),
        stats: all_stats,
        runs,
    })
}

/// The statistics as a Markdown table.
pub fn markdown_table(res: &StudyResult) -> String {
    let mut s = format!(
        "Rig `{}`: n = {} pairs, seed {}, dt = {} s, T = {} s, lambda = {} 1/s, noise {} px (noise1: {} px), {} calibration rigs. Final errors are taken at T.\n\n",
        res.rig,
        res.config.n,
        res.config.seed,
        res.config.dt,
        res.config.duration,
        res.config.lambda,
        res.config.noise_px,
        res.config.noise_px_high,
        res.config.calib_rigs
    );
    s.push_str("| method | condition | conv % | conv 95 % CI | conv in FOV % | stuck % (diverged / refused / minimum) | left FOV % | crossed D=0 % | near-sing. % | diverged % | median t (s) | p95 t (s) | p95 pos at T (mm) | p95 ang at T (deg) |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    let opt = |v: Option<f64>| v.map_or("–".to_owned(), |t| format!("{t:.2}"));
    for st in &res.stats {
        s.push_str(&format!(
            "| {} | {} | {:.1} | {:.1}-{:.1} | {:.1} | {:.1} ({:.1} / {:.1} / {:.1}) | {:.1} | {:.1} | {:.1} | {:.1} | {} | {} | {:.3} | {:.3} |\n",
            st.method,
            st.condition.name(),
            st.converged_pct,
            st.converged_ci95_pct.0,
            st.converged_ci95_pct.1,
            st.converged_in_fov_pct,
            st.stuck_pct,
            st.stuck_diverged_pct,
            st.stuck_refused_pct,
            st.stuck_minimum_pct,
            st.left_fov_pct,
            st.crossed_virtual_plane_pct,
            st.near_singular_pct,
            st.diverged_pct,
            opt(st.median_convergence_s),
            opt(st.p95_convergence_s),
            st.p95_final_pos_mm,
            st.p95_final_ang_deg
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use vcc_core::rigs::rig_o;

    #[test]
    fn streams_differ_and_are_stable() {
        assert_ne!(stream_seed(1, 1, 0), stream_seed(1, 1, 1));
        assert_ne!(stream_seed(1, 1, 0), stream_seed(1, 2, 0));
        assert_eq!(stream_seed(7, 3, 9), stream_seed(7, 3, 9));
    }

    #[test]
    fn percentiles() {
        let mut v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&mut v, 50.0), Some(50.0));
        assert_eq!(percentile(&mut v, 95.0), Some(95.0));
        assert_eq!(percentile(&mut [], 50.0), None);
    }

    #[test]
    fn sampled_pairs_are_acceptable_and_perturbed_rigs_are_close() {
        let s = rig_o().unwrap();
        let cfg = StudyConfig::protocol(5, 42, PoseBox::builtin("o").unwrap());
        let m = VccModel::from_setup(&s).unwrap();
        for i in 0..5 {
            let (a, b) = pose_pair(&s, &cfg, i).unwrap();
            assert!(acceptable(&s, &m, &a) && acceptable(&s, &m, &b));
            assert_eq!(pose_pair(&s, &cfg, i).unwrap(), (a, b));
        }
        let e = perturbed_rig(&s, 42, 3);
        let r = e.rig.left.intrinsics.fx / s.rig.left.intrinsics.fx;
        assert!((0.95..=1.05).contains(&r) && r != 1.0);
        let ang = vcc_core::so3::angle(&(e.rig.right.r_c0 * s.rig.right.r_c0.transpose()));
        assert!((ang.to_degrees() - 1.0).abs() < 1e-9);
    }
}
