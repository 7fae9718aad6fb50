//! One control cycle over pre-allocated state, and the ports it talks through.
//!
//! [`Cycle::step`] is the whole cycle without I/O: intake of the newest joint state and
//! features (validated by vcc-ipc; a rejected sample is counted and never used), the control
//! law (kinematic or sliding-mode), the safety state machine ([`crate::safety`]), command
//! shaping ([`crate::shaping`]) and the [`JointCommand`] to publish; [`Cycle::intake_target`]
//! takes a new servo target ([`crate::target`]). [`CyclePorts`] takes the newest samples without
//! blocking (newest sample wins, older ones are counted as skipped) and
//! publishes the command. [`LoopStats`] records wake-up lateness and compute time into
//! pre-sized histograms.
//!
//! Nothing here allocates, locks, formats or does I/O after construction
//! (`tests/no_alloc_rt.rs` runs 10,000 cycles with the iceoryx2 calls under `assert_no_alloc`).

use hdrhistogram::Histogram;
use vcc_core::control::{
    JointVelocityPi, KinematicLaw, OutputMode, SmcConfig, SmcController, SmcInputs, VisualChain,
    VisualReference,
};
use vcc_core::pose::Pose;
use vcc_core::so3::exp;
use vcc_core::vcc::MarkerFeatures;
use vcc_core::{Vec3, Vec6};
use vcc_ipc::msgs::{
    CommandMode, ControllerStatus, FaultReasons, JointCommand, JointState, StereoFeatures, Target,
};
use vcc_ipc::reject::{RejectCause, RejectCounts};
use vcc_ipc::validate::{FeatureRules, JointStateRules, Validator};
use vcc_ipc::{Publisher, Received, Subscriber};

use crate::config::{Config, ControllerKind, JOINTS, TorqueHold};
use crate::safety::{Observation, SafetyLimits, State, Supervisor, Transition};
use crate::shaping::{Command, Shaped, Shaper};
use crate::target::{TargetIntake, reference_of_pose};

/// The control law.
#[derive(Debug, Clone)]
pub enum Controller {
    /// The kinematic law (velocity output).
    Kinematic(Box<KinematicLaw>),
    /// The sliding-mode controller (torque or velocity output).
    Smc(Box<SmcController>),
}

impl Controller {
    /// Builds the configured controller on `chain`. `smc_base` gives the SMC gains not in the
    /// file (the binary passes the simulator's tuned gains); `k_p`, `kappa`, adaptation, output
    /// and the limits come from the configuration.
    pub fn build(
        cfg: &Config,
        chain: VisualChain,
        smc_base: SmcConfig,
    ) -> Result<Self, vcc_core::Error> {
        let k_p = Vec6::from(cfg.controller.k_p);
        let speed = Vec6::from(cfg.limits.velocity);
        match cfg.controller.kind {
            ControllerKind::Kinematic => Ok(Self::Kinematic(Box::new(KinematicLaw::new(
                chain, k_p, speed,
            )?))),
            ControllerKind::Smc | ControllerKind::SmcVelocity => {
                let mut c = smc_base;
                c.k_p = k_p;
                if let Some(k) = cfg.controller.kappa {
                    c.kappa = k;
                }
                c.adaptation = cfg.controller.adaptation;
                c.output = if cfg.controller.kind == ControllerKind::Smc {
                    OutputMode::Torque
                } else {
                    OutputMode::Velocity
                };
                c.torque_limit = Vec6::from(cfg.limits.torque);
                c.speed_limit = speed;
                let theta0 = chain.chain().theta_friction();
                Ok(Self::Smc(Box::new(SmcController::new(chain, c, theta0)?)))
            }
        }
    }

    fn chain(&self) -> &VisualChain {
        match self {
            Self::Kinematic(k) => k.chain(),
            Self::Smc(s) => s.chain(),
        }
    }
}

