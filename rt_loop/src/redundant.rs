//! The 7-joint arm (e.g. the Franka Panda of `robots/panda.urdf`) in vcc-rt: its set-up, its
//! limits and the redundant kinematic law's real-time cycle.
//!
//! # How vcc-rt handles N in {6, 7} (design)
//!
//! The core is const-generic (`Chain<N>`, `RedundantLaw<N>`) and the wire carries the joint
//! count (`vcc.JointState.v3` / `vcc.JointCommand.v3`: arrays of `MAX_JOINTS = 7`, `joints`).
//! vcc-rt instantiates the core twice and chooses at start-up, never in the cycle:
//!
//! * **Set-up**: [`resolve_any`] reads the model's joint count ([`joint_count`]) and resolves
//!   either the 6-joint [`Setup`] (unchanged: UR5, UR10e, any 6-joint file; every 6-joint
//!   result stays bit-identical because that path is not touched) or a [`RedundantSetup`]
//!   (7 joints): rig, base, start, goal, limits.
//! * **Cycle**: the 6-joint [`crate::cycle::Cycle`] (registry controllers) and the 7-joint
//!   [`RedundantCycle`] around [`vcc_core::control::redundant::RedundantLaw`]`<7>` (minimum
//!   norm + joint centring, saturation in the null space, docs/method.md §7.2) are two types
//!   over the same parts, generic over the joint count: the [`Supervisor`] (its observation is
//!   joint-count free: Waiting, Servoing, Holding, Fault with the `[safety]` thresholds,
//!   stale/invalid inputs, `max(cond J, cond J_X)` hysteresis, overruns, SIGUSR1 reset), the
//!   joint-state intake [`crate::cycle::JointIntake`]`<7>` (validation, the faults of
//!   [`JointStateChecks`]`<7>`: position limit, joint jump, overspeed, over-acceleration,
//!   over-torque against the effective limits; the command lease), the shaper
//!   [`crate::shaping::Shaper`]`<7>` (speed clamp, acceleration limit, the ramp to standstill
//!   at `limits.hold_deceleration`, a hold at rest), the wait reporter and the status counts.
//!   Fixed-size arrays only: no heap, no `dyn`, nothing allocated per cycle
//!   (`tests/no_alloc_rt.rs`).
//! * **Process**: `vcc rt` / `vcc-rt` dispatch on the set-up; both cycles run in the one
//!   process driver [`crate::app::run`] through [`crate::app::LoopCycle`] (static dispatch):
//!   absolute `clock_nanosleep` deadlines and the overrun policy, the status/log thread (every
//!   transition, wait reason, lease change and fault reset goes through its event queue:
//!   nothing is formatted in the loop thread), the `ControllerStatus` publisher
//!   ([`crate::status::StatusBuilder::build_redundant`]: `vcc monitor`, the demo's `Running`
//!   wait), the lease wait (exit 73), `loop.profile`, the no-work baseline and the same
//!   [`crate::app::Summary`]; the ports are the same [`crate::ports::CyclePorts`].
//! * **Limits** ([`Limits7`]): position, velocity and effort from the model; the configuration's
//!   `[limits]` arrays have 7 entries for a 7-joint arm (entry `j` limits joint `j + 1`, so
//!   joint 7 alone can be tightened) and only tighten the model's: an entry looser than the
//!   model's, or an array of 6 entries, is a configuration error naming the key (exit 64). A
//!   key left out is the model's limit (torque, position: the built-in defaults are the UR5's
//!   and are not applied to another arm) or the per-joint default (1 rad/s, 4 rad/s^2). The
//!   effective limits feed the law's saturation, the shaper and the joint-state checks
//!   (overspeed, over-acceleration, over-torque, position) alike.
//! * **Base** (`robot.base = "auto"`): the marker faces both cameras at the rig's workspace
//!   centre and the base is placed so that the arm is at [`Q_START_7`] there; `"explicit"` as
//!   for 6 joints. The goal is `[goal]` relative to the start pose (`robot.q_ref` is 6-joint and
//!   not used).
//!
//! What remains different: the feature intake (the 7-joint one keeps `cond(J_X)` of each
//! frame for the law's conditioning, the 6-joint one the corner pixels the classical law
//! needs), the command message (7 values), no Target service for 7 joints (it servos to the
//! configuration's goal) and no torque output. One `Cycle` over `[f64; MAX_JOINTS]` with an active count, or the
//! 7-joint law as a registry `Controller` variant, would remove the second cycle type; the
//! process code is already one.

use std::path::{Path, PathBuf};

use vcc_arm::ArmModelN;
use vcc_core::control::redundant::{RedundantConfig, RedundantLaw};
use vcc_core::control::{ChainOptions, MarkerMount, VisualReference};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::pose::Pose;
use vcc_core::robot::JointVec;
use vcc_core::robot::placement::{facing_pose, workspace_centre};
use vcc_core::so3::exp;
use vcc_core::vcc::{MarkerFeatures, VccModel};
use vcc_core::{Vec3, Vec6};
use vcc_ipc::Received;
use vcc_ipc::msgs::{
    CommandMode, ControllerStatus, JointCommand, JointState, MAX_JOINTS, StereoFeatures,
};
use vcc_ipc::validate::{JointStateRules, Validator};
use vcc_rig::{RigDocument, resolve_rig_document};

use crate::app::LoopCycle;
use crate::config::{BaseMode, Config, ConfigError, JointValues, LimitsConfig};
use crate::cycle::{
    Counters, JointIntake, JointStateChecks, WaitEvent, WaitReporter, profile_clock,
};
use crate::ports::{CycleEvents, CyclePorts, Phases};
use crate::safety::{Observation, SafetyLimits, State, Supervisor, Transition};
use crate::setup::{BaseSource, Setup};
use crate::shaping::{Command, Shaped, Shaper};
use crate::stats::LoopStats;
use crate::status::StatusBuilder;
use crate::target::TargetCounters;
use vcc_ipc::reject::RejectCause;

/// Joints of the redundant arm.
pub const JOINTS7: usize = 7;

/// The 7-joint arm's start configuration, rad: Franka's "ready" pose `(0, -pi/4, 0, -3 pi/4,
/// 0, pi/2, pi/4)`, every joint well inside the Panda's range (the simulator's
/// `vcc_sim::redundant_scenario::PANDA_Q_START`).
pub const Q_START_7: [f64; JOINTS7] = [
    0.0,
    -core::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * core::f64::consts::FRAC_PI_4,
    0.0,
    core::f64::consts::FRAC_PI_2,
    core::f64::consts::FRAC_PI_4,
];

fn setup_error(field: &'static str, error: impl std::fmt::Display) -> ConfigError {
    ConfigError::Setup {
        field,
        error: error.to_string(),
    }
}

