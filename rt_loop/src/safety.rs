//! The safety state machine, as pure logic (no I/O, no allocation, no clock: the cycle passes
//! in what it observed).
//!
//! ```text
//! Waiting --(both inputs fresh, conditioning ok)--> Servoing
//! Servoing --(features invalid | inconsistent | stale, joint state invalid | stale,
//!             near-singular)--> Holding
//! Holding --(recovery_frames fresh valid frames in a row, all conditions clear,
//!            conditioning below cond_exit)--> Servoing
//! any --(overrun limit | joint-state limit fault | non-finite output)--> Fault   (latched)
//! ```
//!
//! A rejected sample that only repeats its stream (a duplicate or a `seq` that went back,
//! [`RejectCause::is_repeat`]) holds nothing: it is a missing sample, and only the staleness
//! limits act on missing samples. Every other rejection holds at once. The joint-state limit
//! faults ([`Reason::LimitViolated`], [`Reason::PositionLimit`], [`Reason::JointJump`],
//! [`Reason::OverAcceleration`], [`Reason::OverTorque`]) are measured by the cycle
//! ([`crate::cycle`]) and passed in as [`Observation::joint_fault`].
//!
//! Hysteresis: Holding is entered when the conditioning exceeds `cond_enter` and left only once
//! it is below `cond_exit < cond_enter` (and the recovery frames have been seen). A fault is
//! latched: nothing but [`Supervisor::reset_fault`] leaves it. Every transition is counted per
//! `(from, to)` and per [`Reason`], and returned to the caller to be logged (off the real-time
//! thread).

use vcc_ipc::reject::RejectCause;

/// The controller's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum State {
    /// No (fresh) inputs yet; commanding hold.
    Waiting,
    /// Commands follow the control law.
    Servoing,
    /// An input is stale or invalid, or the geometry is near-singular: ramping down to zero
    /// velocity and holding until the inputs recover.
    Holding,
    /// Latched fault: ramping down and holding until an explicit reset.
    Fault,
}

impl State {
    /// All states, index order.
    pub const ALL: [State; 4] = [
        State::Waiting,
        State::Servoing,
        State::Holding,
        State::Fault,
    ];

    /// Index into [`State::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Lower-case name.
    pub const fn name(self) -> &'static str {
        match self {
            State::Waiting => "waiting",
            State::Servoing => "servoing",
            State::Holding => "holding",
            State::Fault => "fault",
        }
    }

    /// The wire value of [`vcc_ipc::msgs::ControllerState`].
    pub fn wire(self) -> vcc_ipc::msgs::ControllerState {
        use vcc_ipc::msgs::ControllerState as C;
        match self {
            State::Waiting => C::Waiting,
            State::Servoing => C::Running,
            State::Holding => C::Holding,
            State::Fault => C::Fault,
        }
    }
}

/// Why a transition happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reason {
    /// Both inputs arrived fresh (Waiting -> Servoing).
    InputsReady,
    /// Recovery frames seen (Holding -> Servoing).
    Recovered,
    /// No new valid frame for longer than the limit.
    FeaturesStale,
    /// A frame was rejected by validation (or has too few valid corners).
    FeaturesInvalid,
    /// A frame was rejected because its two images do not fit the rig's stereo geometry
    /// ([`RejectCause::StereoMismatch`]: left and right swapped, the same image twice, ...).
    StereoMismatch,
    /// No new valid joint state for longer than the limit.
    JointStateStale,
    /// A joint state was rejected by validation.
    JointStateInvalid,
    /// `cond(J)` or `cond(J_X)` above `cond_enter`, or the control law reported a singularity.
    NearSingular,
    /// More than `max_consecutive_overruns` consecutive overruns.
    OverrunLimit,
    /// A measured joint speed beyond the overspeed limit (`overspeed_factor * limits.velocity`),
    /// or beyond the joint-state plausibility limit.
    LimitViolated,
    /// A measured joint position outside `[limits.position_min, limits.position_max]` (the
    /// joint state is rejected as `out_of_range` and latches this fault).
    PositionLimit,
    /// Two consecutive joint states further apart than the speed limit allows:
    /// `|q_k - q_(k-1)| > overspeed_factor * limits.velocity * (t_k - t_(k-1)) +
    /// joint_jump_margin`.
    JointJump,
    /// A measured joint acceleration (the change of the measured speed over at least
    /// [`crate::cycle::ACCELERATION_WINDOW_NS`]) beyond
    /// `over_acceleration_factor * limits.acceleration`.
    OverAcceleration,
    /// A measured joint torque beyond `over_torque_factor * limits.torque` (or beyond the
    /// joint-state plausibility limit).
    OverTorque,
    /// The controller produced a non-finite command.
    NonFiniteOutput,
    /// [`Supervisor::reset_fault`].
    FaultReset,
}