/// The goal marker pose of the configuration (relative to the marker pose at `robot.q_ref`, in
/// its axes) and the static visual reference of that pose, with the controller's model.
pub fn goal(cfg: &Config, chain: &VisualChain) -> Result<(Pose, VisualReference), vcc_core::Error> {
    let pose = goal_pose(cfg, chain)?;
    let reference = reference_of_pose(chain, &pose)?;
    Ok((pose, reference))
}

/// The goal marker pose of the configuration (frame 0): `p = p_ref + R_ref offset_m`,
/// `R = R_ref exp(rotvec)` with `(p_ref, R_ref)` the marker pose at `robot.q_ref`.
pub fn goal_pose(cfg: &Config, chain: &VisualChain) -> Result<Pose, vcc_core::Error> {
    let start = chain.marker_pose(&Vec6::from(cfg.robot.q_ref))?;
    let dp = Vec3::from(cfg.goal.offset_m);
    let rot = Vec3::from(cfg.goal.rotvec_deg).map(f64::to_radians);
    Pose::new(start.r * exp(&rot), start.t + start.r * dp)
}

/// Counters of the cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Cycles run.
    pub cycles: u64,
    /// Feature samples accepted.
    pub features_accepted: u64,
    /// Feature samples rejected (validation, or unusable corners).
    pub features_rejected: u64,
    /// The feature rejections by cause (sum = `features_rejected`).
    pub feature_rejects: RejectCounts,
    /// Older feature samples skipped because a newer one was there.
    pub features_skipped: u64,
    /// Joint states accepted.
    pub joints_accepted: u64,
    /// Joint states rejected.
    pub joints_rejected: u64,
    /// The joint-state rejections by cause (sum = `joints_rejected`).
    pub joint_rejects: RejectCounts,
    /// Older joint states skipped.
    pub joints_skipped: u64,
    /// Control-law errors (singular, behind camera, ...).
    pub controller_errors: u64,
    /// Commands changed by a limit.
    pub commands_clamped: u64,
    /// Non-finite requested commands (replaced by a ramp).
    pub non_finite: u64,
    /// Commands published.
    pub commands_sent: u64,
    /// Commands that failed to publish.
    pub commands_failed: u64,
    /// Receive errors.
    pub receive_errors: u64,
}

/// What one cycle produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput {
    /// The command to publish.
    pub command: JointCommand,
    /// The state transition, if any.
    pub transition: Option<Transition>,
}

/// What became of a received [`Target`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TargetEvent {
    /// Its `seq`.
    pub seq: u64,
    /// Its `kind` wire value.
    pub kind: u32,
    /// `Ok`: the reference from now on; `Err`: rejected, why.
    pub outcome: Result<(), RejectCause>,
}

/// What [`CyclePorts::run_cycle`] has for the log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleEvents {
    /// The state transition, if any.
    pub transition: Option<Transition>,
    /// The target received this cycle, if any.
    pub target: Option<TargetEvent>,
}

/// The pre-allocated state of the cycle.
#[derive(Debug, Clone)]
pub struct Cycle {
    ctrl: Controller,
    reference: VisualReference,
    targets: TargetIntake,
    features: Validator<StereoFeatures>,
    joints: Validator<JointState>,
    held: Option<MarkerFeatures>,
    held_seq: u64,
    last_joint: Option<JointState>,
    since_features: u64,
    since_joint: u64,
    supervisor: Supervisor,
    shaper: Shaper,
    /// The torque-mode hold (`safety.torque_hold = "torque"` with the torque controller).
    hold_pi: Option<JointVelocityPi>,
    /// Torque commands were sent: holds stay in torque mode from then on.
    torque_active: bool,
    /// The last hold torque (resent while no new joint state arrives), N m.
    hold_tau: [f64; JOINTS],
    overspeed: [f64; JOINTS],
    dt: f64,
    cmd_seq: u64,
    conditioning: f64,
    /// The counters.
    pub counters: Counters,
    /// Age (now - capture) of the newest accepted features, ns.
    pub feature_age_ns: u64,
    /// Largest such age, ns.
    pub feature_age_max_ns: u64,
}

fn vec6(a: &[f64; JOINTS]) -> Vec6 {
    Vec6::from(*a)
}