/// `robot.model` as a path (against `config_dir` if it exists there), `None` for the built-in
/// UR5.
pub fn model_path(cfg: &Config, config_dir: &Path) -> Option<PathBuf> {
    let m = cfg.robot.model.as_ref()?;
    let p = Path::new(m);
    let cand = config_dir.join(p);
    let path = if p.is_absolute() || !cand.exists() {
        p.to_path_buf()
    } else {
        cand
    };
    Some(std::fs::canonicalize(&path).unwrap_or(path))
}

/// The number of movable joints of `robot.model` (6 for the built-in UR5). Errors: the model
/// cannot be read ([`ConfigError::Setup`] naming `robot.model`).
pub fn joint_count(cfg: &Config, config_dir: &Path) -> Result<usize, ConfigError> {
    let Some(path) = model_path(cfg, config_dir) else {
        return Ok(6);
    };
    match vcc_arm::ArmModel::load(&path, cfg.robot.tip.as_deref()) {
        Ok(_) => Ok(6),
        Err(vcc_arm::Error::JointCount { found, .. }) => Ok(found),
        Err(e) => Err(setup_error("robot.model", e)),
    }
}

/// A resolved configuration of either joint count.
#[derive(Debug, Clone)]
pub enum AnySetup {
    /// A 6-joint arm ([`crate::setup::resolve`]).
    Six(Box<Setup>),
    /// A 7-joint arm ([`resolve_redundant`]).
    Seven(Box<RedundantSetup>),
}

/// Resolves the configuration for the model's joint count: 6 ([`crate::setup::resolve`]) or 7
/// ([`resolve_redundant`]); another count is [`ConfigError::Setup`] naming `robot.model`.
pub fn resolve_any(cfg: &Config, config_dir: &Path) -> Result<AnySetup, ConfigError> {
    match joint_count(cfg, config_dir)? {
        6 => crate::setup::resolve(cfg, config_dir).map(|s| AnySetup::Six(Box::new(s))),
        7 => resolve_redundant(cfg, config_dir).map(|s| AnySetup::Seven(Box::new(s))),
        n => Err(setup_error(
            "robot.model",
            format!("{n} movable joints: vcc-rt takes arms of 6 or 7 joints"),
        )),
    }
}

impl AnySetup {
    /// The joint count (6 or 7).
    pub fn joints(&self) -> usize {
        match self {
            AnySetup::Six(_) => 6,
            AnySetup::Seven(_) => JOINTS7,
        }
    }

    /// What the simulators take from it.
    pub fn scene(&self) -> Scene {
        match self {
            AnySetup::Six(s) => Scene {
                rig: s.rig.clone(),
                base: s.base,
                mount: s.mount,
                marker: s.marker,
                aruco_id: s.aruco_id,
                start: s.start,
                summary: s.base_summary(),
            },
            AnySetup::Seven(s) => Scene {
                rig: s.rig.clone(),
                base: s.base,
                mount: s.mount,
                marker: s.marker,
                aruco_id: s.aruco_id,
                start: s.start,
                summary: s.base_summary(),
            },
        }
    }
}

/// What the simulators (`vcc sim-camera`) take from a set-up of either joint count.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The rig.
    pub rig: RigDocument,
    /// The base pose `T_0b` (frame 0).
    pub base: Pose,
    /// The marker on the flange.
    pub mount: MarkerMount,
    /// The flange marker's square.
    pub marker: SquareMarker,
    /// The flange marker's ArUco id.
    pub aruco_id: u32,
    /// The marker's start pose (frame 0).
    pub start: Pose,
    summary: String,
}

impl Scene {
    /// The set-up's one line on the base ([`Setup::base_summary`],
    /// [`RedundantSetup::base_summary`]).
    pub fn base_summary(&self) -> String {
        self.summary.clone()
    }
}

/// The effective joint limits of the 7-joint arm: the model's, tightened by `[limits]`. An
/// array given in the configuration has 7 entries (entry `j` limits joint `j + 1`; 6 entries are
/// an error, [`ConfigError::JointCount`]) and may only tighten the model's (a looser entry is
/// [`ConfigError::Invalid`] naming it, as for 6 joints). A key left out is the model's own limit
/// (`torque`, `position_min`, `position_max`: the built-in defaults are the UR5's and do not
/// apply to another arm) or the arm-independent default of every joint
/// ([`crate::config::LimitsConfig::DEFAULT_VELOCITY`], below the model's where that is lower,
/// and [`crate::config::LimitsConfig::DEFAULT_ACCELERATION`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits7 {
    /// Lower position limits, rad.
    pub q_min: [f64; JOINTS7],
    /// Upper position limits, rad.
    pub q_max: [f64; JOINTS7],
    /// Speed limits, rad/s.
    pub speed: [f64; JOINTS7],
    /// Effort (torque) limits, N m.
    pub effort: [f64; JOINTS7],
    /// Acceleration limits of the commanded velocity, rad/s^2 (`[limits] acceleration`).
    pub acceleration: [f64; JOINTS7],
    /// Deceleration of the ramp to standstill, rad/s^2 (`limits.hold_deceleration`).
    pub hold_deceleration: f64,
}

impl Limits7 {
    /// The limits of `arm` tightened by `cfg` (see the type). Errors:
    /// [`ConfigError::JointCount`] (an array of 6 entries), [`ConfigError::Invalid`] (an entry
    /// looser than the model's, or a position range left empty: `limits.position_max[j]`).
    pub fn of(cfg: &Config, arm: &vcc_core::robot::Chain<JOINTS7>) -> Result<Self, ConfigError> {
        let l = &cfg.limits;
        l.check_within_model(arm)?;
        let pos = arm.position_limits();
        let lim = arm.limits();
        // a given array (7 entries, within the model's) or the default for this arm
        let pick = |v: &JointValues, j: usize, default: f64| {
            if v.len() == JOINTS7 { v[j] } else { default }
        };
        let limits = Self {
            q_min: core::array::from_fn(|j| pick(&l.position_min, j, pos.min[j])),
            q_max: core::array::from_fn(|j| pick(&l.position_max, j, pos.max[j])),
            speed: core::array::from_fn(|j| {
                pick(
                    &l.velocity,
                    j,
                    lim.speed[j].min(LimitsConfig::DEFAULT_VELOCITY),
                )
            }),
            effort: core::array::from_fn(|j| pick(&l.torque, j, lim.torque[j])),
            acceleration: core::array::from_fn(|j| {
                pick(&l.acceleration, j, LimitsConfig::DEFAULT_ACCELERATION)
            }),
            hold_deceleration: l.hold_deceleration,
        };
        for j in 0..JOINTS7 {
            let (lo, hi) = (limits.q_min[j], limits.q_max[j]);
            if !(hi > lo) {
                return Err(ConfigError::Invalid {
                    field: format!("limits.position_max[{j}]"),
                    allowed: format!("in (the lower position limit {lo}, {}]", pos.max[j]),
                    got: format!("{hi:?}"),
                });
            }
        }
        Ok(limits)
    }

