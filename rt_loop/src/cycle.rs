//! One control cycle over pre-allocated state.
//!
//! [`Cycle::step`] is the whole cycle without I/O: intake of the newest joint state and
//! features (validated by vcc-ipc, including the stereo consistency of every frame with the rig;
//! a rejected sample is counted and never used), the joint-state limit checks
//! ([`JointStateChecks`]: position, continuity, speed, acceleration, torque), the control
//! law (any kind of the registry, [`vcc_core::control::registry`]), the safety state machine
//! ([`crate::safety`]), command shaping ([`crate::shaping`]) and the [`JointCommand`] to
//! publish; [`Cycle::intake_target`] takes a new servo target ([`crate::target`]). The ports it
//! talks through are in [`crate::ports`], the timing statistics in [`crate::stats`].
//!
//! Nothing here allocates, locks, formats or does I/O after construction
//! (`tests/no_alloc_rt.rs` runs 10,000 cycles with the iceoryx2 calls under `assert_no_alloc`).

use vcc_core::Vec6;
use vcc_core::control::{ControlInputs, Controller, JointVelocityPi, OutputMode, VisualReference};
use vcc_core::marker::StereoObservation;
use vcc_core::vcc::MarkerFeatures;
use vcc_ipc::msgs::{
    CommandMode, ControllerStatus, FaultReasons, JointCommand, JointState, MAX_JOINTS,
    StereoFeatures, Target, first6, joint_array,
};
use vcc_ipc::reject::{RejectCause, RejectCounts};
use vcc_ipc::validate::{FeatureRules, JointStateRules, Validator};
use vcc_ipc::{IpcError, Received};

use crate::config::{Config, JOINTS, TorqueHold};
use crate::controller::Goal;
use crate::safety::{Observation, Reason, SafetyLimits, State, Supervisor, Transition};
use crate::shaping::{Command, Shaped, Shaper};
use crate::target::TargetIntake;

/// Counters of the cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Cycles run.
    pub cycles: u64,
    /// Cycles whose command was the control law's (Servoing).
    pub servo_cycles: u64,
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

/// The wait reason changed (Waiting only): what the loop waits for, for the log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaitEvent {
    /// The new reason (`None`: left Waiting).
    pub reason: Option<Reason>,
    /// The conditioning at the change (NaN = none).
    pub conditioning: f64,
}

/// Reports the wait reason when it changes (for the log), for either cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WaitReporter {
    reported: Option<Reason>,
}

impl WaitReporter {
    /// The event if the wait reason `now` differs from the one reported last (Waiting only,
    /// and once more with `None` when Waiting is left), with the `conditioning` at the change.
    pub fn event(&mut self, now: Option<Reason>, conditioning: f64) -> Option<WaitEvent> {
        (now != self.reported).then(|| {
            self.reported = now;
            WaitEvent {
                reason: now,
                conditioning,
            }
        })
    }
}

/// `CLOCK_MONOTONIC` in ns if `on` (`loop.profile`), else 0 (no clock read).
pub fn profile_clock(on: bool) -> u64 {
    if on {
        vcc_ipc::clock::monotonic_ns()
    } else {
        0
    }
}

impl Counters {
    /// Fills the counts of a [`ControllerStatus`]: cycles, inputs accepted and rejected,
    /// commands sent and failed.
    pub fn fill_status(&self, s: &mut ControllerStatus) {
        s.cycles = self.cycles;
        s.features_accepted = self.features_accepted;
        s.features_rejected = self.features_rejected;
        s.joint_states_accepted = self.joints_accepted;
        s.joint_states_rejected = self.joints_rejected;
        s.commands_sent = self.commands_sent;
        s.commands_failed = self.commands_failed;
    }
}

/// The shortest sample-time baseline of the measured joint acceleration, ns (10 ms): the
/// change of the measured speed is taken over at least this long, so that sample-time jitter
/// (a late sample followed by an early one) and speed noise do not look like accelerations.
pub const ACCELERATION_WINDOW_NS: u64 = 10_000_000;