impl Cycle {
    /// A cycle for `cfg` with the given controller, initial reference (the configuration's
    /// goal), validation rules and target intake.
    pub fn new(
        cfg: &Config,
        ctrl: Controller,
        reference: VisualReference,
        feature_rules: FeatureRules,
        joint_rules: JointStateRules,
        targets: TargetIntake,
    ) -> Self {
        let dt = cfg.period_ns() as f64 * 1e-9;
        // The hold's gains use the controller's model: the nominal mass matrix plus the
        // sliding-mode controller's known armature.
        let hold_pi = match &ctrl {
            Controller::Smc(s)
                if s.config().output == OutputMode::Torque
                    && cfg.safety.torque_hold == TorqueHold::Torque =>
            {
                JointVelocityPi::new(
                    *s.chain().chain(),
                    s.config().armature,
                    cfg.safety.hold_bandwidth,
                )
                .and_then(|p| p.with_torque_limit(Vec6::from(cfg.limits.torque)))
                .ok()
            }
            _ => None,
        };
        Self {
            hold_pi,
            torque_active: false,
            hold_tau: [0.0; JOINTS],
            ctrl,
            reference,
            targets,
            features: Validator::new(feature_rules),
            joints: Validator::new(joint_rules),
            held: None,
            held_seq: 0,
            last_joint: None,
            since_features: u64::MAX,
            since_joint: u64::MAX,
            supervisor: Supervisor::new(SafetyLimits::from_config(cfg)),
            shaper: Shaper::new(&cfg.limits, dt),
            overspeed: cfg.limits.velocity.map(|v| v * cfg.safety.overspeed_factor),
            dt,
            cmd_seq: 0,
            conditioning: f64::NAN,
            counters: Counters::default(),
            feature_age_ns: 0,
            feature_age_max_ns: 0,
        }
    }

