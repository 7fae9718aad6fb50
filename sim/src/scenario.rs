//! The kinematic object simulator and the paper scenario (docs/method.md §9, Sec IV-A).
//!
//! The plant is the object itself: `p <- p + v dt`, `R_0o <- exp(S(w) dt) R_0o` (explicit Euler),
//! with the twist `u_k` computed from the measurements at `t_k`. The cameras are the **true** rig;
//! the law uses the **estimated** one (the same rig unless a calibration error is simulated). The
//! goal is taught as the noise-free projection of the goal pose through the true rig.

use crate::outcome::{MIN_DEPTH, Outcome, StepRecord};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::rigs::RigSetup;
use vcc_core::servo::{Method, Twist};
use vcc_core::so3::{angle, exp, log, orthonormalize, rotation_from_zyz};
use vcc_core::vcc::VccModel;
use vcc_core::{Error as CoreError, Mat3, Vec2, Vec3, Vec6};

/// An object pose in frame 0: centre `p` (m) and orientation `R_0o`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectPose {
    /// Centre o, m, frame 0.
    pub p: Vec3,
    /// `R_0o`.
    pub r: Mat3,
}

impl ObjectPose {
    /// A pose given in the task frame W (position in m, ZYZ angles in deg), mapped to frame 0
    /// through the set-up's `T_0W` (docs/method.md §1).
    pub fn from_world(setup: &RigSetup, p_w: Vec3, zyz_deg: Vec3) -> Self {
        let r_w = rotation_from_zyz(&zyz_deg.map(f64::to_radians));
        ObjectPose {
            p: setup.world.apply(&p_w),
            r: setup.world.r * r_w,
        }
    }
}

/// The paper scenario's start and goal (Sec IV-A): start `(0.2, 0.5, 1.0)` m with ZYZ `(0,0,0)`,
/// goal `(0.6, 0.7, 1.5)` m with ZYZ `(-140, -30, -20)` deg, both in W.
pub fn paper_poses(setup: &RigSetup) -> (ObjectPose, ObjectPose) {
    (
        ObjectPose::from_world(setup, Vec3::new(0.2, 0.5, 1.0), Vec3::zeros()),
        ObjectPose::from_world(
            setup,
            Vec3::new(0.6, 0.7, 1.5),
            Vec3::new(-140.0, -30.0, -20.0),
        ),
    )
}

/// Settings of a kinematic run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunConfig {
    /// Control period and integration step, s.
    pub dt: f64,
    /// Duration T, s.
    pub duration: f64,
    /// Gain `lambda` (both channels), 1/s.
    pub lambda: f64,
    /// Keep a full [`Sample`] per step (for CSV and plots); off for Monte Carlo.
    pub record_samples: bool,
    /// Standard deviation of the i.i.d. Gaussian pixel noise added to every corner coordinate
    /// of both images at every step, px (0 = noise-free). The taught goal stays noise-free.
    pub noise_px: f64,
    /// Seed of the pixel-noise stream.
    pub noise_seed: u64,
}

impl Default for RunConfig {
    /// The paper scenario: dt = 1 ms, T = 4 s, lambda = 5 1/s.
    fn default() -> Self {
        Self {
            dt: 1e-3,
            duration: 4.0,
            lambda: 5.0,
            record_samples: true,
            noise_px: 0.0,
            noise_seed: 0,
        }
    }
}

/// One recorded step of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time, s.
    pub t: f64,
    /// True object pose (frame 0).
    pub pose: ObjectPose,
    /// `X_s(o)` measured through the controller's VCC model, px (NaN if unavailable).
    pub xs: Vec3,
    /// Visual error `[X_s(o) - X_sd(o); log(R_s R_sd^T)]` with the triangulated frame (px, rad),
    /// computed for every method so that runs compare (NaN if unavailable).
    pub visual_error: Vec6,
    /// Commanded twist `[v; w]` (m/s, rad/s, frame 0); zero after an error.
    pub twist: Vec6,
    /// `|p - p_d|`, m.
    pub pos_err: f64,
    /// Angle of `R R_d^T`, deg.
    pub ang_err_deg: f64,
    /// Condition number of the inverted matrix (NaN when the step failed).
    pub cond: f64,
    /// The law's error at this step, if any.
    pub error: Option<CoreError>,
}

