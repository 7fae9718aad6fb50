//! The UR5 visual-servoing scenarios (issue 4): `ur5-regulate` drives the flange marker to a
//! visual goal, `ur5-track` makes it follow a moving target marker with the paper's visual offset
//! `[118, 20, -100]` px on `X_s(o)` and none on the orientation.
//!
//! **Loop** (control period `dt` = 1 ms): at tick `t` the simulated cameras ([`StereoSim`]:
//! 30 Hz, latency, noise, drops, hold) deliver the newest marker features, the controller
//! computes its command from them, the joint state and the reference at `t`, and the true plant
//! ([`Ur5Plant`], RK4, torque held) advances by `dt`. Controllers: the adaptive SMC with torque
//! output ([`ControllerKind::Smc`]), the SMC with velocity output and the kinematic law
//! `J_s^-1 (dW_sd - K_p e)`, both through the inner velocity loop of [`VelocityServo`]. A
//! controller error applies [`SmcController::fallback`](vcc_core::control::smc::SmcController::fallback) (hold) or zero velocity for that tick and
//! is counted.
//!
//! **Scene.** The marker's start pose faces both cameras at the rig's workspace centre
//! ([`facing_pose`], [`workspace_centre`]); the base is placed so that the arm is at
//! [`Q_START`] there ([`placement`]).
//!
//! **Reference.** Regulation: the noise-free features of the goal pose (start pose moved by
//! [`GoalOffset`]), static. Tracking: the target's pose follows [`TargetPath`] from the start pose
//! minus the visual offset (the target centre's features at t = 0 are `X_s(o_start) - offset`);
//! the controller knows the path: `X_sd = X_s(p_t) + offset`, `R_sd = R_s(target)`,
//! `dW_sd = [J_X(p_t) pdot_t; w_t]` and `ddW_sd` (with `dJ_X/dt` and `dw_t/dt` by central
//! differences), computed with the controller's model.
//!
//! **Ground truth and metrics.** The visual error is evaluated noise-free from the true marker
//! pose: `e = [X_s(o) - X_sd; log(R_s R_sd^T)]`, with `|e_lin|` in px and `|e_w|` in rad; the
//! Cartesian error is that of the marker against the pose that has the desired features (`mm`,
//! `deg`). Final values are at the end; RMS over the whole run.

use vcc_core::control::{
    ChainOptions, Command, ControlInputs, Controller, ControllerGains, MarkerMount, OutputMode,
    SignMode, SmcConfig, VisualChain, VisualReference,
};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::pose::Pose;
use vcc_core::rigs::RigSetup;
use vcc_core::robot::{Chain, ThetaFriction};
use vcc_core::so3::{angle, exp, log};
use vcc_core::vcc::{MarkerFeatures, VccModel};
use vcc_core::{Error as CoreError, Mat3, Vec3, Vec6};

use crate::stereo_sim::{CameraConfig, CameraStats, StereoSim};
use crate::ur5::{
    ARMATURE, PlantParams, Q_START, Ur5Plant, VelocityLoop, VelocityServo, facing_pose, placement,
    workspace_centre,
};

/// The paper's visual offset of the tracking task, px on `(u_l, v_l, u_rv)`.
pub const PAPER_OFFSET_PX: [f64; 3] = [118.0, 20.0, -100.0];

/// Which controller runs: the one list of `vcc-core` ([`vcc_core::control::ControllerKind`]).
/// The velocity kinds (kinematic, classical, smc-velocity) run through the inner velocity loop.
pub use vcc_core::control::ControllerKind;

/// The regulation goal relative to the start pose, in the start marker's axes `(x_o, y_o, z_o)`
/// (so that it means the same on every rig): `p_goal = p_start + R_start dp`,
/// `R_goal = R_start exp(S(rot))`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalOffset {
    /// Translation, m, start-marker axes.
    pub dp: Vec3,
    /// Rotation vector, rad, start-marker axes.
    pub rot: Vec3,
}