impl Reason {
    /// All reasons, index order.
    pub const ALL: [Reason; 16] = [
        Reason::InputsReady,
        Reason::Recovered,
        Reason::FeaturesStale,
        Reason::FeaturesInvalid,
        Reason::StereoMismatch,
        Reason::JointStateStale,
        Reason::JointStateInvalid,
        Reason::NearSingular,
        Reason::OverrunLimit,
        Reason::LimitViolated,
        Reason::PositionLimit,
        Reason::JointJump,
        Reason::OverAcceleration,
        Reason::OverTorque,
        Reason::NonFiniteOutput,
        Reason::FaultReset,
    ];

    /// Index into [`Reason::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Whether this reason latches a fault (rather than holding or starting).
    pub const fn is_fault(self) -> bool {
        matches!(
            self,
            Reason::OverrunLimit
                | Reason::LimitViolated
                | Reason::PositionLimit
                | Reason::JointJump
                | Reason::OverAcceleration
                | Reason::OverTorque
                | Reason::NonFiniteOutput
        )
    }

    /// Snake-case name.
    pub const fn name(self) -> &'static str {
        match self {
            Reason::InputsReady => "inputs_ready",
            Reason::Recovered => "recovered",
            Reason::FeaturesStale => "features_stale",
            Reason::FeaturesInvalid => "features_invalid",
            Reason::StereoMismatch => "stereo_mismatch",
            Reason::JointStateStale => "joint_state_stale",
            Reason::JointStateInvalid => "joint_state_invalid",
            Reason::NearSingular => "near_singular",
            Reason::OverrunLimit => "overrun_limit",
            Reason::LimitViolated => "limit_violated",
            Reason::PositionLimit => "position_limit",
            Reason::JointJump => "joint_jump",
            Reason::OverAcceleration => "over_acceleration",
            Reason::OverTorque => "over_torque",
            Reason::NonFiniteOutput => "non_finite_output",
            Reason::FaultReset => "fault_reset",
        }
    }

    /// The [`vcc_ipc::msgs::FaultReasons`] bit of a reason that holds or faults (0 otherwise).
    pub const fn fault_bit(self) -> u32 {
        use vcc_ipc::msgs::FaultReasons as F;
        match self {
            Reason::FeaturesStale => F::FEATURES_STALE,
            Reason::FeaturesInvalid | Reason::StereoMismatch => F::FEATURES_INVALID,
            Reason::JointStateStale => F::JOINT_STATE_STALE,
            Reason::JointStateInvalid => F::JOINT_STATE_INVALID,
            Reason::NearSingular => F::SINGULAR,
            Reason::OverrunLimit => F::OVERRUN_LIMIT,
            Reason::LimitViolated
            | Reason::PositionLimit
            | Reason::JointJump
            | Reason::OverAcceleration
            | Reason::OverTorque
            | Reason::NonFiniteOutput => F::LIMIT,
            _ => 0,
        }
    }
}

