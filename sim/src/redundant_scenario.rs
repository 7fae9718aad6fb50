//! Visual regulation with a redundant arm (`N > 6` joints, e.g. the 7-joint Franka Panda of
//! `robots/panda.urdf`) and the redundant kinematic law of
//! [`vcc_core::control::redundant`] (minimum norm, joint centring, saturation in the null space).
//!
//! **Loop** (period `dt`, default 1 ms): at tick `t` the simulated cameras ([`StereoSim`]: 30 Hz,
//! latency, noise, drops, hold) deliver the newest marker features of the true marker pose, the
//! law computes the joint velocity from them and the joint state, and the joints follow it
//! exactly (`q += qdot dt`: a velocity-controlled arm whose joint servo is ideal; no rigid-body
//! plant here). A law error (e.g. a marker check failing) commands zero for that tick and is
//! counted.
//!
//! **Scene.** As the UR5 scenario: the marker starts facing both cameras at the rig's workspace
//! centre ([`facing_pose`], [`workspace_centre`]); the base `T_0b` is placed so that the arm is
//! at its start configuration `q0` there (`T_0b = T_0o (T_bf(q0) T_fo)^-1`). The goal is the
//! start pose moved by a [`GoalOffset`] (default: 8 cm and 25 deg, the UR5 scenario's).
//!
//! **Checks.** Every tick: each joint inside its position limits and each `|qdot_i|` within its
//! speed limit; the run reports the counts of violations (expected zero), the smallest distance
//! to a position limit, and the final image error (px), position error (mm) and orientation
//! error (deg) of the marker against the goal pose (noise-free, from the true pose).

use vcc_core::control::redundant::{RedundantConfig, RedundantLaw};
use vcc_core::control::{ChainOptions, MarkerMount, VisualReference};
use vcc_core::marker::SquareMarker;
use vcc_core::pose::Pose;
use vcc_core::rigs::RigSetup;
use vcc_core::robot::{Chain, JointVec};
use vcc_core::so3::{angle, exp};
use vcc_core::vcc::VccModel;
use vcc_core::{Error as CoreError, Mat3, Vec3, Vec6};

use crate::stereo_sim::{CameraConfig, StereoSim};
use crate::ur5::{facing_pose, workspace_centre};
use crate::ur5_scenario::GoalOffset;

/// The Franka Panda's start configuration for the scenario, rad: Franka's "ready" pose
/// `(0, -pi/4, 0, -3 pi/4, 0, pi/2, pi/4)` (every joint well inside its range).
pub const PANDA_Q_START: [f64; 7] = [
    0.0,
    -core::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * core::f64::consts::FRAC_PI_4,
    0.0,
    core::f64::consts::FRAC_PI_2,
    core::f64::consts::FRAC_PI_4,
];

/// The geometry of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RedundantScene<const N: usize> {
    /// The rig that images the marker.
    pub truth: RigSetup,
    /// The rig the controller believes.
    pub estimated: RigSetup,
    /// The marker on the flange.
    pub mount: MarkerMount,
    /// The marker's start pose (frame 0).
    pub start: Pose,
    /// The base pose `T_0b` (frame 0).
    pub base: Pose,
    /// The start configuration (rad or m).
    pub q0: JointVec<N>,
}

impl<const N: usize> RedundantScene<N> {
    /// The scene of a rig (`name` selects the workspace centre, see [`workspace_centre`]) for
    /// `arm` starting at `q0`.
    pub fn new(
        name: &str,
        truth: RigSetup,
        estimated: RigSetup,
        arm: &Chain<N>,
        q0: JointVec<N>,
    ) -> Result<Self, CoreError> {
        let centre = workspace_centre(name, &truth);
        let mount = MarkerMount::default();
        let start = facing_pose(&truth, &centre)?;
        let t_bo = arm
            .flange(&q0)?
            .compose(&Pose::new(mount.rot_fo, mount.r_fo)?);
        let base = start.compose(&t_bo.inverse());
        Ok(Self {
            truth,
            estimated,
            mount,
            start,
            base: Pose::new(base.r, base.t)?,
            q0,
        })
    }
}