/// The result of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// The method that ran.
    pub method: Method,
    /// Per-step samples (empty unless [`RunConfig::record_samples`]).
    pub samples: Vec<Sample>,
    /// The outcome flags.
    pub outcome: Outcome,
    /// Number of steps at which the law returned an error (a zero twist was applied).
    pub law_errors: usize,
    /// The first law error and its time, s.
    pub first_error: Option<(f64, CoreError)>,
    /// The goal pose.
    pub goal: ObjectPose,
}

/// What the true cameras see of the marker at one instant.
struct View {
    /// The measured pixels, or why there are none (a corner behind a camera).
    obs: Result<StereoObservation, CoreError>,
    /// Every corner inside both images with depth >= 0.05 m.
    in_fov: bool,
    /// Smallest corner depth over both cameras, m.
    min_depth: f64,
    /// Smallest corner virtual depth `D` (true rig), m.
    min_d: f64,
}

/// Projects the true corners once and derives the visibility flags from the same pixels.
fn view(truth: &RigSetup, model: &VccModel, corners: &[Vec3; 4]) -> View {
    let mut in_fov = true;
    let mut min_depth = f64::INFINITY;
    let mut min_d = f64::INFINITY;
    let mut px = [[Vec2::zeros(); 4]; 2];
    let mut err = None;
    for (k, c) in corners.iter().enumerate() {
        for (ci, cam) in [&truth.rig.left, &truth.rig.right].into_iter().enumerate() {
            min_depth = min_depth.min(cam.depth(c));
            match cam.project(c) {
                Ok(p) => {
                    in_fov &= cam.in_image(&p, 0.0) && p.iter().all(|v| v.is_finite());
                    if let Some(slot) = px.get_mut(ci).and_then(|row| row.get_mut(k)) {
                        *slot = p;
                    }
                }
                Err(e) => {
                    in_fov = false;
                    err.get_or_insert(e);
                }
            }
        }
        min_d = min_d.min(model.virtual_depth(c));
    }
    in_fov &= min_depth >= MIN_DEPTH;
    let [left, right] = px;
    View {
        obs: err.map_or(Ok(StereoObservation { left, right }), Err),
        in_fov,
        min_depth,
        min_d,
    }
}

/// Runs one method from `start` to `goal`. `truth` images the marker; `estimated` is what the law
/// believes. Errors only if the law cannot be built (for example the goal is not visible).
pub fn run(
    truth: &RigSetup,
    estimated: &RigSetup,
    method: Method,
    start: ObjectPose,
    goal: ObjectPose,
    cfg: &RunConfig,
) -> Result<Run, CoreError> {
    let marker = SquareMarker::default();
    let true_model = VccModel::from_setup(truth)?;
    let est_model = VccModel::from_setup(estimated)?;
    let desired = StereoObservation::project(&truth.rig, &marker, &goal.p, &goal.r)?;
    let mut law = method.build(estimated, cfg.lambda, &desired)?;
    // The law is stepped once per `dt` and its twist applied for `dt`: that is its frame period
    // (used by `vcc_lsq_hyb`'s near-mode filter; a no-op for the other laws).
    law.set_frame_period(cfg.dt)?;
    let observer = if cfg.record_samples {
        let df = est_model.marker_features(&desired)?;
        let frame = vcc_core::orientation::FrameKind::Tri;
        Some((
            df.centre,
            vcc_core::orientation::visual_frame(&est_model, &df, frame, -1.0)?,
        ))
    } else {
        None
    };
    let steps = (cfg.duration / cfg.dt).round() as usize;
    let mut noise = PixelNoise::new(cfg.noise_px, cfg.noise_seed)?;
    let mut pose = start;
    let mut frozen = false;
    let mut records = Vec::with_capacity(steps + 1);
    let mut samples = Vec::with_capacity(if cfg.record_samples { steps + 1 } else { 0 });
    let mut law_errors = 0;
    let mut first_error = None;
    for k in 0..=steps {
        let t = k as f64 * cfg.dt;
        let corners = marker.corners(&pose.p, &pose.r);
        let View {
            obs,
            in_fov,
            min_depth,
            min_d,
        } = view(truth, &true_model, &corners);
        let obs = obs.map(|o| noise.apply(o));
        let diverged = frozen || min_depth < MIN_DEPTH || obs.is_err();
        frozen = diverged;
        let mut twist = Twist::ZERO;
        let mut err = None;
        let mut cond = f64::NAN;
        if let (false, Ok(o)) = (diverged, &obs) {
            match law.step(o) {
                Ok(u) => {
                    twist = u;
                    cond = law.last_cond();
                }
                Err(e) => err = Some(e),
            }
        }
        if let Some(e) = err {
            law_errors += 1;
            first_error.get_or_insert((t, e));
        }
        let pos_err = (pose.p - goal.p).norm();
        let ang_err_deg = angle(&(pose.r * goal.r.transpose())).to_degrees();
        records.push(StepRecord {
            t,
            pos_err,
            ang_err_deg,
            v_norm: twist.v.norm(),
            w_norm: twist.w.norm(),
            in_fov,
            min_virtual_depth: min_d,
            cond,
            diverged,
        });
        if let Some((xsd, rsd)) = observer {
            let (xs, ve) = match obs
                .as_ref()
                .ok()
                .map(|o| observe(&est_model, o, &xsd, &rsd))
            {
                Some(Ok(v)) => v,
                _ => (Vec3::repeat(f64::NAN), Vec6::repeat(f64::NAN)),
            };
            samples.push(Sample {
                t,
                pose,
                xs,
                visual_error: ve,
                twist: twist.to_vec6(),
                pos_err,
                ang_err_deg,
                cond,
                error: err,
            });
        }
        if k < steps {
            pose.p += twist.v * cfg.dt;
            pose.r = orthonormalize(&(exp(&(twist.w * cfg.dt)) * pose.r));
        }
    }
    Ok(Run {
        method,
        samples,
        outcome: Outcome::classify(&records),
        law_errors,
        first_error,
        goal,
    })
}