/// Thresholds of the state machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyLimits {
    /// Stale when no new valid frame for more than this many cycles.
    pub feature_stale_cycles: u64,
    /// Stale when no new valid joint state for more than this many cycles.
    pub joint_stale_cycles: u64,
    /// Fresh valid frames in a row needed to leave Holding.
    pub recovery_frames: u32,
    /// Enter Holding above this conditioning.
    pub cond_enter: f64,
    /// Leave Holding only below this conditioning.
    pub cond_exit: f64,
    /// Fault after more than this many consecutive overruns.
    pub max_consecutive_overruns: u32,
}

impl SafetyLimits {
    /// The limits of a configuration.
    pub fn from_config(c: &crate::config::Config) -> Self {
        Self {
            feature_stale_cycles: c.feature_stale_cycles(),
            joint_stale_cycles: u64::from(c.safety.joint_state_stale_cycles),
            recovery_frames: c.safety.recovery_frames,
            cond_enter: c.safety.cond_enter,
            cond_exit: c.safety.cond_exit,
            max_consecutive_overruns: c.safety.max_consecutive_overruns,
        }
    }
}

/// What one cycle observed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// A new valid frame was accepted this cycle.
    pub features_new: bool,
    /// A frame was rejected this cycle, and why (a frame read after its age limit,
    /// [`RejectCause::Stale`], holds as `features_stale`, an inconsistent one,
    /// [`RejectCause::StereoMismatch`], as `stereo_mismatch`, a repeat
    /// ([`RejectCause::is_repeat`]) not at all; any other cause as `features_invalid`).
    pub features_rejected: Option<RejectCause>,
    /// Cycles since the last valid frame (`u64::MAX` = never).
    pub cycles_since_features: u64,
    /// A joint state was rejected this cycle, and why (stale: `joint_state_stale`, a repeat:
    /// nothing, otherwise `joint_state_invalid`).
    pub joint_rejected: Option<RejectCause>,
    /// Cycles since the last valid joint state (`u64::MAX` = never).
    pub cycles_since_joint: u64,
    /// `max(cond J, cond J_X)` of the last control evaluation (`None` = not evaluated; infinity
    /// = the law reported a singularity).
    pub conditioning: Option<f64>,
    /// Current run of consecutive overruns.
    pub consecutive_overruns: u32,
    /// A joint-state limit fault measured this cycle ([`Reason::LimitViolated`],
    /// [`Reason::PositionLimit`], [`Reason::JointJump`], [`Reason::OverAcceleration`],
    /// [`Reason::OverTorque`]; other reasons are ignored).
    pub joint_fault: Option<Reason>,
    /// The last controller output was non-finite.
    pub non_finite_output: bool,
}

impl Observation {
    /// Nothing seen yet, nothing wrong.
    pub const NONE: Observation = Observation {
        features_new: false,
        features_rejected: None,
        cycles_since_features: u64::MAX,
        joint_rejected: None,
        cycles_since_joint: u64::MAX,
        conditioning: None,
        consecutive_overruns: 0,
        joint_fault: None,
        non_finite_output: false,
    };
}

/// One transition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// From.
    pub from: State,
    /// To.
    pub to: State,
    /// Why.
    pub reason: Reason,
}

/// The state machine with its counters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Supervisor {
    limits: SafetyLimits,
    state: State,
    good_frames: u32,
    /// Transitions per `(from, to)`.
    counts: [[u64; 4]; 4],
    /// Transitions per reason.
    reasons: [u64; Reason::ALL.len()],
    /// The latched fault's reason.
    fault: Option<Reason>,
    /// Fault bits of the current Holding/Fault reasons, or of the wait reason in Waiting.
    fault_bits: u32,
    /// Why Waiting has not left for Servoing (`None` outside Waiting or before the first step).
    wait_reason: Option<Reason>,
    /// The hold reason of the last rejected frame and the cycles since (cleared by a valid
    /// frame): why Waiting waits while no frame has ever been valid.
    feature_reject: Option<(Reason, u64)>,
    /// The same for joint states.
    joint_reject: Option<(Reason, u64)>,
}