/// Settings of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RedundantRunConfig<const N: usize> {
    /// Control period, s (default 1e-3).
    pub dt: f64,
    /// Duration, s.
    pub duration: f64,
    /// The cameras (default [`CameraConfig::default`]: 30 Hz, one frame of latency, 0.5 px
    /// noise, 5 % drops).
    pub camera: CameraConfig,
    /// The law's gains and limits.
    pub law: RedundantConfig<N>,
    /// The goal relative to the start pose.
    pub goal: GoalOffset,
    /// Keep a record every this many ticks (0 = none).
    pub record_every: usize,
}

impl<const N: usize> RedundantRunConfig<N> {
    /// Defaults for `arm` over `duration` s (the law's [`RedundantConfig::for_chain`] with
    /// `K_p = 2`).
    pub fn new(arm: &Chain<N>, duration: f64) -> Self {
        let mut law = RedundantConfig::for_chain(arm);
        law.k_p = Vec6::repeat(2.0);
        Self {
            dt: 1e-3,
            duration,
            camera: CameraConfig::default(),
            law,
            goal: GoalOffset::default(),
            record_every: 10,
        }
    }
}

/// One recorded tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RedundantRecord<const N: usize> {
    /// Time, s.
    pub t: f64,
    /// Joint positions.
    pub q: JointVec<N>,
    /// Commanded (= actual) joint velocities.
    pub qdot: JointVec<N>,
    /// Image error of the centre `|X_s(o) - X_s(goal)|`, px (noise-free).
    pub err_px: f64,
    /// Orientation error, deg.
    pub err_deg: f64,
    /// Task scale of the law (1 = full task).
    pub task_scale: f64,
    /// Number of joints saturated by the law.
    pub saturated: usize,
}

/// What a run gives.
#[derive(Debug, Clone, PartialEq)]
pub struct RedundantRun<const N: usize> {
    /// Records (every `record_every` ticks).
    pub records: Vec<RedundantRecord<N>>,
    /// Final image error of the centre, px.
    pub final_px: f64,
    /// Final position error of the marker, mm.
    pub final_mm: f64,
    /// Final orientation error, deg.
    pub final_deg: f64,
    /// Ticks with a joint outside its position limits (expected 0).
    pub position_violations: usize,
    /// Ticks with a joint speed above its limit (expected 0).
    pub speed_violations: usize,
    /// Smallest distance of any joint to one of its position limits over the run (rad or m).
    pub min_limit_distance: f64,
    /// The joint of that smallest distance (0-based).
    pub min_limit_joint: usize,
    /// Ticks in which the law saturated at least one joint.
    pub saturated_ticks: usize,
    /// Ticks in which the law scaled the task down.
    pub scaled_ticks: usize,
    /// Ticks with a law error (zero commanded).
    pub errors: usize,
    /// The first law error, if any.
    pub first_error: Option<CoreError>,
    /// Ticks run.
    pub ticks: usize,
    /// First time after which the centre stays within 1 px and the orientation within 0.5 deg
    /// to the end, s (`None` if never).
    pub settled_at: Option<f64>,
    /// Final joint positions.
    pub q_final: JointVec<N>,
}

/// `R_s` of a marker pose for the `tri` frame with `ysign`: `[x_o, ysign y_o, ysign z_o]`.
fn frame_of(r: &Mat3, ysign: f64) -> Mat3 {
    r * Mat3::from_diagonal(&Vec3::new(1.0, ysign, ysign))
}