    /// The joint-state validation rules of these limits: positions within `[q_min, q_max]`,
    /// speeds up to 1.5 times the limit, torques up to twice the effort limit, 7 joints.
    pub fn joint_state_rules(&self) -> JointStateRules {
        JointStateRules::UR5
            .with_positions(self.q_min, self.q_max)
            .with_rates(self.speed.map(|v| 1.5 * v), self.effort.map(|t| 2.0 * t))
    }
}

/// A resolved 7-joint configuration: the rig, the base, the start, the goal and the limits.
#[derive(Debug, Clone)]
pub struct RedundantSetup {
    /// The rig as written into another configuration file (see [`Setup::rig_spec`]).
    pub rig_spec: String,
    /// The rig.
    pub rig: RigDocument,
    /// The base pose `T_0b` (frame 0).
    pub base: Pose,
    /// Where the base came from.
    pub source: BaseSource,
    /// The marker on the flange.
    pub mount: MarkerMount,
    /// The flange marker's square.
    pub marker: SquareMarker,
    /// The flange marker's ArUco id.
    pub aruco_id: u32,
    /// The start configuration, rad ([`Q_START_7`]).
    pub q_start: JointVec<JOINTS7>,
    /// The marker pose (frame 0) at [`RedundantSetup::q_start`] on this base.
    pub start: Pose,
    /// The arm model (`robot.model`).
    pub arm: ArmModelN<JOINTS7>,
    /// `robot.model` as an absolute path.
    pub arm_spec: String,
    /// The rig's VCC model (exact conditioning above `safety.cond_exit`).
    pub model: VccModel,
    /// The goal marker pose (frame 0): `[goal]` relative to the start pose.
    pub goal: Pose,
    /// The goal's visual reference.
    pub reference: VisualReference,
    /// The effective joint limits.
    pub limits: Limits7,
}

/// Resolves a configuration whose `robot.model` has 7 movable joints (see the module docs).
/// Errors: [`ConfigError::Setup`] naming `robot.model` (unreadable, not 7 joints), `rig`,
/// `robot.base_position`, `robot` (kinematics) or `goal` (not in view / not valid for the VCC
/// model).
pub fn resolve_redundant(cfg: &Config, config_dir: &Path) -> Result<RedundantSetup, ConfigError> {
    let path = model_path(cfg, config_dir).ok_or_else(|| {
        setup_error(
            "robot.model",
            "the built-in UR5 has 6 joints; a 7-joint arm needs a URDF or a DH table",
        )
    })?;
    // a URDF or a DH table in TOML (vcc_arm::ArmModelN::load, e.g. robots/panda-dh.toml)
    let arm = ArmModelN::<JOINTS7>::load(&path, cfg.robot.tip.as_deref())
        .map_err(|e| setup_error("robot.model", e))?;
    let spec = crate::setup::rig_spec(config_dir, &cfg.rig.0);
    let rig = resolve_rig_document(&spec).map_err(|e| setup_error("rig", e))?;
    let rs = rig.setup;
    let mount = cfg.marker.mount();
    let marker = cfg.marker.marker();
    let q_start = JointVec::<JOINTS7>::from(Q_START_7);
    let t_fo = Pose::new(mount.rot_fo, mount.r_fo).map_err(|e| setup_error("marker", e))?;
    let t_bo = arm
        .chain
        .flange(&q_start)
        .map_err(|e| setup_error("robot", e))?
        .compose(&t_fo);
    let (base, start, source) = match cfg.robot.base {
        BaseMode::Auto => {
            let centre = workspace_centre(&rig.name, &rs);
            let start = facing_pose(&rs, &centre).map_err(|e| setup_error("robot.base", e))?;
            let b = start.compose(&t_bo.inverse());
            let base = Pose::new(b.r, b.t).map_err(|e| setup_error("robot.base", e))?;
            let distance = (centre - 0.5 * (rs.rig.left.centre + rs.rig.right.centre)).norm();
            (
                base,
                start,
                BaseSource::Auto {
                    distance,
                    preferred: true,
                },
            )
        }
        BaseMode::Explicit => {
            let rv = Vec3::from(cfg.robot.base_rotvec_deg).map(f64::to_radians);
            let base = Pose::new(exp(&rv), Vec3::from(cfg.robot.base_position))
                .map_err(|e| setup_error("robot.base_position", e))?;
            (base, base.compose(&t_bo), BaseSource::Explicit)
        }
    };
    let model = VccModel::from_setup(&rs)
        .and_then(|m| m.with_cond_exact_above(cfg.safety.cond_exit))
        .map_err(|e| setup_error("rig", e))?;
    let dp = Vec3::from(cfg.goal.offset_m);
    let rot = Vec3::from(cfg.goal.rotvec_deg).map(f64::to_radians);
    let goal = Pose::new(start.r * exp(&rot), start.t + start.r * dp)
        .map_err(|e| setup_error("goal", e))?;
    let ysign = ChainOptions::default().ysign;
    let reference = StereoObservation::project(&rs.rig, &marker, &goal.t, &goal.r)
        .and_then(|obs| model.marker_features(&obs))
        .and_then(|f| model.check_marker(&f).map(|_| ()))
        .and_then(|()| {
            Ok(VisualReference {
                xs: model.features_from_point(&goal.t)?,
                r_s: crate::target::frame_of(&goal.r, ysign),
                dw: Vec6::zeros(),
                ddw: Vec6::zeros(),
            })
        })
        .map_err(|e| setup_error("goal", format!("not valid for the VCC model: {e}")))?;
    let limits = Limits7::of(cfg, &arm.chain)?;
    Ok(RedundantSetup {
        rig_spec: spec,
        rig,
        base,
        source,
        mount,
        marker,
        aruco_id: cfg.marker.aruco_id,
        q_start,
        start,
        arm,
        arm_spec: path.display().to_string(),
        model,
        goal,
        reference,
        limits,
    })
}

fn v3(v: &Vec3) -> String {
    format!("({:.4}, {:.4}, {:.4})", v.x, v.y, v.z)
}

impl RedundantSetup {
    /// One line on the base (as [`Setup::base_summary`]).
    pub fn base_summary(&self) -> String {
        let how = match self.source {
            BaseSource::Auto { distance, .. } => format!(
                "auto (7 joints at Q_START_7, marker facing the cameras at the rig's workspace \
                 centre, {distance:.2} m from the cameras)"
            ),
            BaseSource::Explicit => "explicit".to_owned(),
        };
        format!(
            "base {how} at {} m; marker start at {} m",
            v3(&self.base.t),
            v3(&self.start.t)
        )
    }