impl Default for GoalOffset {
    /// `dp = (-0.08, -0.06, 0.05)` m (along `-x_o`, up, away from the cameras: on rig O
    /// `(-0.092, -0.06, -0.021)` m in frame 0, away from the virtual focal plane), 25 deg about
    /// `n(0.2, 0.4, 0.9)`.
    fn default() -> Self {
        Self {
            dp: Vec3::new(-0.08, -0.06, 0.05),
            rot: Vec3::new(0.2, 0.4, 0.9).normalize() * 25f64.to_radians(),
        }
    }
}

/// The target's smooth path (starting at rest): `p_t = p_t0 + a (1 - cos(2 pi f t))` per
/// component, `R_t = exp(S(b (1 - cos(2 pi f_r t)))) R_t0` (frame 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetPath {
    /// Amplitudes `a`, m.
    pub amp: Vec3,
    /// Frequencies `f`, Hz.
    pub freq: Vec3,
    /// Rotation amplitudes `b`, rad.
    pub rot_amp: Vec3,
    /// Rotation frequencies `f_r`, Hz.
    pub rot_freq: Vec3,
}

impl Default for TargetPath {
    /// `a = (0.05, 0.04, 0.05)` m at `(0.20, 0.25, 0.15)` Hz; `b = (8, 6, 10)` deg at
    /// `(0.15, 0.20, 0.25)` Hz: up to 0.1 m and 20 deg from the start, peak speed about 0.06 m/s.
    fn default() -> Self {
        Self {
            amp: Vec3::new(0.05, 0.04, 0.05),
            freq: Vec3::new(0.20, 0.25, 0.15),
            rot_amp: Vec3::new(8.0, 6.0, 10.0).map(f64::to_radians),
            rot_freq: Vec3::new(0.15, 0.20, 0.25),
        }
    }
}

impl TargetPath {
    fn omega(f: &Vec3) -> Vec3 {
        f * (2.0 * std::f64::consts::PI)
    }

    /// Displacement, velocity and acceleration of the position at `t` (m, m/s, m/s^2).
    pub fn position(&self, t: f64) -> (Vec3, Vec3, Vec3) {
        let w = Self::omega(&self.freq);
        let c = (w * t).map(f64::cos);
        let s = (w * t).map(f64::sin);
        (
            self.amp.component_mul(&c.map(|x| 1.0 - x)),
            self.amp.component_mul(&w).component_mul(&s),
            self.amp
                .component_mul(&w.component_mul(&w))
                .component_mul(&c),
        )
    }

    /// The rotation `exp(S(b (1 - cos(2 pi f_r t))))`.
    pub fn rotation(&self, t: f64) -> Mat3 {
        let w = Self::omega(&self.rot_freq);
        exp(&self.rot_amp.component_mul(&(w * t).map(|x| 1.0 - x.cos())))
    }

    /// Spatial angular velocity of [`TargetPath::rotation`] at `t`, rad/s (central difference,
    /// step 1e-5 s).
    pub fn angular_velocity(&self, t: f64) -> Vec3 {
        let h = 1e-5;
        log(&(self.rotation(t + h) * self.rotation(t - h).transpose()))
            .map_or(Vec3::zeros(), |v| v / (2.0 * h))
    }
}

/// What the run does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Task {
    /// Drive the marker to the goal pose.
    Regulate(GoalOffset),
    /// Follow the target with a visual offset (px).
    Track {
        /// The target's path.
        path: TargetPath,
        /// Offset on `X_s(o)`, px.
        offset_px: Vec3,
    },
}

impl Task {
    /// Tracking with the default path and the paper's offset.
    pub fn paper_track() -> Self {
        Task::Track {
            path: TargetPath::default(),
            offset_px: Vec3::from(PAPER_OFFSET_PX),
        }
    }

    /// The scenario's name (`ur5-regulate`, `ur5-track`).
    pub fn name(&self) -> &'static str {
        match self {
            Task::Regulate(_) => "ur5-regulate",
            Task::Track { .. } => "ur5-track",
        }
    }
}