/// i.i.d. Gaussian pixel noise (a seeded ChaCha8 stream, so runs are reproducible).
struct PixelNoise {
    dist: Option<rand_distr::Normal<f64>>,
    rng: rand_chacha::ChaCha8Rng,
}

impl PixelNoise {
    fn new(sigma: f64, seed: u64) -> Result<Self, CoreError> {
        use rand::SeedableRng as _;
        if !sigma.is_finite() || sigma < 0.0 {
            return Err(CoreError::InvalidParameter);
        }
        let dist = if sigma > 0.0 {
            Some(rand_distr::Normal::new(0.0, sigma).map_err(|_| CoreError::InvalidParameter)?)
        } else {
            None
        };
        Ok(Self {
            dist,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed),
        })
    }

    fn apply(&mut self, mut o: StereoObservation) -> StereoObservation {
        use rand::distr::Distribution as _;
        if let Some(d) = &self.dist {
            for px in o.left.iter_mut().chain(o.right.iter_mut()) {
                px.x += d.sample(&mut self.rng);
                px.y += d.sample(&mut self.rng);
            }
        }
        o
    }
}

fn observe(
    m: &VccModel,
    obs: &StereoObservation,
    xsd: &Vec3,
    rsd: &Mat3,
) -> Result<(Vec3, Vec6), CoreError> {
    let f = m.marker_features(obs)?;
    let rs =
        vcc_core::orientation::visual_frame(m, &f, vcc_core::orientation::FrameKind::Tri, -1.0)?;
    let e = f.centre - xsd;
    let ew = log(&(rs * rsd.transpose()))?;
    Ok((f.centre, Vec6::new(e.x, e.y, e.z, ew.x, ew.y, ew.z)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use vcc_core::rigs::rig_o;

    #[test]
    fn paper_poses_on_rig_o_match_method_md() {
        let s = rig_o().unwrap();
        let (a, b) = paper_poses(&s);
        assert!((a.p - Vec3::new(0.0353553391, -0.1, -0.3181980515)).norm() < 1e-9);
        assert!((b.p - Vec3::new(-0.0353553391, 0.1, 0.3181980515)).norm() < 1e-9);
        assert!((a.r - s.world.r).abs().max() < 1e-12);
    }

    #[test]
    fn runs_are_deterministic_and_tri_log_converges() {
        let s = rig_o().unwrap();
        let (a, b) = paper_poses(&s);
        let cfg = RunConfig {
            dt: 0.01,
            duration: 3.0,
            ..RunConfig::default()
        };
        let m = Method::from_name("vcc_tri_log").unwrap();
        let r1 = run(&s, &s, m, a, b, &cfg).unwrap();
        let r2 = run(&s, &s, m, a, b, &cfg).unwrap();
        assert_eq!(r1, r2);
        assert!(
            r1.outcome.converged && !r1.outcome.left_fov,
            "{:?}",
            r1.outcome
        );
        assert_eq!(r1.samples.len(), 301);
    }
}