/// The limit checks of accepted joint states (faults, [`crate::safety`]): continuity,
/// speed, acceleration and torque. The position limits are part of the joint-state validation
/// ([`Config::joint_state_rules`]); a state rejected for its position, speed or torque latches
/// the same faults ([`JointStateChecks::fault_of_rejection`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointStateChecks<const N: usize = JOINTS> {
    /// Fault `limit_violated` above `overspeed_factor * limits.velocity`, rad/s.
    pub overspeed: [f64; N],
    /// The continuity margin, rad (`safety.joint_jump_margin`).
    pub jump_margin: f64,
    /// Fault `over_acceleration` above `over_acceleration_factor * limits.acceleration`,
    /// rad/s^2.
    pub acceleration: [f64; N],
    /// Fault `over_torque` above `over_torque_factor * limits.torque`, N m.
    pub torque: [f64; N],
    /// The previous checked sample: time (ns) and positions (rad).
    prev: Option<(u64, [f64; N])>,
    /// The reference sample of the acceleration estimate: time (ns) and measured speeds.
    accel_ref: Option<(u64, [f64; N])>,
}

impl JointStateChecks {
    /// The limits of a configuration.
    pub fn from_config(cfg: &Config) -> Self {
        let s = &cfg.safety;
        let l = &cfg.limits;
        Self::new(
            l.velocity.six().map(|v| v * s.overspeed_factor),
            s.joint_jump_margin,
            l.acceleration.six().map(|a| a * s.over_acceleration_factor),
            l.torque.six().map(|t| t * s.over_torque_factor),
        )
    }

    /// The fault of a joint state rejected by validation for a finite value beyond its limit:
    /// a position (`position_limit`), a speed (`limit_violated`) or a torque (`over_torque`).
    pub fn fault_of_rejection(e: &IpcError) -> Option<Reason> {
        match e {
            IpcError::OutOfRange { field: "q", .. } => Some(Reason::PositionLimit),
            IpcError::OutOfRange { field: "qdot", .. } => Some(Reason::LimitViolated),
            IpcError::OutOfRange { field: "tau", .. } => Some(Reason::OverTorque),
            _ => None,
        }
    }
}

/// The first `N` entries of a wire array (`N <= MAX_JOINTS`; zeros beyond it otherwise).
fn head_n<const N: usize>(a: &[f64; vcc_ipc::msgs::MAX_JOINTS]) -> [f64; N] {
    core::array::from_fn(|i| a.get(i).copied().unwrap_or(0.0))
}

impl<const N: usize> JointStateChecks<N> {
    /// Checks of an `N`-joint arm with these fault thresholds: speed (rad/s), the continuity
    /// margin (rad), acceleration (rad/s^2) and torque (N m).
    pub fn new(
        overspeed: [f64; N],
        jump_margin: f64,
        acceleration: [f64; N],
        torque: [f64; N],
    ) -> Self {
        Self {
            overspeed,
            jump_margin,
            acceleration,
            torque,
            prev: None,
            accel_ref: None,
        }
    }

    /// Forgets the previous samples (after a fault reset: what was measured before the
    /// operator cleared the fault does not fault again).
    pub fn reset(&mut self) {
        self.prev = None;
        self.accel_ref = None;
    }