    /// The state machine.
    pub fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }

    /// The state.
    pub fn state(&self) -> State {
        self.supervisor.state()
    }

    /// Cycles since the last valid frame (`u64::MAX` = none yet).
    pub fn cycles_since_features(&self) -> u64 {
        self.since_features
    }

    /// The newest accepted joint state.
    pub fn last_joint(&self) -> Option<&JointState> {
        self.last_joint.as_ref()
    }

    /// `max(cond J, cond J_X)` of the last evaluation (NaN = none, infinity = singular).
    pub fn conditioning(&self) -> f64 {
        self.conditioning
    }

    /// The visual reference.
    pub fn reference(&self) -> &VisualReference {
        &self.reference
    }

    /// Clears a latched fault (the operator's explicit action): Fault -> Waiting, from where
    /// fresh valid inputs lead back to Servoing as at start-up. `None` if there was no fault.
    pub fn reset_fault(&mut self) -> Option<Transition> {
        self.supervisor.reset_fault()
    }

    /// The target intake's counters.
    pub fn target_counters(&self) -> &crate::target::TargetCounters {
        &self.targets.counters
    }

    /// Takes a received [`Target`]: if it is accepted it replaces the reference from this cycle
    /// on (restarting the sliding-mode surface while Servoing, so the new error starts a new
    /// reaching phase; the kinematic law is memoryless), otherwise it is counted and nothing
    /// changes. Returns what happened, for the log.
    pub fn intake_target(
        &mut self,
        r: Option<Received<Target>>,
        now_ns: u64,
    ) -> Option<TargetEvent> {
        let r = r?;
        let outcome = self
            .targets
            .accept(&r, now_ns, self.ctrl.chain())
            .map(|reference| {
                self.reference = reference;
                if self.supervisor.state() == State::Servoing {
                    self.restart_controller(self.counters.cycles);
                }
            });
        Some(TargetEvent {
            seq: r.msg.seq,
            kind: r.msg.kind,
            outcome,
        })
    }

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
                let f = self.ctrl.chain().model().marker_features(&obs);
                f.map(|f| (a, f)).map_err(|_| RejectCause::Unusable)
            });
        match ok {
            Ok((a, f)) => {
                self.counters.features_accepted += 1;
                self.held = Some(f);
                self.held_seq = r.msg.seq;
                self.since_features = 0;
                self.feature_age_ns = a.age_ns;
                self.feature_age_max_ns = self.feature_age_max_ns.max(a.age_ns);
                (true, None)
            }
            Err(cause) => {
                self.counters.features_rejected += 1;
                self.counters.feature_rejects.add(cause);
                (false, Some(cause))
            }
        }
    }

    fn intake_joint(
        &mut self,
        r: Option<Received<JointState>>,
        now_ns: u64,
    ) -> Option<RejectCause> {
        let r = r?;
        match self.joints.accept(&r, now_ns) {
            Ok(_) => {
                self.counters.joints_accepted += 1;
                self.last_joint = Some(r.msg);
                self.since_joint = 0;
                None
            }
            Err(e) => {
                let cause = RejectCause::of(&e);
                self.counters.joints_rejected += 1;
                self.counters.joint_rejects.add(cause);
                Some(cause)
            }
        }
    }

    /// The request of the control law (Servoing) and the conditioning (every state).
    fn evaluate(&mut self, cycle: u64) -> Option<Command> {
        let (Some(f), Some(j)) = (self.held.as_ref(), self.last_joint.as_ref()) else {
            self.conditioning = f64::NAN;
            return None;
        };
        let q = vec6(&j.q);
        let qdot = vec6(&j.qdot);
        if self.supervisor.state() != State::Servoing {
            let chain = self.ctrl.chain();
            self.conditioning = chain
                .measure(f, &self.reference)
                .and_then(|m| {
                    chain
                        .factor(&q, &m.p_o)
                        .map(|fac| fac.cond_j().max(m.cond_jx))
                })
                .unwrap_or(f64::INFINITY);
            return None;
        }
        let result = match &mut self.ctrl {
            Controller::Kinematic(k) => k.step(f, &q, &self.reference).map(|c| {
                let d = k.diagnostics();
                (c, d.cond_j.max(d.cond_jx))
            }),
            Controller::Smc(s) => s
                .step(&SmcInputs {
                    features: f,
                    q,
                    qdot,
                    reference: &self.reference,
                    t: cycle as f64 * self.dt,
                    dt: self.dt,
                })
                .map(|c| {
                    let d = s.diagnostics();
                    (c, d.cond_j.max(d.cond_jx))
                }),
        };
        match result {
            Ok((c, cond)) => {
                self.conditioning = cond;
                Some(match c.output {
                    OutputMode::Torque => Command::Torque(c.tau.into()),
                    OutputMode::Velocity => Command::Velocity(c.qdot.into()),
                })
            }
            Err(_) => {
                self.counters.controller_errors += 1;
                self.conditioning = f64::INFINITY;
                None
            }
        }
    }

    /// Restarts the SMC's surface on (re-)entering Servoing (keeps the parameter estimate).
    fn restart_controller(&mut self, cycle: u64) {
        if let (Controller::Smc(s), Some(f), Some(j)) =
            (&mut self.ctrl, self.held.as_ref(), self.last_joint.as_ref())
        {
            let _ = s.reset_keep_estimate(&SmcInputs {
                features: f,
                q: vec6(&j.q),
                qdot: vec6(&j.qdot),
                reference: &self.reference,
                t: cycle as f64 * self.dt,
                dt: self.dt,
            });
        }
    }

    /// One cycle at `now_ns` with the newest samples taken this cycle (`None` = nothing new) and
    /// the current run of consecutive overruns.
    pub fn step(
        &mut self,
        now_ns: u64,
        features: Option<Received<StereoFeatures>>,
        joint: Option<Received<JointState>>,
        consecutive_overruns: u32,
    ) -> StepOutput {
        let cycle = self.counters.cycles;
        self.counters.cycles += 1;
        self.since_features = self.since_features.saturating_add(1);
        self.since_joint = self.since_joint.saturating_add(1);
        let (features_new, features_rejected) = self.intake_features(features, now_ns);
        let joint_rejected = self.intake_joint(joint, now_ns);
        let limit_violated = self.last_joint.as_ref().is_some_and(|j| {
            self.since_joint == 0
                && j.qdot
                    .iter()
                    .zip(&self.overspeed)
                    .any(|(v, lim)| !(v.abs() <= *lim))
        });

        let was = self.supervisor.state();
        let request = self.evaluate(cycle);
        let shaped = request.map(|r| self.shaper.shape(&r));
        let non_finite = matches!(shaped, Some(Shaped::NonFinite(_)));
        if non_finite {
            self.counters.non_finite += 1;
        }
        if matches!(shaped, Some(Shaped::Ok { clamped: true, .. })) {
            self.counters.commands_clamped += 1;
        }
        let obs = Observation {
            features_new,
            features_rejected,
            cycles_since_features: self.since_features,
            joint_rejected,
            cycles_since_joint: self.since_joint,
            conditioning: (!self.conditioning.is_nan()).then_some(self.conditioning),
            consecutive_overruns,
            limit_violated,
            non_finite_output: non_finite,
        };
        let transition = self.supervisor.step(&obs);
        let now = self.supervisor.state();
        if was == State::Servoing
            && now != State::Servoing
            && matches!(request, Some(Command::Torque(_)))
        {
            self.leave_torque_control();
        }
        if was != State::Servoing && now == State::Servoing {
            self.restart_controller(cycle);
        }
        let command = match (now, shaped) {
            (State::Servoing, Some(Shaped::Ok { command, .. })) => {
                if matches!(command, Command::Torque(_)) {
                    self.torque_active = true;
                }
                command
            }
            _ => self.stop_command(),
        };
        StepOutput {
            command: self.message(now_ns, cycle, &command),
            transition,
        }
    }

    /// The next command of the ramp to standstill: the shaper's velocity ramp, or with the
    /// torque-mode hold (after torque control) the torques that follow it.
    fn stop_command(&mut self) -> Command {
        let ramp = self.shaper.ramp_down();
        if !self.torque_active {
            return ramp;
        }
        let (Some(pi), Some(j)) = (self.hold_pi.as_mut(), self.last_joint.as_ref()) else {
            return ramp;
        };
        if self.since_joint != 0 {
            // No new joint state this cycle: keep the last torque (the integral must not run on
            // a stale speed).
            return Command::Torque(self.hold_tau);
        }
        let v = match ramp {
            Command::Velocity(v) => Vec6::from(v),
            Command::Hold | Command::Torque(_) => Vec6::zeros(),
        };
        match pi.torque(&vec6(&j.q), &vec6(&j.qdot), &v, self.dt) {
            Ok(tau) => {
                self.hold_tau = tau.into();
                Command::Torque(self.hold_tau)
            }
            // Not finite: the velocity ramp, which needs no model.
            Err(_) => ramp,
        }
    }

    /// Starts the shutdown ramp: after torque control it starts from the measured velocity,
    /// after velocity commands from the last command.
    pub fn begin_ramp(&mut self) {
        let torque =
            matches!(&self.ctrl, Controller::Smc(s) if s.config().output == OutputMode::Torque);
        if torque && self.supervisor.state() == State::Servoing {
            self.leave_torque_control();
        }
    }

    /// Leaving torque control: the ramp starts from the measured velocity, the torque-mode
    /// hold from a clear integral.
    fn leave_torque_control(&mut self) {
        if let Some(j) = self.last_joint.as_ref() {
            self.shaper.set_velocity(&j.qdot);
        }
        if let Some(pi) = self.hold_pi.as_mut() {
            pi.reset();
        }
    }

    /// The commands of a shutdown: the next step of the ramp, and whether the arm is at rest.
    /// `joint` is the newest joint state (validated here; the torque-mode hold needs it); with
    /// the torque-mode hold the arm is at rest when the ramp is at zero and every measured speed
    /// is below 0.01 rad/s (the last valid joint state decides).
    pub fn ramp_command(
        &mut self,
        now_ns: u64,
        joint: Option<Received<JointState>>,
    ) -> (JointCommand, bool) {
        self.since_joint = self.since_joint.saturating_add(1);
        let _ = self.intake_joint(joint, now_ns);
        let c = self.stop_command();
        let at_rest = self.shaper.at_rest()
            && (!matches!(c, Command::Torque(_))
                || self
                    .last_joint
                    .as_ref()
                    .is_some_and(|j| j.qdot.iter().all(|v| v.abs() < 0.01)));
        let cycle = self.counters.cycles;
        (self.message(now_ns, cycle, &c), at_rest)
    }

    /// A hold command.
    pub fn hold_command(&mut self, now_ns: u64) -> JointCommand {
        let cycle = self.counters.cycles;
        self.message(now_ns, cycle, &Command::Hold)
    }

    fn message(&mut self, now_ns: u64, cycle: u64, c: &Command) -> JointCommand {
        self.cmd_seq += 1;
        let (mode, values) = match c {
            Command::Velocity(v) => (CommandMode::Velocity, *v),
            Command::Torque(t) => (CommandMode::Torque, *t),
            Command::Hold => (CommandMode::Hold, [0.0; JOINTS]),
        };
        JointCommand {
            t_ns: now_ns,
            seq: self.cmd_seq,
            cycle,
            state_seq: self.last_joint.as_ref().map_or(0, |j| j.seq),
            mode: mode as u32,
            reserved: 0,
            values,
        }
    }

    /// Fills the cycle's part of a [`ControllerStatus`].
    pub fn fill_status(&self, s: &mut ControllerStatus) {
        let c = &self.counters;
        s.state = self.supervisor.state().wire() as u32;
        s.faults = self.supervisor.fault_bits()
            | if self.targets.counters.last_rejected {
                FaultReasons::TARGET_INVALID
            } else {
                0
            };
        s.cycles = c.cycles;
        s.features_accepted = c.features_accepted;
        s.features_rejected = c.features_rejected;
        s.joint_states_accepted = c.joints_accepted;
        s.joint_states_rejected = c.joints_rejected;
        s.commands_sent = c.commands_sent;
        s.commands_failed = c.commands_failed;
        s.feature_age_last_ns = self.feature_age_ns;
        s.feature_age_max_ns = self.feature_age_max_ns;
        s.last_features_seq = self.features.last_seq().unwrap_or(0);
        s.last_joint_state_seq = self.joints.last_seq().unwrap_or(0);
    }
}