/// Settings of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ur5Config {
    /// The controller.
    pub controller: ControllerKind,
    /// Control period and plant tick, s (default 1e-3).
    pub dt: f64,
    /// Duration, s.
    pub duration: f64,
    /// SMC gains (adaptation, sign mode and output are overridden by the fields below).
    pub smc: SmcConfig,
    /// Adaptation of `Theta_hat` on or off.
    pub adaptation: bool,
    /// `tanh` or the exact sign.
    pub sign: SignMode,
    /// The cameras.
    pub camera: CameraConfig,
    /// How the true arm differs from the model.
    pub plant: PlantParams,
    /// The inner velocity loop of the velocity-output controllers.
    pub velocity_loop: VelocityLoop,
    /// Keep a [`Ur5Record`] every this many ticks (0 = none; the metrics use every tick).
    pub record_every: usize,
    /// Form the controller's error against the reference at the held frame's exposure time
    /// (`X_sd(t_exp)`, `R_sd(t_exp)`; the feed-forward `dW_sd`, `ddW_sd` stay at `t`). Without it
    /// a latency `tau` biases a tracking run by about `dX_sd/dt tau` (default on; no effect on a
    /// static goal).
    pub align_reference: bool,
}

pub use vcc_core::robot::ur5::{TUNED_FRICTION_FLOOR, TUNED_GAMMA, tuned_smc};

impl Ur5Config {
    /// Defaults: SMC, 1 ms, the tuned gains, adaptation on, tanh, default cameras and plant.
    pub fn new(controller: ControllerKind, duration: f64) -> Self {
        Self {
            controller,
            dt: 1e-3,
            duration,
            smc: tuned_smc(&Chain::ur5()),
            adaptation: true,
            sign: SignMode::Tanh,
            camera: CameraConfig::default(),
            plant: PlantParams::default(),
            velocity_loop: VelocityLoop::default(),
            record_every: 1,
            align_reference: true,
        }
    }
}

/// The geometry of a run: rigs, marker mount, start pose, base placement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ur5Scene {
    /// The rig that images the marker.
    pub truth: RigSetup,
    /// The rig the controller believes.
    pub estimated: RigSetup,
    /// The marker on the flange.
    pub mount: MarkerMount,
    /// The marker's start pose (frame 0).
    pub start: Pose,
    /// The base pose `T_0b`.
    pub base: Pose,
    /// The start configuration, rad.
    pub q0: Vec6,
}

impl Ur5Scene {
    /// The scene of a rig (`name` selects the workspace centre, see [`workspace_centre`]).
    pub fn new(name: &str, truth: RigSetup, estimated: RigSetup) -> Result<Self, CoreError> {
        let centre = workspace_centre(name, &truth);
        Self::at(truth, estimated, &centre)
    }

    /// The scene with the marker starting at `centre` (frame 0, m), facing the cameras.
    pub fn at(truth: RigSetup, estimated: RigSetup, centre: &Vec3) -> Result<Self, CoreError> {
        let mount = MarkerMount::default();
        let start = facing_pose(&truth, centre)?;
        let base = placement(&start, &mount)?;
        Ok(Self {
            truth,
            estimated,
            mount,
            start,
            base,
            q0: Vec6::from(Q_START),
        })
    }

    /// The controller's visual chain (estimated rig, nominal UR5, this base and mount).
    pub fn visual_chain(&self) -> Result<VisualChain, CoreError> {
        self.visual_chain_for(&Chain::ur5())
    }

    /// The controller's visual chain for another arm model `arm` (e.g. one read by vcc-arm).
    pub fn visual_chain_for(&self, arm: &Chain) -> Result<VisualChain, CoreError> {
        VisualChain::new(
            VccModel::from_setup(&self.estimated)?,
            *arm,
            self.base,
            self.mount,
            ChainOptions::default(),
        )
    }
}