    /// Checks an accepted joint state `j` against the previous checked ones: the first fault
    /// found, in the order jump, speed, acceleration, torque. Sample times are the states'
    /// `t_ns`; a time that goes back counts as no time.
    pub fn check(&mut self, j: &JointState) -> Option<Reason> {
        let mut fault = None;
        let mut found = |r: Reason| {
            if fault.is_none() {
                fault = Some(r);
            }
        };
        if let Some((t0, q0)) = self.prev {
            let dt = j.t_ns.saturating_sub(t0) as f64 * 1e-9;
            let jumped =
                j.q.iter()
                    .zip(&q0)
                    .zip(&self.overspeed)
                    .any(|((q, q0), v)| !((q - q0).abs() <= v * dt + self.jump_margin));
            if jumped {
                found(Reason::JointJump);
            }
        }
        self.prev = Some((j.t_ns, head_n(&j.q)));
        if j.qdot
            .iter()
            .zip(&self.overspeed)
            .any(|(v, lim)| !(v.abs() <= *lim))
        {
            found(Reason::LimitViolated);
        }
        match self.accel_ref {
            Some((t0, v0)) if j.t_ns >= t0 => {
                let dt_ns = j.t_ns - t0;
                if dt_ns >= ACCELERATION_WINDOW_NS {
                    let dt = dt_ns as f64 * 1e-9;
                    let over = j
                        .qdot
                        .iter()
                        .zip(&v0)
                        .zip(&self.acceleration)
                        .any(|((v, v0), a)| !((v - v0).abs() <= a * dt));
                    if over {
                        found(Reason::OverAcceleration);
                    }
                    self.accel_ref = Some((j.t_ns, head_n(&j.qdot)));
                }
            }
            _ => self.accel_ref = Some((j.t_ns, head_n(&j.qdot))),
        }
        if j.tau
            .iter()
            .zip(&self.torque)
            .any(|(t, lim)| !(t.abs() <= *lim))
        {
            found(Reason::OverTorque);
        }
        fault
    }
}

/// The joint-state intake of an `N`-joint cycle (6 for [`Cycle`], 7 for
/// [`crate::redundant::RedundantCycle`]): validation, the limit checks
/// ([`JointStateChecks`]), the newest accepted state and its age in cycles, and the command
/// lease the states name. Fixed-size, allocation-free.
#[derive(Debug, Clone)]
pub struct JointIntake<const N: usize = JOINTS> {
    validator: Validator<JointState>,
    checks: JointStateChecks<N>,
    last: Option<JointState>,
    since: u64,
    /// The lease holder the newest accepted joint state named (0 = none).
    lease_holder: u64,
    /// The holder reported last ([`JointIntake::lease_change`]).
    lease_reported: u64,
    /// Since when (ns) the joint states have named another session as the holder.
    lease_foreign_since: Option<u64>,
}

impl<const N: usize> JointIntake<N> {
    /// An intake with these validation rules and limit checks, before any state.
    pub fn new(rules: JointStateRules, checks: JointStateChecks<N>) -> Self {
        Self {
            validator: Validator::new(rules),
            checks,
            last: None,
            since: u64::MAX,
            lease_holder: 0,
            lease_reported: 0,
            lease_foreign_since: None,
        }
    }

    /// One more cycle since the last accepted state.
    pub fn tick(&mut self) {
        self.since = self.since.saturating_add(1);
    }

    /// Takes the newest joint state at `now_ns` for the controller of `session`, counting in
    /// `counters`: the rejection cause (if rejected) and the limit fault (if any).
    pub fn take(
        &mut self,
        r: Option<Received<JointState>>,
        now_ns: u64,
        session: u64,
        counters: &mut Counters,
    ) -> (Option<RejectCause>, Option<Reason>) {
        let Some(r) = r else { return (None, None) };
        match self.validator.accept(&r, now_ns) {
            Ok(_) => {
                let fault = self.checks.check(&r.msg);
                counters.joints_accepted += 1;
                self.last = Some(r.msg);
                self.since = 0;
                let holder = r.msg.lease_session;
                if holder != 0 && holder != session {
                    self.lease_foreign_since.get_or_insert(now_ns);
                } else {
                    self.lease_foreign_since = None;
                }
                self.lease_holder = holder;
                (None, fault)
            }
            Err(e) => {
                let cause = RejectCause::of(&e);
                counters.joints_rejected += 1;
                counters.joint_rejects.add(cause);
                (Some(cause), JointStateChecks::fault_of_rejection(&e))
            }
        }
    }