/// The iceoryx2 ports of the real-time thread (created before arming, on that thread).
#[derive(Debug)]
pub struct CyclePorts {
    /// Stereo features in.
    pub features: Subscriber<StereoFeatures>,
    /// Joint state in.
    pub joints: Subscriber<JointState>,
    /// Joint commands out.
    pub commands: Publisher<JointCommand>,
    /// Servo targets in.
    pub targets: Subscriber<Target>,
}

/// The newest samples of one poll.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Polled {
    /// Newest features.
    pub features: Option<Received<StereoFeatures>>,
    /// Newest joint state.
    pub joint: Option<Received<JointState>>,
    /// Newest target.
    pub target: Option<Received<Target>>,
}

impl CyclePorts {
    /// Takes the newest sample of each input without blocking; older ones are counted as skipped
    /// in `counters`, receive errors too.
    pub fn poll(&self, counters: &mut Counters) -> Polled {
        let features = match self.features.receive_latest() {
            Ok(Some((r, skipped))) => {
                counters.features_skipped += skipped as u64;
                Some(r)
            }
            Ok(None) => None,
            Err(_) => {
                counters.receive_errors += 1;
                None
            }
        };
        let joint = match self.joints.receive_latest() {
            Ok(Some((r, skipped))) => {
                counters.joints_skipped += skipped as u64;
                Some(r)
            }
            Ok(None) => None,
            Err(_) => {
                counters.receive_errors += 1;
                None
            }
        };
        // Only the newest target counts: older ones were replaced before they took effect.
        let target = match self.targets.receive_latest() {
            Ok(r) => r.map(|(r, _)| r),
            Err(_) => {
                counters.receive_errors += 1;
                None
            }
        };
        Polled {
            features,
            joint,
            target,
        }
    }