/// One recorded tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ur5Record {
    /// Time, s.
    pub t: f64,
    /// Joint angles, rad.
    pub q: Vec6,
    /// Joint velocities, rad/s.
    pub qdot: Vec6,
    /// Joint torques applied over the tick, N m.
    pub tau: Vec6,
    /// The velocity command (velocity modes) or `qdot_r` (torque mode), rad/s.
    pub qdot_cmd: Vec6,
    /// The end-effector marker's `X_s(o)`, noise-free, px.
    pub xs: Vec3,
    /// The held measured `X_s(o)`, px.
    pub xs_meas: Vec3,
    /// `X_sd(o)`, px.
    pub xs_des: Vec3,
    /// The target's `X_s(o)` (tracking; equals `xs_des` for regulation), px.
    pub xs_target: Vec3,
    /// End-effector visual orientation `log(R_s R_s(0)^T)`, rad (frame 0 axes).
    pub rot: Vec3,
    /// Desired visual orientation `log(R_sd R_s(0)^T)`, rad.
    pub rot_des: Vec3,
    /// The true visual error `[X_s(o) - X_sd; log(R_s R_sd^T)]` (px, rad).
    pub e: Vec6,
    /// Cartesian position error, mm.
    pub pos_err_mm: f64,
    /// Cartesian orientation error, deg.
    pub ang_err_deg: f64,
    /// Estimated link masses `m_hat_1..6`, kg.
    pub masses: Vec6,
    /// `|Theta_hat - Theta_hat(0)| / |Theta_hat(0)|`.
    pub theta_dev: f64,
    /// A torque was clamped (by the controller or the inner velocity loop).
    pub torque_saturated: bool,
    /// The speed scaling applied.
    pub speed_scale: f64,
    /// The controller's error at this tick, if any.
    pub error: Option<CoreError>,
}

/// Error metrics of a run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ur5Metrics {
    /// `|e_lin|` at the end, px.
    pub final_px: f64,
    /// `|e_w|` at the end, rad.
    pub final_rad: f64,
    /// RMS of `|e_lin|` over the run, px.
    pub rms_px: f64,
    /// RMS of `|e_w|` over the run, rad.
    pub rms_rad: f64,
    /// Largest `|e_lin|`, px.
    pub max_px: f64,
    /// Cartesian position error at the end, mm.
    pub final_mm: f64,
    /// Cartesian orientation error at the end, deg.
    pub final_deg: f64,
    /// RMS Cartesian position error, mm.
    pub rms_mm: f64,
    /// RMS Cartesian orientation error, deg.
    pub rms_deg: f64,
    /// First time after which `|e_lin| < 2 px` and the orientation error `< 1 deg` until the
    /// end, s.
    pub settle_time: Option<f64>,
    /// Ticks with a clamped torque (the controller's clamp, or the inner velocity loop's).
    pub torque_saturated_ticks: usize,
    /// Ticks with the speed scaling active.
    pub speed_scaled_ticks: usize,
    /// Ticks at which the controller returned an error.
    pub controller_errors: usize,
    /// The first controller error and its time, s.
    pub first_error: Option<(f64, CoreError)>,
    /// Largest `|tau_i|` per joint, N m.
    pub max_tau: Vec6,
    /// Chattering measure: RMS over ticks of `|tau_k - tau_{k-1}|` (N m per tick).
    pub tau_step_rms: f64,
    /// RMS torque `|tau|`, N m.
    pub tau_rms: f64,
    /// Camera frame counts.
    pub camera: CameraStats,
}

/// The result of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Ur5Run {
    /// What ran.
    pub task: Task,
    /// The settings.
    pub config: Ur5Config,
    /// The scene.
    pub scene: Ur5Scene,
    /// Recorded ticks.
    pub records: Vec<Ur5Record>,
    /// The metrics.
    pub metrics: Ur5Metrics,
    /// `Theta_hat(0)` (the nominal model).
    pub theta0: ThetaFriction,
    /// `Theta_hat` at the end.
    pub theta_final: ThetaFriction,
    /// The true parameters (for comparison).
    pub theta_true: ThetaFriction,
}

/// The desired visual trajectory of a task at time `t`, with the desired (Cartesian) pose.
struct Desired {
    reference: VisualReference,
    xs_target: Vec3,
    pose: Pose,
}