    /// The newest accepted joint state.
    pub fn last(&self) -> Option<&JointState> {
        self.last.as_ref()
    }

    /// Cycles since the last accepted state (`u64::MAX` = none yet).
    pub fn since(&self) -> u64 {
        self.since
    }

    /// Forgets the limit checks' previous samples (after a fault reset).
    pub fn reset_checks(&mut self) {
        self.checks.reset();
    }

    /// The validator's stream counters.
    pub fn stats(&self) -> vcc_ipc::validate::ValidatorStats {
        self.validator.stats()
    }

    /// `seq` of the last accepted state.
    pub fn last_seq(&self) -> Option<u64> {
        self.validator.last_seq()
    }

    /// The lease holder the newest accepted state named (0 = none).
    pub fn lease_holder(&self) -> u64 {
        self.lease_holder
    }

    /// Whether the states name another session as the holder.
    pub fn lease_foreign_now(&self) -> bool {
        self.lease_foreign_since.is_some()
    }

    /// Another session named as the holder, and for how long (ns, up to `now_ns`).
    pub fn lease_foreign(&self, now_ns: u64) -> Option<(u64, u64)> {
        self.lease_foreign_since
            .map(|t| (self.lease_holder, now_ns.saturating_sub(t)))
    }

    /// The lease holder if it changed since it was last reported (for the log).
    pub fn lease_change(&mut self) -> Option<u64> {
        (self.lease_holder != self.lease_reported).then(|| {
            self.lease_reported = self.lease_holder;
            self.lease_holder
        })
    }
}

/// The pre-allocated state of the cycle.
#[derive(Debug, Clone)]
pub struct Cycle {
    ctrl: Controller,
    /// The VCC reference (`None` for a goal only the classical law can servo to).
    reference: Option<VisualReference>,
    targets: TargetIntake,
    features: Validator<StereoFeatures>,
    /// The joint-state intake (validation, limit checks, the newest state, the lease).
    joint: JointIntake,
    /// The held frame's VCC features (VCC kinds only).
    held: Option<MarkerFeatures>,
    /// The held frame's corner pixels.
    held_obs: Option<StereoObservation>,
    /// The wait reason reported last.
    wait_reported: WaitReporter,
    /// Time the phases of [`Cycle::step`] (`loop.profile`).
    profile: bool,
    /// Validation and controller durations of the last step, ns (profiling on).
    phases: [u64; 2],
    held_seq: u64,
    since_features: u64,
    supervisor: Supervisor,
    shaper: Shaper,
    /// The torque-mode hold (`safety.torque_hold = "torque"` with the torque controller).
    hold_pi: Option<JointVelocityPi>,
    /// Torque commands were sent: holds stay in torque mode from then on.
    torque_active: bool,
    /// The last hold torque (resent while no new joint state arrives), N m.
    hold_tau: [f64; JOINTS],
    dt: f64,
    cmd_seq: u64,
    conditioning: f64,
    /// This controller instance's session id (in every command; `crate::app` draws it).
    session: u64,
    /// The counters.
    pub counters: Counters,
    /// Age (now - capture) of the newest accepted features, ns.
    pub feature_age_ns: u64,
    /// Largest such age, ns.
    pub feature_age_max_ns: u64,
    /// The last command message built (for the status).
    last_command: JointCommand,
}

/// The controller's inputs from the held frame and joint state (`None` until both exist).
fn held_inputs<'a>(
    features: Option<&'a MarkerFeatures>,
    observation: Option<&'a StereoObservation>,
    joint: Option<&JointState>,
    reference: Option<&'a VisualReference>,
    t: f64,
    dt: f64,
) -> Option<ControlInputs<'a>> {
    let (observation, j) = (observation?, joint?);
    Some(ControlInputs {
        features,
        observation,
        q: vec6(&j.q),
        qdot: vec6(&j.qdot),
        reference,
        t,
        dt,
    })
}