    /// The law's gains and limits: `controller.k_p`, joint centring `k_c = 1`, `k_lim = 10`,
    /// margins 0.05 rad, the effective speed limits.
    pub fn law_config(&self, cfg: &Config) -> RedundantConfig<JOINTS7> {
        let mut c = RedundantConfig::for_chain(&self.arm.chain);
        c.k_p = Vec6::from(cfg.controller.k_p);
        c.speed_limit = JointVec::<JOINTS7>::from(self.limits.speed);
        c
    }

    /// The redundant law of this set-up. Errors: the law's ([`RedundantLaw::new`]).
    pub fn law(&self, cfg: &Config) -> Result<RedundantLaw<JOINTS7>, vcc_core::Error> {
        RedundantLaw::new(
            self.model,
            self.arm.chain,
            self.base,
            self.mount,
            ChainOptions::default(),
            self.law_config(cfg),
        )
    }
}

/// The real-time cycle of the 7-joint arm: validated features and joint state in, the redundant
/// law's joint velocity (speed and acceleration limited) out, as a `vcc.JointCommand.v3` with
/// `joints = 7`. The state machine is the 6-joint loop's [`Supervisor`] (Waiting, Servoing,
/// Holding, Fault; `[safety]` thresholds): the law's command goes out only in Servoing (and
/// only while no other controller holds the robot's lease), every other state ramps to
/// standstill at `limits.hold_deceleration`. It runs in the same process driver as the 6-joint
/// [`crate::cycle::Cycle`] ([`crate::app::run`] through [`crate::app::LoopCycle`]).
/// Allocation-free: everything is fixed-size.
#[derive(Debug, Clone)]
pub struct RedundantCycle {
    law: RedundantLaw<JOINTS7>,
    model: VccModel,
    reference: VisualReference,
    features: Validator<StereoFeatures>,
    /// The joint-state intake (the 6-joint loop's, for 7 joints): validation, the limit
    /// checks, the newest state, the lease.
    joint: JointIntake<JOINTS7>,
    supervisor: Supervisor,
    held: Option<MarkerFeatures>,
    cond_jx: f64,
    conditioning: f64,
    since_features: u64,
    /// The speed and acceleration limits, the ramp to standstill (the 6-joint loop's).
    shaper: Shaper<JOINTS7>,
    cmd_seq: u64,
    session: u64,
    /// The wait reason reported last.
    wait_reported: WaitReporter,
    /// Time the phases (`loop.profile`).
    profile: bool,
    /// Validation and law durations of the last step, ns (profiling on).
    phases: [u64; 2],
    /// Age (now - capture) of the newest accepted features, ns, and the largest.
    feature_age_ns: [u64; 2],
    /// The last command message built (for the status).
    last_command: JointCommand,
    /// The counters (the 6-joint loop's: `controller_errors` counts law errors,
    /// `commands_clamped` commands a speed or acceleration limit changed).
    pub counters: Counters,
}

impl RedundantCycle {
    /// The cycle of `setup` with the configuration's period, `[safety]` thresholds and feature
    /// rules. Errors: the law's ([`RedundantLaw::new`]).
    pub fn new(cfg: &Config, setup: &RedundantSetup) -> Result<Self, vcc_core::Error> {
        Ok(Self {
            law: setup.law(cfg)?,
            model: setup.model,
            reference: setup.reference,
            features: Validator::new(cfg.feature_rules(&setup.rig.setup.rig)),
            joint: {
                let (sf, l) = (&cfg.safety, &setup.limits);
                let checks = JointStateChecks::new(
                    l.speed.map(|v| v * sf.overspeed_factor),
                    sf.joint_jump_margin,
                    l.acceleration.map(|a| a * sf.over_acceleration_factor),
                    l.effort.map(|t| t * sf.over_torque_factor),
                );
                JointIntake::new(l.joint_state_rules(), checks)
            },
            supervisor: Supervisor::new(SafetyLimits::from_config(cfg)),
            held: None,
            cond_jx: f64::INFINITY,
            conditioning: f64::NAN,
            since_features: u64::MAX,
            shaper: {
                let l = &setup.limits;
                let dt = cfg.period_ns() as f64 * 1e-9;
                Shaper::with_limits(l.speed, l.acceleration, l.effort, l.hold_deceleration, dt)
            },
            cmd_seq: 0,
            session: 0,
            wait_reported: WaitReporter::default(),
            profile: cfg.loop_.profile,
            phases: [0; 2],
            feature_age_ns: [0; 2],
            last_command: JointCommand::default(),
            counters: Counters::default(),
        })
    }

    /// The last commanded velocity, rad/s.
    pub fn command(&self) -> [f64; JOINTS7] {
        self.shaper.last_velocity()
    }

    /// The VCC features of the held frame (`None` before the first frame).
    pub fn held_features(&self) -> Option<&MarkerFeatures> {
        self.held.as_ref()
    }

    /// The visual reference (the configuration's goal).
    pub fn reference(&self) -> &VisualReference {
        &self.reference
    }

    /// The law (its diagnostics).
    pub fn law(&self) -> &RedundantLaw<JOINTS7> {
        &self.law
    }

    /// The wait reason if it changed since it was last reported (as
    /// [`crate::cycle::Cycle::wait_event`]).
    pub fn wait_event(&mut self) -> Option<WaitEvent> {
        let now = self.supervisor.wait_reason();
        self.wait_reported.event(now, self.conditioning)
    }

    /// Fills the cycle's part of a [`ControllerStatus`] (as
    /// [`crate::cycle::Cycle::fill_status`]).
    pub fn fill_status(&self, s: &mut ControllerStatus) {
        let c = &self.counters;
        s.state = self.supervisor.state().wire() as u32;
        s.faults = self.supervisor.fault_bits();
        c.fill_status(s);
        [s.feature_age_last_ns, s.feature_age_max_ns] = self.feature_age_ns;
        s.last_features_seq = self.features.last_seq().unwrap_or(0);
        s.last_joint_state_seq = self.joint.last_seq().unwrap_or(0);
    }

    /// The newest features: whether a new frame was accepted, and the rejection cause.
    fn intake_features(
        &mut self,
        r: Option<Received<StereoFeatures>>,
        now_ns: u64,
    ) -> (bool, Option<RejectCause>) {
        let Some(r) = r else { return (false, None) };
        let ok = self
            .features
            .accept(&r, now_ns)
            .and_then(|a| Ok((a, r.msg.to_observation()?)))
            .map_err(|e| RejectCause::of(&e))
            .and_then(|(a, obs)| {
                self.model
                    .marker_features(&obs)
                    .map(|f| (a, f))
                    .map_err(|_| RejectCause::Unusable)
            });
        match ok {
            Ok((a, f)) => {
                // J_X's conditioning changes with the frame only
                self.cond_jx = self
                    .law
                    .measure(&f, &self.reference)
                    .map_or(f64::INFINITY, |m| m.cond_jx);
                self.held = Some(f);
                self.since_features = 0;
                self.feature_age_ns = [a.age_ns, self.feature_age_ns[1].max(a.age_ns)];
                self.counters.features_accepted += 1;
                (true, None)
            }
            Err(cause) => {
                self.counters.features_rejected += 1;
                self.counters.feature_rejects.add(cause);
                (false, Some(cause))
            }
        }
    }