/// `R_s` of a marker pose for the `tri` frame with `ysign`: `[x_o, ysign y_o, ysign z_o]`.
fn frame_of(r: &Mat3, ysign: f64) -> Mat3 {
    r * Mat3::from_diagonal(&Vec3::new(1.0, ysign, ysign))
}

struct TaskEval {
    task: Task,
    model: VccModel,
    truth: VccModel,
    ysign: f64,
    goal: Pose,
    target0: Pose,
}

impl TaskEval {
    fn new(task: Task, scene: &Ur5Scene, ysign: f64) -> Result<Self, CoreError> {
        let model = VccModel::from_setup(&scene.estimated)?;
        let truth = VccModel::from_setup(&scene.truth)?;
        let (goal, target0) = match task {
            Task::Regulate(g) => {
                let goal = Pose::new(
                    scene.start.r * exp(&g.rot),
                    scene.start.t + scene.start.r * g.dp,
                )?;
                (goal, goal)
            }
            Task::Track { offset_px, .. } => {
                let xs0 = truth.features_from_point(&scene.start.t)?;
                let p = truth.triangulate(&(xs0 - offset_px))?;
                let target0 = Pose::new(scene.start.r, p)?;
                (scene.start, target0)
            }
        };
        Ok(Self {
            task,
            model,
            truth,
            ysign,
            goal,
            target0,
        })
    }

    fn at(&self, t: f64) -> Result<Desired, CoreError> {
        match self.task {
            Task::Regulate(_) => {
                let xs = self.model.features_from_point(&self.goal.t)?;
                Ok(Desired {
                    reference: VisualReference {
                        xs,
                        r_s: frame_of(&self.goal.r, self.ysign),
                        dw: Vec6::zeros(),
                        ddw: Vec6::zeros(),
                    },
                    xs_target: xs,
                    pose: self.goal,
                })
            }
            Task::Track { path, offset_px } => {
                let (d, v, a) = path.position(t);
                let p = self.target0.t + d;
                let r = path.rotation(t) * self.target0.r;
                let xs_t = self.model.features_from_point(&p)?;
                let jx = self.model.jacobian(&p)?;
                let h = 1e-5;
                let jdot = (self.model.jacobian(&(p + v * h))?
                    - self.model.jacobian(&(p - v * h))?)
                    / (2.0 * h);
                let w = path.angular_velocity(t);
                let hw = 1e-4;
                let dw =
                    (path.angular_velocity(t + hw) - path.angular_velocity(t - hw)) / (2.0 * hw);
                let xv = jx * v;
                let xa = jx * a + jdot * v;
                let xs = xs_t + offset_px;
                let p_des = self.truth.triangulate(&xs)?;
                Ok(Desired {
                    reference: VisualReference {
                        xs,
                        r_s: frame_of(&r, self.ysign),
                        dw: Vec6::new(xv.x, xv.y, xv.z, w.x, w.y, w.z),
                        ddw: Vec6::new(xa.x, xa.y, xa.z, dw.x, dw.y, dw.z),
                    },
                    xs_target: xs_t,
                    pose: Pose { r, t: p_des },
                })
            }
        }
    }
}

/// Runs a scenario on a scene. Errors only if the set-up is invalid (for example the start pose
/// is not visible).
pub fn run_ur5(scene: &Ur5Scene, task: Task, cfg: &Ur5Config) -> Result<Ur5Run, CoreError> {
    run_arm(scene, task, cfg, &Chain::ur5(), &Vec6::from(ARMATURE))
}