    /// Publishes a command, counting success or failure.
    pub fn publish(&self, cmd: &JointCommand, counters: &mut Counters) {
        match self.commands.publish(cmd) {
            Ok(_) => counters.commands_sent += 1,
            Err(_) => counters.commands_failed += 1,
        }
    }

    /// Connects to peers that appeared (allocates: only before arming).
    pub fn update_connections(&self) -> vcc_ipc::Result<()> {
        self.features.update_connections()?;
        self.joints.update_connections()?;
        self.targets.update_connections()?;
        self.commands.update_connections()
    }

    /// A full cycle: poll, take a new target, step, publish.
    pub fn run_cycle(
        &self,
        cycle: &mut Cycle,
        now_ns: u64,
        consecutive_overruns: u32,
    ) -> CycleEvents {
        let p = self.poll(&mut cycle.counters);
        let target = cycle.intake_target(p.target, now_ns);
        let out = cycle.step(now_ns, p.features, p.joint, consecutive_overruns);
        self.publish(&out.command, &mut cycle.counters);
        CycleEvents {
            transition: out.transition,
            target,
        }
    }
}

/// Wake-up lateness and compute time, pre-sized histograms (1 ns to 10 s, 3 digits), overruns.
#[derive(Debug, Clone)]
pub struct LoopStats {
    /// Wake-up lateness (actual - deadline), ns.
    pub lateness: Histogram<u64>,
    /// Compute time of the cycle (wake-up to command published), ns.
    pub compute: Histogram<u64>,
    /// Cycles whose deadline was missed (the wake-up came after the next deadline).
    pub overruns: u64,
    /// Deadlines skipped by re-phasing.
    pub skipped_deadlines: u64,
    /// Current run of consecutive overruns.
    pub consecutive: u32,
    /// Longest run.
    pub max_consecutive: u32,
    /// Last lateness, ns.
    pub lateness_last: u64,
    /// Last compute time, ns.
    pub compute_last: u64,
}