    /// The law's velocity at the held inputs (`None`: no inputs, or the law failed).
    fn evaluate(&mut self) -> Option<[f64; JOINTS7]> {
        let (Some(f), Some(j)) = (self.held, self.joint.last().copied()) else {
            self.conditioning = f64::NAN;
            return None;
        };
        let q = JointVec::<JOINTS7>::from_fn(|i, _| j.q[i]);
        match self.law.step(&f, &q, &self.reference) {
            Ok(v) => {
                self.conditioning = self.law.diagnostics().cond_j.max(self.cond_jx);
                Some(core::array::from_fn(|i| v[i]))
            }
            Err(_) => {
                self.counters.controller_errors += 1;
                self.conditioning = f64::INFINITY;
                None
            }
        }
    }

    /// One cycle at `now_ns` with the newest samples (`None` = nothing new) and the current run
    /// of consecutive overruns: the command and the state transition, if any.
    pub fn step(
        &mut self,
        now_ns: u64,
        features: Option<Received<StereoFeatures>>,
        joint: Option<Received<JointState>>,
        consecutive_overruns: u32,
    ) -> (JointCommand, Option<Transition>) {
        self.counters.cycles += 1;
        self.since_features = self.since_features.saturating_add(1);
        self.joint.tick();
        let t0 = profile_clock(self.profile);
        let (features_new, features_rejected) = self.intake_features(features, now_ns);
        let (joint_rejected, joint_fault) =
            self.joint
                .take(joint, now_ns, self.session, &mut self.counters);
        let t1 = profile_clock(self.profile);
        let want = self.evaluate();
        if self.profile {
            let t2 = vcc_ipc::clock::monotonic_ns();
            self.phases = [t1.saturating_sub(t0), t2.saturating_sub(t1)];
        }
        // never passed on: a non-finite velocity latches the fault (the law checks it already)
        let non_finite = want.is_some_and(|v| !v.iter().all(|x| x.is_finite()));
        if non_finite {
            self.counters.non_finite += 1;
        }
        // another controller holds the robot: the law's request is not sent
        let want = want.filter(|_| !non_finite && !self.joint.lease_foreign_now());
        let obs = Observation {
            features_new,
            features_rejected,
            cycles_since_features: self.since_features,
            joint_rejected,
            cycles_since_joint: self.joint.since(),
            conditioning: (!self.conditioning.is_nan()).then_some(self.conditioning),
            consecutive_overruns,
            joint_fault,
            non_finite_output: non_finite,
        };
        let transition = self.supervisor.step(&obs);
        let command = match (self.supervisor.state(), want) {
            (State::Servoing, Some(v)) => {
                self.counters.servo_cycles += 1;
                let shaped = self.shaper.shape(&Command::Velocity(v));
                if matches!(shaped, Shaped::Ok { clamped: true, .. }) {
                    self.counters.commands_clamped += 1;
                }
                shaped.command()
            }
            _ => self.shaper.ramp_down(),
        };
        (self.message(now_ns, &command), transition)
    }

    /// The next command of the ramp to standstill (shutdown) and whether it is at rest.
    pub fn ramp_command(&mut self, now_ns: u64) -> (JointCommand, bool) {
        let c = self.shaper.ramp_down();
        let at_rest = self.shaper.at_rest();
        (self.message(now_ns, &c), at_rest)
    }

    /// A hold command.
    pub fn hold_command(&mut self, now_ns: u64) -> JointCommand {
        self.message(now_ns, &Command::Hold)
    }

    fn message(&mut self, now_ns: u64, c: &Command<JOINTS7>) -> JointCommand {
        self.cmd_seq += 1;
        let mut values = [0.0; MAX_JOINTS];
        let mode = match c {
            Command::Velocity(v) => {
                values[..JOINTS7].copy_from_slice(v);
                CommandMode::Velocity
            }
            Command::Torque(t) => {
                values[..JOINTS7].copy_from_slice(t);
                CommandMode::Torque
            }
            Command::Hold => CommandMode::Hold,
        };
        self.last_command = JointCommand {
            t_ns: now_ns,
            seq: self.cmd_seq,
            session: self.session,
            cycle: self.counters.cycles,
            state_seq: self.joint.last().map_or(0, |j| j.seq),
            mode: mode as u32,
            joints: JOINTS7 as u32,
            values,
        };
        self.last_command
    }
}