/// [`run_ur5`] with another nominal arm `arm` (the controller's model and, through
/// `cfg.plant`, the true plant's) and the controller's assumed armature `armature` (kg m^2).
/// `run_ur5` is this with `Chain::ur5()` and the UR5's [`ARMATURE`].
pub fn run_arm(
    scene: &Ur5Scene,
    task: Task,
    cfg: &Ur5Config,
    arm: &Chain,
    armature: &Vec6,
) -> Result<Ur5Run, CoreError> {
    if !(cfg.dt > 0.0 && cfg.duration >= 0.0 && cfg.dt.is_finite() && cfg.duration.is_finite()) {
        return Err(CoreError::InvalidParameter);
    }
    let vchain = scene.visual_chain_for(arm)?;
    let ysign = vchain.options().ysign;
    let nominal = *arm;
    let true_chain = cfg.plant.true_chain(&nominal)?;
    let mut plant = Ur5Plant::new(true_chain, cfg.plant.armature, cfg.plant.substeps, scene.q0)?;
    let mut servo = VelocityServo::new(nominal, *armature, cfg.velocity_loop);
    let marker = SquareMarker::default();
    let mut camera = StereoSim::new(scene.truth, *vchain.model(), marker, cfg.camera)?;
    let eval = TaskEval::new(task, scene, ysign)?;
    let theta0 = nominal.theta_friction();
    let mut smc_cfg = cfg.smc;
    smc_cfg.adaptation = cfg.adaptation;
    smc_cfg.sign = cfg.sign;
    let gains = ControllerGains {
        k_p: smc_cfg.k_p,
        speed_limit: smc_cfg.speed_limit,
        torque_limit: smc_cfg.torque_limit,
        kappa: Some(smc_cfg.kappa),
        adaptation: cfg.adaptation,
    };
    let desired_of =
        |pose: &Pose| StereoObservation::project(vchain.model().rig(), &marker, &pose.t, &pose.r);
    let mut desired = desired_of(&eval.at(0.0)?.pose)?;
    let mut ctrl = Controller::build(cfg.controller, vchain, smc_cfg, &gains, &desired)?;
    let start_pose = vchain.marker_pose(&plant.q)?;
    camera.prime(&start_pose)?;
    let r_s0 = frame_of(&start_pose.r, ysign);
    let steps = (cfg.duration / cfg.dt).round() as usize;
    let mut records = Vec::with_capacity(steps.checked_div(cfg.record_every).map_or(0, |n| n + 1));
    let mut acc = Accumulator::default();
    let mut m = Ur5Metrics::default();
    let mut prev_tau: Option<Vec6> = None;
    for k in 0..=steps {
        let t = k as f64 * cfg.dt;
        let pose = vchain.marker_pose(&plant.q)?;
        let held: Option<MarkerFeatures> = camera.tick(t, &pose).copied();
        let des = eval.at(t)?;
        let mut reference = des.reference;
        if cfg.align_reference {
            let t_exp = camera.held_capture_time();
            if t_exp.is_finite() && t_exp < t {
                let old = eval.at(t_exp.max(0.0))?.reference;
                reference.xs = old.xs;
                reference.r_s = old.r_s;
            }
        }
        let (q, qdot) = (plant.q, plant.qdot);
        if cfg.controller == ControllerKind::Classical {
            let d = desired_of(&des.pose)?;
            if d != desired {
                desired = d;
                ctrl.set_desired(&desired)?;
            }
        }
        let result: Result<Command, CoreError> = match (&held, camera.held_observation()) {
            (Some(f), Some(obs)) => ctrl
                .step(&ControlInputs {
                    features: Some(f),
                    observation: obs,
                    q,
                    qdot,
                    reference: Some(&reference),
                    t,
                    dt: cfg.dt,
                })
                .map(|(c, _)| c),
            _ => Err(CoreError::NonFinite),
        };
        let (cmd, err) = match result {
            Ok(c) => (c, None),
            Err(e) => {
                let c = match &ctrl {
                    Controller::Smc(c) => c.fallback(&q, &qdot),
                    Controller::Kinematic(_) | Controller::Classical(_) => Command {
                        output: OutputMode::Velocity,
                        tau: Vec6::zeros(),
                        qdot: Vec6::zeros(),
                        torque_saturated: false,
                        speed_scale: 1.0,
                    },
                };
                (c, Some(e))
            }
        };
        if let Some(e) = err {
            m.controller_errors += 1;
            m.first_error.get_or_insert((t, e));
        }
        // ground truth
        let xs = eval.truth.features_from_point(&pose.t)?;
        let r_s = frame_of(&pose.r, ysign);
        let ep = xs - des.reference.xs;
        let ew = log(&(r_s * des.reference.r_s.transpose()))?;
        let pos_err_mm = (pose.t - des.pose.t).norm() * 1e3;
        let ang_err_deg = angle(&(pose.r * des.pose.r.transpose())).to_degrees();
        acc.add(ep.norm(), ew.norm(), pos_err_mm, ang_err_deg);
        if ep.norm() < 2.0 && ang_err_deg < 1.0 {
            m.settle_time.get_or_insert(t);
        } else {
            m.settle_time = None;
        }
        // apply
        let (tau, clamped) = if k < steps {
            match cmd.output {
                OutputMode::Torque => {
                    plant.step(&cmd.tau, cfg.dt)?;
                    (cmd.tau, cmd.torque_saturated)
                }
                OutputMode::Velocity => {
                    let tau = servo.apply(&mut plant, &cmd.qdot, cfg.dt)?;
                    (tau, servo.clamped())
                }
            }
        } else {
            (cmd.tau, cmd.torque_saturated)
        };
        if clamped {
            m.torque_saturated_ticks += 1;
        }
        if cmd.speed_scale < 1.0 {
            m.speed_scaled_ticks += 1;
        }
        for (mx, v) in m.max_tau.iter_mut().zip(tau.iter()) {
            *mx = mx.max(v.abs());
        }
        acc.tau_sq += tau.norm_squared();
        if let Some(p) = prev_tau {
            acc.dtau_sq += (tau - p).norm_squared();
            acc.n_dtau += 1;
        }
        prev_tau = Some(tau);
        if cfg.record_every > 0 && k % cfg.record_every == 0 {
            let th = match &ctrl {
                Controller::Smc(c) => *c.theta_hat(),
                Controller::Kinematic(_) | Controller::Classical(_) => theta0,
            };
            let mut masses = Vec6::zeros();
            for (i, mm) in masses.iter_mut().enumerate() {
                *mm = th.get(10 * i).copied().unwrap_or(f64::NAN);
            }
            records.push(Ur5Record {
                t,
                q,
                qdot,
                tau,
                qdot_cmd: cmd.qdot,
                xs,
                xs_meas: held.map_or(Vec3::repeat(f64::NAN), |f| f.centre),
                xs_des: des.reference.xs,
                xs_target: des.xs_target,
                rot: log(&(r_s * r_s0.transpose()))?,
                rot_des: log(&(des.reference.r_s * r_s0.transpose()))?,
                e: Vec6::new(ep.x, ep.y, ep.z, ew.x, ew.y, ew.z),
                pos_err_mm,
                ang_err_deg,
                masses,
                theta_dev: (th - theta0).norm() / theta0.norm(),
                torque_saturated: clamped,
                speed_scale: cmd.speed_scale,
                error: err,
            });
        }
        if k == steps {
            m.final_px = ep.norm();
            m.final_rad = ew.norm();
            m.final_mm = pos_err_mm;
            m.final_deg = ang_err_deg;
        }
    }
    acc.finish(&mut m);
    m.camera = *camera.stats();
    let theta_final = match &ctrl {
        Controller::Smc(c) => *c.theta_hat(),
        Controller::Kinematic(_) | Controller::Classical(_) => theta0,
    };
    Ok(Ur5Run {
        task,
        config: *cfg,
        scene: *scene,
        records,
        metrics: m,
        theta0,
        theta_final,
        theta_true: plant.chain().theta_friction(),
    })
}