fn vec6(a: &[f64; MAX_JOINTS]) -> Vec6 {
    Vec6::from(first6(a))
}

impl Cycle {
    /// A cycle for `cfg` with the given controller, initial goal (the configuration's `[goal]`),
    /// validation rules (the binary passes [`Config::feature_rules`] and
    /// [`Config::joint_state_rules`]) and target intake.
    pub fn new(
        cfg: &Config,
        ctrl: Controller,
        goal: &Goal,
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
                .and_then(|p| p.with_torque_limit(Vec6::from(cfg.limits.torque.six())))
                .ok()
            }
            _ => None,
        };
        Self {
            hold_pi,
            torque_active: false,
            hold_tau: [0.0; JOINTS],
            ctrl,
            reference: goal.reference,
            targets,
            features: Validator::new(feature_rules),
            joint: JointIntake::new(joint_rules, JointStateChecks::from_config(cfg)),
            held: None,
            held_obs: None,
            wait_reported: WaitReporter::default(),
            profile: cfg.loop_.profile,
            phases: [0; 2],
            held_seq: 0,
            since_features: u64::MAX,
            supervisor: Supervisor::new(SafetyLimits::from_config(cfg)),
            shaper: Shaper::new(&cfg.limits, dt),
            dt,
            cmd_seq: 0,
            conditioning: f64::NAN,
            session: 0,
            counters: Counters::default(),
            feature_age_ns: 0,
            feature_age_max_ns: 0,
            last_command: JointCommand::default(),
        }
    }

    /// Sets this controller instance's session id, carried by every command from now on
    /// (random and non-zero: [`vcc_ipc::lease::new_session_id`]).
    pub fn set_session(&mut self, session: u64) {
        self.session = session;
    }

    /// This controller instance's session id.
    pub fn session(&self) -> u64 {
        self.session
    }

    /// The lease holder the newest accepted joint state named (0 = none, or a driver without a
    /// lease).
    pub fn lease_holder(&self) -> u64 {
        self.joint.lease_holder()
    }

    /// If the robot names another session as its lease holder: that session and for how long
    /// (ns, up to `now_ns`) it has done so without a break. While this is `Some` the cycle does
    /// not servo (it sends the ramp to standstill, which the robot refuses anyway).
    pub fn lease_foreign(&self, now_ns: u64) -> Option<(u64, u64)> {
        self.joint.lease_foreign(now_ns)
    }

    /// The lease holder if it changed since it was last reported (for the log).
    pub fn lease_change(&mut self) -> Option<u64> {
        self.joint.lease_change()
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

    /// Cycles since the last valid joint state (`u64::MAX` = none yet).
    pub fn cycles_since_joint(&self) -> u64 {
        self.joint.since()
    }

    /// The VCC features of the held frame (`None` before the first frame, or for the classical
    /// law).
    pub fn held_features(&self) -> Option<&MarkerFeatures> {
        self.held.as_ref()
    }

    /// The last command message built (published, or attempted).
    pub fn last_command(&self) -> &JointCommand {
        &self.last_command
    }

    /// The newest accepted joint state.
    pub fn last_joint(&self) -> Option<&JointState> {
        self.joint.last()
    }

    /// `max(cond J, cond J_X)` of the last evaluation (NaN = none, infinity = singular).
    pub fn conditioning(&self) -> f64 {
        self.conditioning
    }

    /// The VCC visual reference (`None` for a goal only the classical law can servo to).
    pub fn reference(&self) -> Option<&VisualReference> {
        self.reference.as_ref()
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.ctrl
    }

    /// Clears a latched fault (the operator's explicit action): Fault -> Waiting, from where
    /// fresh valid inputs lead back to Servoing as at start-up; the joint-state checks start
    /// afresh. `None` if there was no fault.
    pub fn reset_fault(&mut self) -> Option<Transition> {
        let t = self.supervisor.reset_fault();
        if t.is_some() {
            self.joint.reset_checks();
        }
        t
    }

    /// The stream counters of the feature and joint-state validators (new publishers,
    /// sequence restarts, missed samples; [`vcc_ipc::validate::ValidatorStats`]).
    pub fn stream_stats(
        &self,
    ) -> (
        vcc_ipc::validate::ValidatorStats,
        vcc_ipc::validate::ValidatorStats,
    ) {
        (self.features.stats(), self.joint.stats())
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
        let outcome = self.targets.accept(&r, now_ns, &self.ctrl).map(|goal| {
            self.reference = goal.reference;
            // The intake built the same law from `desired`, so this cannot fail here.
            let _ = self.ctrl.set_desired(&goal.desired);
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
        let uses_vcc = self.ctrl.kind().uses_vcc();
        let ok = self
            .features
            .accept(&r, now_ns)
            .and_then(|a| Ok((a, r.msg.to_observation()?)))
            .map_err(|e| RejectCause::of(&e))
            .and_then(|(a, obs)| {
                if !uses_vcc {
                    return Ok((a, obs, None));
                }
                let f = self.ctrl.chain().model().marker_features(&obs);
                f.map(|f| (a, obs, Some(f)))
                    .map_err(|_| RejectCause::Unusable)
            });
        match ok {
            Ok((a, obs, f)) => {
                self.counters.features_accepted += 1;
                self.held = f;
                self.held_obs = Some(obs);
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

    /// Takes the newest joint state: the rejection cause (if rejected) and the joint-state
    /// limit fault (if any, [`JointStateChecks`]).
    fn intake_joint(
        &mut self,
        r: Option<Received<JointState>>,
        now_ns: u64,
    ) -> (Option<RejectCause>, Option<Reason>) {
        self.joint.take(r, now_ns, self.session, &mut self.counters)
    }

    /// The request of the control law (Servoing) and the conditioning (every state).
    fn evaluate(&mut self, cycle: u64) -> Option<Command> {
        let Some(inputs) = held_inputs(
            self.held.as_ref(),
            self.held_obs.as_ref(),
            self.joint.last(),
            self.reference.as_ref(),
            cycle as f64 * self.dt,
            self.dt,
        ) else {
            self.conditioning = f64::NAN;
            return None;
        };
        if self.supervisor.state() != State::Servoing {
            self.conditioning = self.ctrl.conditioning(&inputs).unwrap_or(f64::INFINITY);
            return None;
        }
        match self.ctrl.step(&inputs) {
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
        if let Some(inputs) = held_inputs(
            self.held.as_ref(),
            self.held_obs.as_ref(),
            self.joint.last(),
            self.reference.as_ref(),
            cycle as f64 * self.dt,
            self.dt,
        ) {
            let _ = self.ctrl.restart(&inputs);
        }
    }

    /// True if the phases are timed (`loop.profile`).
    pub fn profiling(&self) -> bool {
        self.profile
    }

    /// `CLOCK_MONOTONIC` in ns when profiling, else 0 (no clock read).
    pub fn profile_clock(&self) -> u64 {
        profile_clock(self.profile)
    }

    /// Validation and controller durations of the last [`Cycle::step`], ns (profiling on).
    pub fn step_phases(&self) -> [u64; 2] {
        self.phases
    }

    /// The wait reason if it changed since it was last reported (for the log; Waiting only,
    /// and once more with `None` when Waiting is left).
    pub fn wait_event(&mut self) -> Option<WaitEvent> {
        let now = self.supervisor.wait_reason();
        self.wait_reported.event(now, self.conditioning)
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
        self.joint.tick();
        let t0 = self.profile_clock();
        let (features_new, features_rejected) = self.intake_features(features, now_ns);
        let (joint_rejected, joint_fault) = self.intake_joint(joint, now_ns);

        let was = self.supervisor.state();
        let t1 = self.profile_clock();
        let request = self.evaluate(cycle);
        if self.profile {
            let t2 = vcc_ipc::clock::monotonic_ns();
            self.phases = [t1.saturating_sub(t0), t2.saturating_sub(t1)];
        }
        // Another controller holds the robot: the law's request is neither shaped nor sent (the
        // command is the ramp to standstill, which the robot refuses anyway).
        let shaped = request
            .filter(|_| !self.joint.lease_foreign_now())
            .map(|r| self.shaper.shape(&r));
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
            cycles_since_joint: self.joint.since(),
            conditioning: (!self.conditioning.is_nan()).then_some(self.conditioning),
            consecutive_overruns,
            joint_fault,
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
                self.counters.servo_cycles += 1;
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
        let (Some(pi), Some(j)) = (self.hold_pi.as_mut(), self.joint.last()) else {
            return ramp;
        };
        if self.joint.since() != 0 {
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
        if let Some(j) = self.joint.last() {
            self.shaper.set_velocity(&first6(&j.qdot));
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
        self.joint.tick();
        let _ = self.intake_joint(joint, now_ns);
        let c = self.stop_command();
        let at_rest = self.shaper.at_rest()
            && (!matches!(c, Command::Torque(_))
                || self
                    .joint
                    .last()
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
        self.last_command = JointCommand {
            t_ns: now_ns,
            seq: self.cmd_seq,
            session: self.session,
            cycle,
            state_seq: self.joint.last().map_or(0, |j| j.seq),
            mode: mode as u32,
            joints: JOINTS as u32,
            values: joint_array(&values),
        };
        self.last_command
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
        c.fill_status(s);
        s.feature_age_last_ns = self.feature_age_ns;
        s.feature_age_max_ns = self.feature_age_max_ns;
        s.last_features_seq = self.features.last_seq().unwrap_or(0);
        s.last_joint_state_seq = self.joint.last_seq().unwrap_or(0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T0: u64 = 1_000_000_000_000;

    fn state(t_ns: u64, q: [f64; JOINTS], qdot: [f64; JOINTS]) -> JointState {
        JointState {
            t_ns,
            joints: JOINTS as u32,
            q: joint_array(&q),
            qdot: joint_array(&qdot),
            ..JointState::default()
        }
    }

    fn checks() -> JointStateChecks {
        // limits.velocity 1 rad/s x 1.5, acceleration 4 x 10, torque 150/28 x 1.5, margin 0.01.
        JointStateChecks::from_config(&Config::default())
    }

    /// The fault of `b` checked right after `a`.
    fn after(a: &JointState, b: &JointState) -> Option<Reason> {
        let mut c = checks();
        assert_eq!(c.check(a), None);
        c.check(b)
    }

    #[test]
    fn continuity_follows_the_speed_limit_and_the_sample_times() {
        let a = state(T0, [0.0; JOINTS], [0.0; JOINTS]);
        // 1 ms later: 1.5 rad/s x 1 ms + 0.01 rad = 0.0115 rad allowed.
        let mut b = state(T0 + 1_000_000, [0.0; JOINTS], [0.0; JOINTS]);
        b.q[2] = 0.0114;
        assert_eq!(after(&a, &b), None);
        b.q[2] = 0.0116;
        assert_eq!(after(&a, &b), Some(Reason::JointJump));
        // The 0.5 rad jump of issue 12; allowed only after (0.5 - 0.01) / 1.5 = 327 ms without
        // a sample.
        b.q[2] = 0.5;
        assert_eq!(after(&a, &b), Some(Reason::JointJump));
        b.t_ns = T0 + 320_000_000;
        assert_eq!(after(&a, &b), Some(Reason::JointJump));
        b.t_ns = T0 + 330_000_000;
        assert_eq!(after(&a, &b), None);
        // A sample time that goes back counts as no time: only the margin.
        let mut back = state(T0 - 5_000_000, [0.0; JOINTS], [0.0; JOINTS]);
        back.q[0] = -0.02;
        assert_eq!(after(&a, &back), Some(Reason::JointJump));
        back.q[0] = f64::NAN;
        assert_eq!(after(&a, &back), Some(Reason::JointJump));
        // Each sample is checked against the one before it: a slow drift is no jump, and after
        // a reset the first sample is checked against nothing.
        let mut c = checks();
        for k in 0..100u64 {
            let mut s = state(T0 + k * 1_000_000, [0.0; JOINTS], [0.0; JOINTS]);
            s.q[3] = 0.001 * k as f64;
            assert_eq!(c.check(&s), None, "{k}");
        }
        c.reset();
        assert_eq!(c.check(&b), None);
    }

    #[test]
    fn speed_acceleration_and_torque_faults() {
        let mut c = checks();
        let mut v = [0.0; JOINTS];
        let s0 = state(T0, [0.0; JOINTS], v);
        assert_eq!(c.check(&s0), None);
        v[1] = 1.6;
        let fast = state(T0 + 1_000_000, [0.0; JOINTS], v);
        // 1.6 rad/s > 1.5 rad/s (and 1.6 rad/s in 1 ms is no acceleration yet: window 10 ms).
        assert_eq!(c.check(&fast), Some(Reason::LimitViolated));
        // Acceleration over the 10 ms window: 40 rad/s^2 allowed, i.e. 0.4 rad/s in 10 ms.
        let mut c = checks();
        assert_eq!(c.check(&s0), None);
        let mut prev = s0;
        for k in 1..=10u64 {
            let mut v = [0.0; JOINTS];
            v[4] = 0.039 * k as f64;
            let s = state(T0 + k * 1_000_000, first6(&prev.q), v);
            assert_eq!(c.check(&s), None, "{k}");
            prev = s;
        }
        for k in 11..=20u64 {
            let mut v = [0.0; JOINTS];
            v[4] = 0.39 + 0.041 * (k - 10) as f64;
            let s = state(T0 + k * 1_000_000, first6(&prev.q), v);
            let want = (k == 20).then_some(Reason::OverAcceleration);
            assert_eq!(c.check(&s), want, "{k}");
            prev = s;
        }
        // Jitter: a sample 10 us after the previous one with the speed change of a full period
        // is no acceleration (the window is measured on sample time).
        let mut c = checks();
        let a = state(T0, [0.0; JOINTS], [0.0; JOINTS]);
        c.check(&a);
        let mut v = [0.0; JOINTS];
        v[0] = 0.004;
        let b = state(T0 + 10_000, [0.0; JOINTS], v);
        assert_eq!(c.check(&b), None);
        // Torque: 150 x 1.5 = 225 N m on joint 1, 28 x 1.5 = 42 N m on joint 6.
        let mut t = state(T0 + 20_000, [0.0; JOINTS], v);
        t.tau[0] = 224.0;
        t.tau[5] = -41.9;
        assert_eq!(c.check(&t), None);
        t.tau[5] = -42.1;
        assert_eq!(c.check(&t), Some(Reason::OverTorque));
    }

    #[test]
    fn rejected_values_beyond_their_limits_are_faults() {
        let e = |field| IpcError::OutOfRange {
            field,
            index: 0,
            value: 6.35,
            limit: std::f64::consts::TAU,
        };
        assert_eq!(
            JointStateChecks::fault_of_rejection(&e("q")),
            Some(Reason::PositionLimit)
        );
        assert_eq!(
            JointStateChecks::fault_of_rejection(&e("qdot")),
            Some(Reason::LimitViolated)
        );
        assert_eq!(
            JointStateChecks::fault_of_rejection(&e("tau")),
            Some(Reason::OverTorque)
        );
        let nan = IpcError::NonFinite {
            field: "q",
            index: 0,
        };
        assert_eq!(JointStateChecks::fault_of_rejection(&nan), None);
        let dup = IpcError::DuplicateSequence { seq: 4 };
        assert_eq!(JointStateChecks::fault_of_rejection(&dup), None);
    }
}