impl LoopStats {
    /// Empty statistics (allocates the histograms: before arming).
    pub fn new() -> Self {
        let h = || {
            Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)
                .expect("1 ns .. 10 s with 3 digits is a valid histogram range")
        };
        Self {
            lateness: h(),
            compute: h(),
            overruns: 0,
            skipped_deadlines: 0,
            consecutive: 0,
            max_consecutive: 0,
            lateness_last: 0,
            compute_last: 0,
        }
    }

    /// Records a wake-up `late_ns` after its deadline, with period `period_ns`; returns whether
    /// it was an overrun (later than one period).
    pub fn record_wakeup(&mut self, late_ns: u64, period_ns: u64) -> bool {
        self.lateness_last = late_ns;
        self.lateness.saturating_record(late_ns.max(1));
        let overrun = late_ns >= period_ns;
        if overrun {
            self.overruns += 1;
            self.consecutive = self.consecutive.saturating_add(1);
            self.max_consecutive = self.max_consecutive.max(self.consecutive);
        } else {
            self.consecutive = 0;
        }
        overrun
    }

    /// Records a compute time.
    pub fn record_compute(&mut self, ns: u64) {
        self.compute_last = ns;
        self.compute.saturating_record(ns.max(1));
    }

    /// Fills the timing part of a [`ControllerStatus`].
    pub fn fill_status(&self, s: &mut ControllerStatus) {
        s.overruns = self.overruns;
        s.consecutive_overruns = self.consecutive;
        s.max_consecutive_overruns = self.max_consecutive;
        s.compute_last_ns = self.compute_last;
        s.compute_max_ns = self.compute.max();
        s.lateness_last_ns = self.lateness_last;
        s.lateness_max_ns = self.lateness.max();
    }
}

impl Default for LoopStats {
    fn default() -> Self {
        Self::new()
    }
}