/// Runs the regulation of `arm` (controller model = true arm: a kinematic plant) on `scene`.
/// Errors only for an invalid set-up (bad configuration, start pose not visible).
pub fn run_redundant<const N: usize>(
    scene: &RedundantScene<N>,
    arm: &Chain<N>,
    cfg: &RedundantRunConfig<N>,
) -> Result<RedundantRun<N>, CoreError> {
    if !(cfg.dt > 0.0 && cfg.duration >= 0.0 && cfg.dt.is_finite() && cfg.duration.is_finite()) {
        return Err(CoreError::InvalidParameter);
    }
    let opts = ChainOptions::default();
    let model = VccModel::from_setup(&scene.estimated)?;
    let truth = VccModel::from_setup(&scene.truth)?;
    let mut law = RedundantLaw::new(model, *arm, scene.base, scene.mount, opts, cfg.law)?;
    let marker = SquareMarker::default();
    let mut cams = StereoSim::new(scene.truth, truth, marker, cfg.camera)?;
    let g = cfg.goal;
    let goal = Pose::new(
        scene.start.r * exp(&g.rot),
        scene.start.t + scene.start.r * g.dp,
    )?;
    let reference = VisualReference {
        xs: model.features_from_point(&goal.t)?,
        r_s: frame_of(&goal.r, opts.ysign),
        dw: Vec6::zeros(),
        ddw: Vec6::zeros(),
    };
    let xs_goal_true = truth.features_from_point(&goal.t)?;
    let mut q = scene.q0;
    cams.prime(&law.marker_pose(&q)?)?;
    let lim = *arm.position_limits();
    let speed = cfg.law.speed_limit;
    let steps = (cfg.duration / cfg.dt).round() as usize;
    let mut run = RedundantRun {
        records: Vec::new(),
        final_px: f64::NAN,
        final_mm: f64::NAN,
        final_deg: f64::NAN,
        position_violations: 0,
        speed_violations: 0,
        min_limit_distance: f64::INFINITY,
        min_limit_joint: 0,
        saturated_ticks: 0,
        scaled_ticks: 0,
        errors: 0,
        first_error: None,
        ticks: steps,
        settled_at: None,
        q_final: q,
    };
    let mut settled_since: Option<f64> = None;
    for k in 0..=steps {
        let t = k as f64 * cfg.dt;
        let pose = law.marker_pose(&q)?;
        // ground truth
        let err_px = truth
            .features_from_point(&pose.t)
            .map_or(f64::INFINITY, |x| (x - xs_goal_true).norm());
        let err_deg = angle(&(pose.r * goal.r.transpose())).to_degrees();
        let err_mm = (pose.t - goal.t).norm() * 1e3;
        if err_px <= 1.0 && err_deg <= 0.5 {
            settled_since.get_or_insert(t);
        } else {
            settled_since = None;
        }
        let mut out_of_range = false;
        for i in 0..N {
            let d = (q[i] - lim.min[i]).min(lim.max[i] - q[i]);
            out_of_range |= d < 0.0;
            if d < run.min_limit_distance {
                run.min_limit_distance = d;
                run.min_limit_joint = i;
            }
        }
        run.position_violations += usize::from(out_of_range);
        if k == steps {
            run.final_px = err_px;
            run.final_mm = err_mm;
            run.final_deg = err_deg;
            break;
        }
        let feats = cams.tick(t, &pose).copied();
        let qdot = match feats.map(|f| law.step(&f, &q, &reference)) {
            Some(Ok(v)) => v,
            Some(Err(e)) => {
                run.errors += 1;
                run.first_error.get_or_insert(e);
                JointVec::<N>::zeros()
            }
            None => {
                run.errors += 1;
                JointVec::<N>::zeros()
            }
        };
        let d = law.diagnostics();
        let nsat = d.saturated.iter().filter(|s| **s).count();
        run.saturated_ticks += usize::from(nsat > 0);
        run.scaled_ticks += usize::from(d.task_scale < 1.0);
        run.speed_violations += usize::from(
            qdot.iter()
                .zip(speed.iter())
                .any(|(v, l)| v.abs() > l * (1.0 + 1e-12)),
        );
        if cfg.record_every > 0 && k % cfg.record_every == 0 {
            run.records.push(RedundantRecord {
                t,
                q,
                qdot,
                err_px,
                err_deg,
                task_scale: d.task_scale,
                saturated: nsat,
            });
        }
        q += qdot * cfg.dt;
    }
    run.settled_at = settled_since;
    run.q_final = q;
    Ok(run)
}