#[derive(Default)]
struct Accumulator {
    n: usize,
    px_sq: f64,
    rad_sq: f64,
    mm_sq: f64,
    deg_sq: f64,
    max_px: f64,
    tau_sq: f64,
    dtau_sq: f64,
    n_dtau: usize,
}

impl Accumulator {
    fn add(&mut self, px: f64, rad: f64, mm: f64, deg: f64) {
        self.n += 1;
        self.px_sq += px * px;
        self.rad_sq += rad * rad;
        self.mm_sq += mm * mm;
        self.deg_sq += deg * deg;
        self.max_px = self.max_px.max(px);
    }

    fn finish(&self, m: &mut Ur5Metrics) {
        let n = self.n.max(1) as f64;
        m.rms_px = (self.px_sq / n).sqrt();
        m.rms_rad = (self.rad_sq / n).sqrt();
        m.rms_mm = (self.mm_sq / n).sqrt();
        m.rms_deg = (self.deg_sq / n).sqrt();
        m.max_px = self.max_px;
        m.tau_rms = (self.tau_sq / n).sqrt();
        m.tau_step_rms = (self.dtau_sq / self.n_dtau.max(1) as f64).sqrt();
    }
}

/// The CSV header of [`write_csv`], in column order. Units: s, rad, rad/s, N m, px, mm, deg, kg.
pub const CSV_HEADER: [&str; 62] = [
    "t_s",
    "q1_rad",
    "q2_rad",
    "q3_rad",
    "q4_rad",
    "q5_rad",
    "q6_rad",
    "qd1_radps",
    "qd2_radps",
    "qd3_radps",
    "qd4_radps",
    "qd5_radps",
    "qd6_radps",
    "tau1_Nm",
    "tau2_Nm",
    "tau3_Nm",
    "tau4_Nm",
    "tau5_Nm",
    "tau6_Nm",
    "qdcmd1_radps",
    "qdcmd2_radps",
    "qdcmd3_radps",
    "qdcmd4_radps",
    "qdcmd5_radps",
    "qdcmd6_radps",
    "xs_ul_px",
    "xs_vl_px",
    "xs_urv_px",
    "xsmeas_ul_px",
    "xsmeas_vl_px",
    "xsmeas_urv_px",
    "xsd_ul_px",
    "xsd_vl_px",
    "xsd_urv_px",
    "xstarget_ul_px",
    "xstarget_vl_px",
    "xstarget_urv_px",
    "rot_x_rad",
    "rot_y_rad",
    "rot_z_rad",
    "rotd_x_rad",
    "rotd_y_rad",
    "rotd_z_rad",
    "e_ul_px",
    "e_vl_px",
    "e_urv_px",
    "e_wx_rad",
    "e_wy_rad",
    "e_wz_rad",
    "pos_err_mm",
    "ang_err_deg",
    "m1_kg",
    "m2_kg",
    "m3_kg",
    "m4_kg",
    "m5_kg",
    "m6_kg",
    "theta_dev",
    "torque_saturated",
    "speed_scale",
    "error",
    "controller",
];