impl LoopCycle for RedundantCycle {
    fn controller_name(&self, _cfg: &Config) -> &'static str {
        "redundant kinematic (7 joints)"
    }
    fn set_session(&mut self, session: u64) {
        self.session = session;
    }
    fn session(&self) -> u64 {
        self.session
    }
    fn counters(&self) -> &Counters {
        &self.counters
    }
    fn counters_mut(&mut self) -> &mut Counters {
        &mut self.counters
    }
    fn last_command(&self) -> &JointCommand {
        &self.last_command
    }
    fn last_joint(&self) -> Option<&JointState> {
        self.joint.last()
    }
    fn cycles_since_joint(&self) -> u64 {
        self.joint.since()
    }
    fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }
    /// Clears a latched fault (SIGUSR1, as the 6-joint loop); the joint-state checks start
    /// afresh.
    fn reset_fault(&mut self) -> Option<Transition> {
        let t = self.supervisor.reset_fault();
        if t.is_some() {
            self.joint.reset_checks();
        }
        t
    }
    fn cycles_since_features(&self) -> u64 {
        self.since_features
    }
    fn conditioning(&self) -> f64 {
        self.conditioning
    }
    /// Poll (no Target service: the 7-joint arm servos to the configuration's goal), step,
    /// publish, with the phases as the 6-joint [`CyclePorts::run_cycle`] times them.
    fn run_cycle(
        &mut self,
        ports: &CyclePorts,
        now_ns: u64,
        consecutive_overruns: u32,
        _target_every: u64,
    ) -> CycleEvents {
        let p = ports.poll_some(&mut self.counters, false);
        let t_recv = profile_clock(self.profile);
        let (cmd, transition) = self.step(now_ns, p.features, p.joint, consecutive_overruns);
        let t_step = profile_clock(self.profile);
        ports.publish(&cmd, &mut self.counters);
        let t_pub = profile_clock(self.profile);
        let phases = self
            .profile
            .then(|| Phases::of([now_ns, t_recv, t_step, t_pub], self.phases));
        CycleEvents {
            transition,
            target: None,
            wait: self.wait_event(),
            phases,
        }
    }
    fn lease_change(&mut self) -> Option<u64> {
        self.joint.lease_change()
    }
    /// As [`crate::cycle::Cycle::lease_foreign`]: the cycle does not servo meanwhile.
    fn lease_foreign(&self, now_ns: u64) -> Option<(u64, u64)> {
        self.joint.lease_foreign(now_ns)
    }
    fn build_status(
        &self,
        builder: &mut StatusBuilder,
        stats: &LoopStats,
        now_ns: u64,
    ) -> ControllerStatus {
        builder.build_redundant(self, stats, now_ns)
    }
    fn begin_ramp(&mut self) {}
    fn ramp_step(&mut self, ports: &CyclePorts) -> bool {
        // the joint states keep the validator's stream and the lease current
        let joint = ports.poll_some(&mut self.counters, false).joint;
        let now_ns = vcc_ipc::clock::monotonic_ns();
        self.joint.tick();
        let _ = self
            .joint
            .take(joint, now_ns, self.session, &mut self.counters);
        let (cmd, at_rest) = self.ramp_command(now_ns);
        ports.publish(&cmd, &mut self.counters);
        at_rest
    }
    fn hold_command(&mut self, now_ns: u64) -> JointCommand {
        RedundantCycle::hold_command(self, now_ns)
    }
    fn target_counters(&self) -> TargetCounters {
        TargetCounters::default()
    }
    fn stream_stats(
        &self,
    ) -> (
        vcc_ipc::validate::ValidatorStats,
        vcc_ipc::validate::ValidatorStats,
    ) {
        (self.features.stats(), self.joint.stats())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::safety::Reason;
    use vcc_ipc::ports::PublisherId;

    const PANDA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../robots/panda.urdf");

    fn cfg() -> Config {
        let mut c = Config::from_toml("rig = \"o\"\n").unwrap();
        c.robot.model = Some(PANDA.to_owned());
        c
    }

    fn features(s: &RedundantSetup, pose: &Pose, seq: u64, t_ns: u64) -> Received<StereoFeatures> {
        let obs =
            StereoObservation::project(&s.rig.setup.rig, &s.marker, &pose.t, &pose.r).unwrap();
        let mut msg = StereoFeatures {
            t_capture_ns: t_ns,
            t_publish_ns: t_ns,
            seq,
            frame_id: seq,
            ..StereoFeatures::default()
        };
        msg.set_observation(&obs);
        Received {
            msg,
            origin: PublisherId(1),
        }
    }

    fn joint(q: &[f64; JOINTS7], seq: u64, t_ns: u64) -> Received<JointState> {
        let mut msg = JointState {
            t_ns,
            seq,
            joints: JOINTS7 as u32,
            ..JointState::default()
        };
        msg.q[..JOINTS7].copy_from_slice(q);
        Received {
            msg,
            origin: PublisherId(2),
        }
    }

    #[test]
    fn the_panda_has_seven_joints_and_the_default_arm_six() {
        let c = cfg();
        assert_eq!(joint_count(&c, Path::new(".")).unwrap(), 7);
        let ur5 = Config::from_toml("rig = \"o\"\n").unwrap();
        assert_eq!(joint_count(&ur5, Path::new(".")).unwrap(), 6);
        assert!(matches!(
            resolve_any(&c, Path::new(".")).unwrap(),
            AnySetup::Seven(_)
        ));
        assert!(matches!(
            resolve_any(&ur5, Path::new(".")).unwrap(),
            AnySetup::Six(_)
        ));
    }

    #[test]
    fn auto_base_puts_the_marker_facing_the_cameras_at_the_workspace_centre() {
        let s = resolve_redundant(&cfg(), Path::new(".")).unwrap();
        let rig = vcc_core::rigs::builtin("o").unwrap();
        let want = facing_pose(&rig, &Vec3::zeros()).unwrap();
        let t_fo = Pose::new(s.mount.rot_fo, s.mount.r_fo).unwrap();
        let at_start = s
            .base
            .compose(&s.arm.chain.flange(&s.q_start).unwrap())
            .compose(&t_fo);
        assert!((at_start.t - want.t).norm() < 1e-12, "{:?}", at_start.t);
        assert!((at_start.r - want.r).norm() < 1e-12);
        assert_eq!(s.start, want);
        // the goal: 8 cm and 25 deg from the start (configs' defaults), in view
        assert!((s.goal.t - s.start.t).norm() > 0.01);
        assert!(s.reference.xs.iter().all(|x| x.is_finite()));
    }

    /// The Panda configuration with `limits` as the `[limits]` table's text.
    fn cfg_limits(limits: &str) -> Result<Config, ConfigError> {
        let mut c = Config::from_toml(&format!("rig = \"o\"\n[limits]\n{limits}"))?;
        c.robot.model = Some(PANDA.to_owned());
        Ok(c)
    }

    #[test]
    fn limits_are_the_models_tightened_by_the_configuration() {
        let s = resolve_redundant(&cfg(), Path::new(".")).unwrap();
        let arm = &s.arm.chain;
        let (lim, pos) = (arm.limits(), arm.position_limits());
        for j in 0..JOINTS7 {
            // no [limits] arrays: the model's position and effort limits (the UR5 defaults,
            // +-2 pi and 150/28 N m, are not applied to the Panda), 1 rad/s and 4 rad/s^2
            assert_eq!(s.limits.q_min[j], pos.min[j]);
            assert_eq!(s.limits.q_max[j], pos.max[j]);
            assert_eq!(s.limits.effort[j], lim.torque[j]);
            assert_eq!(s.limits.speed[j], lim.speed[j].min(1.0));
            assert_eq!(s.limits.acceleration[j], 4.0);
        }
        // joint 4 keeps its 87 N m (the UR5 default's 4th entry, 28 N m, is a wrist's)
        assert_eq!(s.limits.effort[3], 87.0);
        // the shipped demo configuration (`vcc demo --robot robots/panda.urdf`) leaves the
        // arrays out: the same limits
        let mut demo = Config::from_toml(include_str!("../../configs/rt-demo.toml")).unwrap();
        demo.robot.model = Some(PANDA.to_owned());
        assert_eq!(Limits7::of(&demo, arm).unwrap(), s.limits);
        // 7 entries: entry j limits joint j + 1, joint 7 alone
        let c = cfg_limits(
            "velocity = [2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 0.3]
             acceleration = [5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 1.5]
             torque = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 5.0]
             position_min = [-2.0, -1.7, -2.8, -3.0, -2.8, 0.0, -1.0]
             position_max = [2.0, 1.7, 2.8, -0.1, 2.8, 3.7, 1.5]
",
        )
        .unwrap();
        let t = Limits7::of(&c, arm).unwrap();
        assert_eq!(t.speed, [2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 0.3]);
        assert_eq!(t.acceleration, [5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 1.5]);
        assert_eq!(t.effort, [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 5.0]);
        assert_eq!(t.q_min, [-2.0, -1.7, -2.8, -3.0, -2.8, 0.0, -1.0]);
        assert_eq!(t.q_max, [2.0, 1.7, 2.8, -0.1, 2.8, 3.7, 1.5]);
        let r = t.joint_state_rules();
        assert_eq!((r.joints, r.q_min[6], r.q_max[6]), (7, -1.0, 1.5));
        assert!((r.qdot_max[6] - 1.5 * 0.3).abs() < 1e-15);
        // one key given, the others the defaults for the Panda
        let c = cfg_limits("velocity = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.3]\n").unwrap();
        let t = Limits7::of(&c, arm).unwrap();
        assert_eq!(t.speed, [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.3]);
        assert_eq!(t.effort, s.limits.effort);
        assert_eq!((t.q_min, t.q_max), (s.limits.q_min, s.limits.q_max));
    }

    #[test]
    fn a_looser_entry_never_loosens_the_models_limit() {
        let arm = resolve_redundant(&cfg(), Path::new(".")).unwrap().arm.chain;
        for (limits, field) in [
            // joint 7's 2.61 rad/s, joint 4's 87 N m, joint 7's -2.8973 rad, joint 6's 3.7525 rad
            (
                "velocity = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2.7]\n",
                "limits.velocity[6]",
            ),
            (
                "torque = [87.0, 87.0, 87.0, 90.0, 12.0, 12.0, 12.0]\n",
                "limits.torque[3]",
            ),
            (
                "position_min = [-2.0, -1.0, -2.0, -3.0, -2.0, 0.0, -2.9]\n",
                "limits.position_min[6]",
            ),
            (
                "position_max = [2.0, 1.0, 2.0, -0.1, 2.0, 3.8, 2.0]\n",
                "limits.position_max[5]",
            ),
        ] {
            let c = cfg_limits(limits).unwrap();
            let e = Limits7::of(&c, &arm).unwrap_err();
            assert!(
                matches!(&e, ConfigError::Invalid { field: f, .. } if f == field),
                "{limits}: {e}"
            );
            // and the set-up (vcc-rt --check: exit 64) refuses it
            let e = resolve_redundant(&c, Path::new("."))
                .unwrap_err()
                .to_string();
            assert!(e.starts_with(field), "{e}");
        }
        // a tighter range whose upper bound falls below the model's lower one is empty
        let c = cfg_limits("position_max = [2.0, 1.0, 2.0, -0.1, 2.0, -0.5, 2.0]\n").unwrap();
        let e = Limits7::of(&c, &arm).unwrap_err().to_string();
        assert!(e.starts_with("limits.position_max[5]"), "{e}");
    }

    #[test]
    fn a_limits_array_must_have_one_entry_per_joint() {
        // 6 entries on the 7-joint Panda: an error naming the key and both counts
        let c = cfg_limits("torque = [80.0, 80.0, 80.0, 80.0, 10.0, 10.0]\n").unwrap();
        let e = resolve_redundant(&c, Path::new(".")).unwrap_err();
        assert_eq!(
            e,
            ConfigError::JointCount {
                field: "limits.torque",
                entries: 6,
                joints: 7
            }
        );
        let text = e.to_string();
        assert!(
            text.starts_with("limits.torque: 6 entries, but the arm (robot.model) has 7 joints"),
            "{text}"
        );
        assert!(resolve_any(&c, Path::new(".")).is_err());
        // 7 entries on the 6-joint UR5 (built-in and from its URDF)
        let mut c = Config::from_toml(
            "rig = \"o\"\n[limits]\nvelocity = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n",
        )
        .unwrap();
        let e = crate::setup::resolve(&c, Path::new(".")).unwrap_err();
        assert_eq!(
            e,
            ConfigError::JointCount {
                field: "limits.velocity",
                entries: 7,
                joints: 6
            }
        );
        c.robot.model = Some(concat!(env!("CARGO_MANIFEST_DIR"), "/../robots/ur5.urdf").to_owned());
        let e = resolve_any(&c, Path::new(".")).unwrap_err().to_string();
        assert!(
            e.starts_with("limits.velocity: 7 entries, but the arm (robot.model) has 6 joints"),
            "{e}"
        );
        // 5 or 8 entries: a parse error naming the key
        for n in [5, 8] {
            let list = vec!["1.0"; n].join(", ");
            let e = Config::from_toml(&format!("[limits]\nacceleration = [{list}]\n"))
                .unwrap_err()
                .to_string();
            assert!(
                e.starts_with(&format!(
                    "limits.acceleration: invalid length {n}, expected an array of 6 or 7 entries"
                )),
                "{e}"
            );
        }
    }

    /// Runs the Panda's cycle from the start pose to Servoing (100 cycles of 1 ms), then `cycles`
    /// more with the start features every 33 cycles; returns the cycle, the largest joint-7
    /// command while servoing and the time of the next cycle.
    fn servo_from_start(c: &Config, cycles: u64) -> (RedundantCycle, f64, u64) {
        let s = resolve_redundant(c, Path::new(".")).unwrap();
        let mut cy = RedundantCycle::new(c, &s).unwrap();
        let t0 = vcc_ipc::clock::monotonic_ns();
        let ms = 1_000_000;
        let mut v7: f64 = 0.0;
        for k in 0..100 + cycles {
            let t = t0 + k * ms;
            let f = (k % 33 == 0).then(|| features(&s, &s.goal, k + 1, t));
            let (cmd, _) = cy.step(t, f, Some(joint(&Q_START_7, k + 1, t)), 0);
            if cy.state() == State::Servoing {
                v7 = v7.max(cmd.values[6].abs());
            }
        }
        assert_eq!(cy.state(), State::Servoing);
        (cy, v7, t0 + (100 + cycles) * ms)
    }

    #[test]
    fn a_tighter_joint_7_speed_limit_reaches_the_shaper_and_the_joint_state_checks() {
        let tight = cfg_limits("velocity = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.01]\n").unwrap();
        // the law asks joint 7 for more than 0.01 rad/s with the defaults (1 rad/s) ...
        let (_, v7_default, _) = servo_from_start(&cfg(), 200);
        assert!(v7_default > 0.02, "{v7_default}");
        // ... and the tightened limit holds it to 0.01 rad/s
        let (_, v7_tight, _) = servo_from_start(&tight, 200);
        assert!(v7_tight <= 0.01 + 1e-12, "{v7_tight}");
        assert!(v7_tight > 0.009, "{v7_tight}");
        // a measured joint-7 speed of 0.016 rad/s is over 1.5 x 0.01 (the tightened limit's
        // overspeed threshold): a fault; under the model's 2.61 rad/s (and the default 1 rad/s)
        // it is not
        let speeding = |c: &Config, qdot7: f64| {
            let (mut cy, _, t) = servo_from_start(c, 10);
            let mut js = joint(&Q_START_7, 1000, t);
            js.msg.qdot[6] = qdot7;
            let (_, tr) = cy.step(t, None, Some(js), 0);
            (tr.map(|t| (t.to, t.reason)), cy.state())
        };
        assert_eq!(
            speeding(&tight, 0.016),
            (Some((State::Fault, Reason::LimitViolated)), State::Fault)
        );
        assert_eq!(speeding(&tight, 0.014), (None, State::Servoing));
        assert_eq!(speeding(&cfg(), 0.016), (None, State::Servoing));
    }

    #[test]
    fn the_cycle_waits_servos_within_the_limits_and_latches_a_position_fault() {
        let c = cfg();
        let s = resolve_redundant(&c, Path::new(".")).unwrap();
        let mut cy = RedundantCycle::new(&c, &s).unwrap();
        let t0 = vcc_ipc::clock::monotonic_ns();
        let ms = 1_000_000;
        let (cmd, _) = cy.step(t0, None, None, 0);
        assert_eq!(cmd.joints, 7);
        // at standstill outside Servoing: a hold, as the 6-joint loop's shaper sends
        assert_eq!(cmd.mode, CommandMode::Hold as u32);
        assert!(cmd.values.iter().all(|v| *v == 0.0));
        assert_eq!(cy.state(), State::Waiting);
        let q = Q_START_7;
        let (cmd, _) = cy.step(t0 + ms, None, Some(joint(&q, 1, t0 + ms)), 0);
        assert!(cmd.values.iter().all(|v| *v == 0.0));
        assert_eq!(cy.state(), State::Waiting);
        // features of the start pose every 33 cycles (30 Hz): Servoing, the law moves towards
        // the goal within the speed and acceleration limits
        let mut last = [0.0; JOINTS7];
        let mut servoing_from = None;
        for k in 2..300u64 {
            let t = t0 + k * ms;
            let f = (k % 33 == 2).then(|| features(&s, &s.start, k, t));
            let (cmd, tr) = cy.step(t, f, Some(joint(&q, k, t)), 0);
            if let Some(tr) = tr {
                assert_eq!(
                    (tr.from, tr.to),
                    (State::Waiting, State::Servoing),
                    "{tr:?}"
                );
                assert_eq!(tr.reason, Reason::InputsReady);
                servoing_from.get_or_insert(k);
            }
            for (j, v) in cmd.values[..JOINTS7].iter().enumerate() {
                assert!(v.abs() <= s.limits.speed[j]);
                assert!((v - last[j]).abs() <= s.limits.acceleration[j] * 1e-3 + 1e-15);
            }
            assert_eq!(cmd.values[7..], [0.0; MAX_JOINTS - JOINTS7][..]);
            last = core::array::from_fn(|j| cmd.values[j]);
        }
        assert_eq!(cy.state(), State::Servoing);
        assert!(servoing_from.is_some_and(|k| k < 10), "{servoing_from:?}");
        assert!(last.iter().any(|v| v.abs() > 1e-3), "{last:?}");
        assert!(cy.conditioning().is_finite() && cy.conditioning() >= 1.0);
        // a joint state beyond a position limit latches the fault: the ramp to standstill
        let mut bad = q;
        bad[3] = s.limits.q_max[3] + 0.1;
        let t = t0 + 300 * ms;
        let (_, tr) = cy.step(t, None, Some(joint(&bad, 300, t)), 0);
        assert_eq!(
            tr.map(|t| (t.to, t.reason)),
            Some((State::Fault, Reason::PositionLimit))
        );
        for k in 301..3000u64 {
            let t = t0 + k * ms;
            let f = (k % 33 == 2).then(|| features(&s, &s.start, k, t));
            cy.step(t, f, Some(joint(&q, k, t)), 0);
        }
        assert_eq!(cy.state(), State::Fault);
        assert_eq!(cy.supervisor().fault(), Some(Reason::PositionLimit));
        assert!(cy.command().iter().all(|v| *v == 0.0));
        // the reset (SIGUSR1) leaves the fault
        assert!(cy.reset_fault().is_some());
        assert_ne!(cy.state(), State::Fault);
    }

    #[test]
    fn a_joint_jump_of_the_seventh_joint_latches_a_fault() {
        let c = cfg();
        let s = resolve_redundant(&c, Path::new(".")).unwrap();
        let mut cy = RedundantCycle::new(&c, &s).unwrap();
        let t0 = vcc_ipc::clock::monotonic_ns();
        let ms = 1_000_000;
        let mut q = Q_START_7;
        for k in 0..100u64 {
            let t = t0 + k * ms;
            let f = (k % 33 == 0).then(|| features(&s, &s.start, k + 1, t));
            cy.step(t, f, Some(joint(&q, k + 1, t)), 0);
        }
        assert_eq!(cy.state(), State::Servoing);
        // joint 7 (index 6, beyond a 6-joint check) moves 0.1 rad in 1 ms
        q[6] += 0.1;
        let t = t0 + 100 * ms;
        let (_, tr) = cy.step(t, None, Some(joint(&q, 101, t)), 0);
        assert_eq!(
            tr.map(|t| (t.to, t.reason)),
            Some((State::Fault, Reason::JointJump))
        );
    }

    #[test]
    fn a_robot_held_by_another_session_is_not_servoed_and_the_wait_is_timed() {
        let c = cfg();
        let s = resolve_redundant(&c, Path::new(".")).unwrap();
        let mut cy = RedundantCycle::new(&c, &s).unwrap();
        cy.set_session(0x1111);
        let t0 = vcc_ipc::clock::monotonic_ns();
        let ms = 1_000_000;
        let q = Q_START_7;
        let held = |k: u64, holder: u64| {
            let mut j = joint(&q, k, t0 + k * ms);
            j.msg.lease_session = holder;
            j
        };
        for k in 0..200u64 {
            let t = t0 + k * ms;
            let f = (k % 33 == 0).then(|| features(&s, &s.start, k + 1, t));
            let (cmd, _) = cy.step(t, f, Some(held(k + 1, 0x2222)), 0);
            assert!(cmd.values.iter().all(|v| *v == 0.0), "cycle {k}: {cmd:?}");
        }
        assert_eq!(cy.counters.servo_cycles, 0);
        let (holder, waited) = cy.lease_foreign(t0 + 200 * ms).unwrap();
        assert_eq!(holder, 0x2222);
        // named since the first state (at t0)
        assert_eq!(waited, 200 * ms);
        assert_eq!(cy.lease_change(), Some(0x2222));
        assert_eq!(cy.lease_change(), None);
        // the lease is ours: the law's command goes out
        for k in 200..300u64 {
            let t = t0 + k * ms;
            let f = (k % 33 == 0).then(|| features(&s, &s.start, k + 1, t));
            cy.step(t, f, Some(held(k + 1, 0x1111)), 0);
        }
        assert!(cy.lease_foreign(t0 + 300 * ms).is_none());
        assert!(cy.counters.servo_cycles > 50, "{:?}", cy.counters);
        assert!(cy.command().iter().any(|v| v.abs() > 1e-4));
    }
}