impl Supervisor {
    /// A supervisor in `Waiting`.
    pub fn new(limits: SafetyLimits) -> Self {
        Self {
            limits,
            state: State::Waiting,
            good_frames: 0,
            counts: [[0; 4]; 4],
            reasons: [0; Reason::ALL.len()],
            fault: None,
            fault_bits: 0,
            wait_reason: None,
            feature_reject: None,
            joint_reject: None,
        }
    }

    /// Why the supervisor is still Waiting after its last step: no frame or joint state yet
    /// ([`Reason::FeaturesStale`], [`Reason::JointStateStale`]), the last input rejected, or the
    /// conditioning above `cond_enter` ([`Reason::NearSingular`]). `None` outside Waiting.
    pub fn wait_reason(&self) -> Option<Reason> {
        self.wait_reason
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// The latched fault's reason.
    pub fn fault(&self) -> Option<Reason> {
        self.fault
    }

    /// [`vcc_ipc::msgs::FaultReasons`] bits of the reason for the current Holding or Fault.
    pub fn fault_bits(&self) -> u32 {
        self.fault_bits
    }

    /// Transitions from `from` to `to`.
    pub fn count(&self, from: State, to: State) -> u64 {
        self.counts[from.index()][to.index()]
    }

    /// Transitions for `reason`.
    pub fn reason_count(&self, reason: Reason) -> u64 {
        self.reasons[reason.index()]
    }

    /// All transitions.
    pub fn total_transitions(&self) -> u64 {
        self.reasons.iter().sum()
    }

    /// Fresh valid frames counted towards recovery.
    pub fn good_frames(&self) -> u32 {
        self.good_frames
    }

    fn go(&mut self, to: State, reason: Reason) -> Transition {
        let t = Transition {
            from: self.state,
            to,
            reason,
        };
        self.counts[self.state.index()][to.index()] += 1;
        self.reasons[reason.index()] += 1;
        self.state = to;
        self.good_frames = 0;
        self.fault_bits = reason.fault_bit();
        self.wait_reason = None;
        if to == State::Fault {
            self.fault = Some(reason);
        }
        t
    }

    /// The first fault condition of an observation.
    fn fault_condition(&self, o: &Observation) -> Option<Reason> {
        if o.non_finite_output {
            Some(Reason::NonFiniteOutput)
        } else if let Some(r) = o.joint_fault.filter(|r| r.is_fault()) {
            Some(r)
        } else if o.consecutive_overruns > self.limits.max_consecutive_overruns {
            Some(Reason::OverrunLimit)
        } else {
            None
        }
    }

    /// The hold reason of a rejected frame (`None` for a repeat).
    fn features_reason(cause: RejectCause) -> Option<Reason> {
        match cause {
            c if c.is_repeat() => None,
            RejectCause::Stale => Some(Reason::FeaturesStale),
            RejectCause::StereoMismatch => Some(Reason::StereoMismatch),
            _ => Some(Reason::FeaturesInvalid),
        }
    }

    /// The hold reason of a rejected joint state (`None` for a repeat).
    fn joint_reason(cause: RejectCause) -> Option<Reason> {
        match cause {
            c if c.is_repeat() => None,
            RejectCause::Stale => Some(Reason::JointStateStale),
            _ => Some(Reason::JointStateInvalid),
        }
    }

    /// The first hold condition; `cond_limit` is `cond_enter` or `cond_exit` (hysteresis).
    fn hold_condition(&self, o: &Observation, cond_limit: f64) -> Option<Reason> {
        if let Some(r) = o.features_rejected.and_then(Self::features_reason) {
            Some(r)
        } else if o.cycles_since_features > self.limits.feature_stale_cycles {
            Some(Reason::FeaturesStale)
        } else if let Some(r) = o.joint_rejected.and_then(Self::joint_reason) {
            Some(r)
        } else if o.cycles_since_joint > self.limits.joint_stale_cycles {
            Some(Reason::JointStateStale)
        } else if o.conditioning.is_some_and(|c| !(c <= cond_limit)) {
            Some(Reason::NearSingular)
        } else {
            None
        }
    }

    /// Keeps the reason of the last rejected input and the cycles since (see `feature_reject`).
    fn note_rejections(&mut self, o: &Observation) {
        let note = |last: &mut Option<(Reason, u64)>, now: Option<Reason>, valid: bool| {
            *last = match (now, *last) {
                (Some(r), _) => Some((r, 0)),
                _ if valid => None,
                (None, Some((r, n))) => Some((r, n.saturating_add(1))),
                (None, None) => None,
            };
        };
        note(
            &mut self.feature_reject,
            o.features_rejected.and_then(Self::features_reason),
            o.features_new,
        );
        note(
            &mut self.joint_reject,
            o.joint_rejected.and_then(Self::joint_reason),
            o.cycles_since_joint == 0,
        );
    }

    /// Advances by one cycle; returns the transition, if any.
    pub fn step(&mut self, o: &Observation) -> Option<Transition> {
        self.note_rejections(o);
        if self.state == State::Fault {
            return None;
        }
        if let Some(r) = self.fault_condition(o) {
            return Some(self.go(State::Fault, r));
        }
        match self.state {
            State::Waiting => {
                // Before the first valid input: the reason of the last rejected one while it is
                // recent (within the staleness limit), so that the reason does not alternate
                // between "rejected" and "none yet" from one frame to the next.
                let recent = |r: Option<(Reason, u64)>, limit: u64| {
                    r.filter(|(_, n)| *n <= limit).map(|(r, _)| r)
                };
                let reason = if o.cycles_since_features == u64::MAX {
                    recent(self.feature_reject, self.limits.feature_stale_cycles)
                        .or(Some(Reason::FeaturesStale))
                } else if o.cycles_since_joint == u64::MAX {
                    recent(self.joint_reject, self.limits.joint_stale_cycles)
                        .or(Some(Reason::JointStateStale))
                } else {
                    self.hold_condition(o, self.limits.cond_enter)
                };
                self.wait_reason = reason;
                self.fault_bits = reason.map_or(0, Reason::fault_bit);
                reason
                    .is_none()
                    .then(|| self.go(State::Servoing, Reason::InputsReady))
            }
            State::Servoing => self
                .hold_condition(o, self.limits.cond_enter)
                .map(|r| self.go(State::Holding, r)),
            State::Holding => {
                if let Some(r) = self.hold_condition(o, self.limits.cond_exit) {
                    self.good_frames = 0;
                    self.fault_bits = r.fault_bit();
                    None
                } else {
                    if o.features_new {
                        self.good_frames += 1;
                    }
                    (self.good_frames >= self.limits.recovery_frames)
                        .then(|| self.go(State::Servoing, Reason::Recovered))
                }
            }
            State::Fault => None,
        }
    }

    /// Clears a latched fault (an explicit operator action): Fault -> Waiting.
    pub fn reset_fault(&mut self) -> Option<Transition> {
        (self.state == State::Fault).then(|| {
            let t = self.go(State::Waiting, Reason::FaultReset);
            self.fault = None;
            t
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIM: SafetyLimits = SafetyLimits {
        feature_stale_cycles: 84,
        joint_stale_cycles: 20,
        recovery_frames: 3,
        cond_enter: 500.0,
        cond_exit: 300.0,
        max_consecutive_overruns: 20,
    };

    fn good() -> Observation {
        Observation {
            features_new: true,
            cycles_since_features: 0,
            cycles_since_joint: 0,
            conditioning: Some(50.0),
            ..Observation::NONE
        }
    }

    fn servoing() -> Supervisor {
        let mut s = Supervisor::new(LIM);
        assert_eq!(s.step(&good()).map(|t| t.reason), Some(Reason::InputsReady));
        assert_eq!(s.state(), State::Servoing);
        s
    }

    #[test]
    fn waits_until_both_inputs_arrive() {
        let mut s = Supervisor::new(LIM);
        assert_eq!(s.step(&Observation::NONE), None);
        assert_eq!(s.wait_reason(), Some(Reason::FeaturesStale));
        let only_features = Observation {
            cycles_since_joint: u64::MAX,
            ..good()
        };
        assert_eq!(s.step(&only_features), None);
        assert_eq!(s.wait_reason(), Some(Reason::JointStateStale));
        assert_eq!(s.fault_bits(), Reason::JointStateStale.fault_bit());
        let only_joints = Observation {
            cycles_since_features: u64::MAX,
            ..good()
        };
        assert_eq!(s.step(&only_joints), None);
        assert_eq!(s.wait_reason(), Some(Reason::FeaturesStale));
        // Both, but near-singular: still waiting, and it says why.
        let singular = Observation {
            conditioning: Some(1e4),
            ..good()
        };
        assert_eq!(s.step(&singular), None);
        assert_eq!(s.state(), State::Waiting);
        assert_eq!(s.wait_reason(), Some(Reason::NearSingular));
        assert_eq!(s.fault_bits(), Reason::NearSingular.fault_bit());
        let t = s.step(&good()).unwrap();
        assert_eq!(s.wait_reason(), None);
        assert_eq!((t.from, t.to), (State::Waiting, State::Servoing));
        assert_eq!(s.count(State::Waiting, State::Servoing), 1);
    }

    #[test]
    fn every_hold_reason() {
        let cases = [
            (
                Observation {
                    features_rejected: Some(RejectCause::NonFinite),
                    ..good()
                },
                Reason::FeaturesInvalid,
            ),
            (
                Observation {
                    features_new: false,
                    cycles_since_features: 85,
                    ..good()
                },
                Reason::FeaturesStale,
            ),
            (
                Observation {
                    joint_rejected: Some(RejectCause::OutOfRange),
                    ..good()
                },
                Reason::JointStateInvalid,
            ),
            (
                Observation {
                    cycles_since_joint: 21,
                    ..good()
                },
                Reason::JointStateStale,
            ),
            // A sample read after its age limit is a stale input, not an invalid one.
            (
                Observation {
                    features_new: false,
                    features_rejected: Some(RejectCause::Stale),
                    ..good()
                },
                Reason::FeaturesStale,
            ),
            (
                Observation {
                    joint_rejected: Some(RejectCause::Stale),
                    ..good()
                },
                Reason::JointStateStale,
            ),
            (
                Observation {
                    features_rejected: Some(RejectCause::Unusable),
                    ..good()
                },
                Reason::FeaturesInvalid,
            ),
            (
                Observation {
                    features_new: false,
                    features_rejected: Some(RejectCause::StereoMismatch),
                    ..good()
                },
                Reason::StereoMismatch,
            ),
            (
                Observation {
                    conditioning: Some(501.0),
                    ..good()
                },
                Reason::NearSingular,
            ),
            (
                Observation {
                    conditioning: Some(f64::INFINITY),
                    ..good()
                },
                Reason::NearSingular,
            ),
            (
                Observation {
                    conditioning: Some(f64::NAN),
                    ..good()
                },
                Reason::NearSingular,
            ),
        ];
        for (o, r) in cases {
            let mut s = servoing();
            let t = s.step(&o).unwrap();
            assert_eq!(
                (t.from, t.to, t.reason),
                (State::Servoing, State::Holding, r)
            );
            assert_eq!(s.reason_count(r), 1);
            assert_ne!(s.fault_bits(), 0);
        }
    }

    #[test]
    fn limits_are_exclusive() {
        let mut s = servoing();
        let at_limit = Observation {
            features_new: false,
            cycles_since_features: 84,
            cycles_since_joint: 20,
            conditioning: Some(500.0),
            consecutive_overruns: 20,
            ..good()
        };
        assert_eq!(s.step(&at_limit), None);
        assert_eq!(s.state(), State::Servoing);
    }

    #[test]
    fn recovery_needs_m_fresh_frames_in_a_row() {
        let mut s = servoing();
        s.step(&Observation {
            features_rejected: Some(RejectCause::NonFinite),
            ..good()
        });
        assert_eq!(s.state(), State::Holding);
        let between = Observation {
            features_new: false,
            cycles_since_features: 10,
            ..good()
        };
        s.step(&good());
        s.step(&between);
        s.step(&good());
        assert_eq!(s.good_frames(), 2);
        // A bad frame restarts the count.
        assert_eq!(
            s.step(&Observation {
                features_rejected: Some(RejectCause::NonFinite),
                ..good()
            }),
            None
        );
        assert_eq!(s.good_frames(), 0);
        s.step(&good());
        s.step(&good());
        assert_eq!(s.state(), State::Holding);
        let t = s.step(&good()).unwrap();
        assert_eq!(
            (t.from, t.to, t.reason),
            (State::Holding, State::Servoing, Reason::Recovered)
        );
        assert_eq!(s.count(State::Holding, State::Servoing), 1);
        assert_eq!(s.count(State::Servoing, State::Holding), 1);
    }

    #[test]
    fn conditioning_hysteresis() {
        let mut s = servoing();
        s.step(&Observation {
            conditioning: Some(600.0),
            ..good()
        });
        assert_eq!(s.state(), State::Holding);
        // Below cond_enter but above cond_exit: no recovery however many frames.
        for _ in 0..10 {
            assert_eq!(
                s.step(&Observation {
                    conditioning: Some(400.0),
                    ..good()
                }),
                None
            );
        }
        assert_eq!(s.state(), State::Holding);
        for _ in 0..2 {
            s.step(&Observation {
                conditioning: Some(299.0),
                ..good()
            });
        }
        let t = s
            .step(&Observation {
                conditioning: Some(299.0),
                ..good()
            })
            .unwrap();
        assert_eq!(t.to, State::Servoing);
        // Back in Servoing, 400 is fine again.
        assert_eq!(
            s.step(&Observation {
                conditioning: Some(400.0),
                ..good()
            }),
            None
        );
    }

    #[test]
    fn faults_latch_from_every_state() {
        let faults = [
            (
                Observation {
                    consecutive_overruns: 21,
                    ..good()
                },
                Reason::OverrunLimit,
            ),
            (
                Observation {
                    joint_fault: Some(Reason::LimitViolated),
                    ..good()
                },
                Reason::LimitViolated,
            ),
            (
                Observation {
                    joint_fault: Some(Reason::PositionLimit),
                    ..good()
                },
                Reason::PositionLimit,
            ),
            (
                Observation {
                    joint_fault: Some(Reason::JointJump),
                    ..good()
                },
                Reason::JointJump,
            ),
            (
                Observation {
                    joint_fault: Some(Reason::OverAcceleration),
                    ..good()
                },
                Reason::OverAcceleration,
            ),
            (
                Observation {
                    joint_fault: Some(Reason::OverTorque),
                    ..good()
                },
                Reason::OverTorque,
            ),
            (
                Observation {
                    non_finite_output: true,
                    ..good()
                },
                Reason::NonFiniteOutput,
            ),
        ];
        for (o, r) in faults {
            for start in [State::Waiting, State::Servoing, State::Holding] {
                let mut s = Supervisor::new(LIM);
                if start != State::Waiting {
                    s.step(&good());
                }
                if start == State::Holding {
                    s.step(&Observation {
                        features_rejected: Some(RejectCause::NonFinite),
                        ..good()
                    });
                }
                assert_eq!(s.state(), start);
                let t = s.step(&o).unwrap();
                assert_eq!((t.from, t.to, t.reason), (start, State::Fault, r));
                assert_eq!(s.fault(), Some(r));
                // Latched: good inputs do not leave Fault.
                for _ in 0..100 {
                    assert_eq!(s.step(&good()), None);
                }
                assert_eq!(s.state(), State::Fault);
                assert_eq!(s.count(start, State::Fault), 1);
                let t = s.reset_fault().unwrap();
                assert_eq!((t.to, t.reason), (State::Waiting, Reason::FaultReset));
                assert_eq!(s.fault(), None);
                assert_eq!(s.reset_fault(), None);
            }
        }
    }

    #[test]
    fn counters_add_up() {
        let mut s = servoing();
        for _ in 0..5 {
            s.step(&Observation {
                cycles_since_joint: 100,
                ..good()
            });
            for _ in 0..3 {
                s.step(&good());
            }
        }
        assert_eq!(s.count(State::Servoing, State::Holding), 5);
        assert_eq!(s.count(State::Holding, State::Servoing), 5);
        assert_eq!(s.reason_count(Reason::JointStateStale), 5);
        assert_eq!(s.reason_count(Reason::Recovered), 5);
        assert_eq!(s.total_transitions(), 11);
    }

    #[test]
    fn repeats_hold_nothing_only_staleness_does() {
        for cause in [RejectCause::Duplicate, RejectCause::Sequence] {
            let mut s = servoing();
            // A duplicated frame (or joint state) between good ones: no transition.
            let dup = Observation {
                features_new: false,
                features_rejected: Some(cause),
                cycles_since_features: 1,
                ..good()
            };
            assert_eq!(s.step(&dup), None, "{cause:?}");
            let dup_joint = Observation {
                joint_rejected: Some(cause),
                cycles_since_joint: 1,
                ..good()
            };
            assert_eq!(s.step(&dup_joint), None, "{cause:?}");
            assert_eq!(s.state(), State::Servoing);
            // Repeats only: the stream is stale once no new frame came for the limit.
            let stale = Observation {
                cycles_since_features: LIM.feature_stale_cycles + 1,
                ..dup
            };
            assert_eq!(
                s.step(&stale).map(|t| t.reason),
                Some(Reason::FeaturesStale)
            );
            // In Holding a repeat does not restart the recovery count.
            s.step(&good());
            assert_eq!(s.good_frames(), 1);
            s.step(&dup);
            assert_eq!(s.good_frames(), 1, "{cause:?}");
            // In Waiting it is reported as "no frame yet".
            let mut w = Supervisor::new(LIM);
            w.step(&Observation {
                cycles_since_features: u64::MAX,
                ..dup
            });
            assert_eq!(w.wait_reason(), Some(Reason::FeaturesStale));
        }
    }

    #[test]
    fn inconsistent_frames_wait_and_hold_as_stereo_mismatch() {
        let mut w = Supervisor::new(LIM);
        let bad = Observation {
            features_new: false,
            features_rejected: Some(RejectCause::StereoMismatch),
            cycles_since_features: u64::MAX,
            ..good()
        };
        // One inconsistent frame every 33 cycles: the wait reason stays `stereo_mismatch`
        // between them (it does not alternate with "no frame yet").
        let between = Observation {
            features_rejected: None,
            ..bad
        };
        for k in 0..330 {
            let o = if k % 33 == 0 { bad } else { between };
            assert_eq!(w.step(&o), None);
            assert_eq!(w.wait_reason(), Some(Reason::StereoMismatch), "{k}");
        }
        assert_eq!(w.state(), State::Waiting);
        assert_eq!(
            w.fault_bits(),
            vcc_ipc::msgs::FaultReasons::FEATURES_INVALID
        );
        // When the bad frames stop, the reason becomes "no frame" after the staleness limit.
        for _ in 0..LIM.feature_stale_cycles {
            w.step(&between);
        }
        assert_eq!(w.wait_reason(), Some(Reason::FeaturesStale));
    }

    #[test]
    fn reason_names_are_unique_and_faults_are_flagged() {
        for (i, r) in Reason::ALL.iter().enumerate() {
            assert_eq!(r.index(), i);
            for q in &Reason::ALL[..i] {
                assert_ne!(r.name(), q.name());
            }
            if r.is_fault() {
                assert_ne!(r.fault_bit(), 0, "{r:?}");
            }
        }
        // A non-fault reason passed as a joint fault is ignored.
        let mut s = servoing();
        assert_eq!(
            s.step(&Observation {
                joint_fault: Some(Reason::Recovered),
                ..good()
            }),
            None
        );
    }
}