/// Writes the records of `run` as CSV.
pub fn write_csv<W: std::io::Write>(out: W, run: &Ur5Run) -> crate::Result<()> {
    let mut w = csv::Writer::from_writer(out);
    w.write_record(CSV_HEADER)?;
    let mut row: Vec<String> = Vec::with_capacity(CSV_HEADER.len());
    for r in &run.records {
        row.clear();
        row.push(format!("{:.6}", r.t));
        for v in
            r.q.iter()
                .chain(r.qdot.iter())
                .chain(r.tau.iter())
                .chain(r.qdot_cmd.iter())
                .chain(r.xs.iter())
                .chain(r.xs_meas.iter())
                .chain(r.xs_des.iter())
                .chain(r.xs_target.iter())
                .chain(r.rot.iter())
                .chain(r.rot_des.iter())
                .chain(r.e.iter())
        {
            row.push(format!("{v:.9}"));
        }
        row.push(format!("{:.6e}", r.pos_err_mm));
        row.push(format!("{:.6e}", r.ang_err_deg));
        for v in r.masses.iter() {
            row.push(format!("{v:.6}"));
        }
        row.push(format!("{:.6e}", r.theta_dev));
        row.push(u8::from(r.torque_saturated).to_string());
        row.push(format!("{:.6}", r.speed_scale));
        row.push(r.error.map(|e| e.to_string()).unwrap_or_default());
        row.push(run.config.controller.name().to_owned());
        w.write_record(&row)?;
    }
    w.flush().map_err(csv::Error::from)?;
    Ok(())
}
