//! [`ControllerStatus`]: the controller's state, latched fault reasons, counters and timing.

use super::Message;
use crate::services::ServiceKind;
use iceoryx2::prelude::ZeroCopySend;

/// The controller's state machine (the `state` field, a `u32` on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum ControllerState {
    /// Setting up (ports, memory, scheduling); not commanding.
    Starting = 0,
    /// Ready, waiting for valid inputs or a target; commanding hold.
    Waiting = 1,
    /// Servoing: commands follow the control law.
    Running = 2,
    /// An input is stale or invalid: decelerating / holding until it recovers.
    Holding = 3,
    /// A fault is latched (see `faults`); holding until an explicit reset.
    Fault = 4,
    /// Shut down on request.
    Stopped = 5,
}

impl ControllerState {
    /// All states, in wire-value order.
    pub const ALL: [ControllerState; 6] = [
        Self::Starting,
        Self::Waiting,
        Self::Running,
        Self::Holding,
        Self::Fault,
        Self::Stopped,
    ];

    /// Decodes a wire value; `None` for an unknown value.
    pub fn from_u32(v: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|s| *s as u32 == v)
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Starting => "starting",
            Self::Waiting => "waiting",
            Self::Running => "running",
            Self::Holding => "holding",
            Self::Fault => "fault",
            Self::Stopped => "stopped",
        }
    }
}

/// Fault-reason bits of [`ControllerStatus::faults`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct FaultReasons(pub u32);

impl FaultReasons {
    /// No stereo features within the watchdog limit.
    pub const FEATURES_STALE: u32 = 1 << 0;
    /// No joint state within the watchdog limit.
    pub const JOINT_STATE_STALE: u32 = 1 << 1;
    /// Features rejected by validation.
    pub const FEATURES_INVALID: u32 = 1 << 2;
    /// Joint state rejected by validation.
    pub const JOINT_STATE_INVALID: u32 = 1 << 3;
    /// Too many consecutive missed deadlines.
    pub const OVERRUN_LIMIT: u32 = 1 << 4;
    /// The control law hit a singular or ill-conditioned matrix.
    pub const SINGULAR: u32 = 1 << 5;
    /// A joint position, speed or torque limit would be exceeded.
    pub const LIMIT: u32 = 1 << 6;
    /// Publishing or receiving failed.
    pub const IPC: u32 = 1 << 7;
    /// Real-time setup (memory locking, scheduling) failed.
    pub const RT_SETUP: u32 = 1 << 8;
    /// The target was rejected by validation.
    pub const TARGET_INVALID: u32 = 1 << 9;
    /// All defined bits.
    pub const ALL: u32 = (1 << 10) - 1;

    /// Names of the bits, index = bit number.
    pub const NAMES: [&'static str; 10] = [
        "features_stale",
        "joint_state_stale",
        "features_invalid",
        "joint_state_invalid",
        "overrun_limit",
        "singular",
        "limit",
        "ipc",
        "rt_setup",
        "target_invalid",
    ];

    /// Whether any bit of `mask` is set.
    pub fn contains(self, mask: u32) -> bool {
        self.0 & mask != 0
    }

    /// Names of the set bits, in bit order.
    pub fn names(self) -> impl Iterator<Item = &'static str> {
        Self::NAMES
            .into_iter()
            .enumerate()
            .filter(move |(i, _)| self.0 & (1u32 << i) != 0)
            .map(|(_, n)| n)
    }
}

/// Names of the transition causes ([`ControllerStatus::last_cause`],
/// [`ControllerStatus::wait_cause`]), index = the stable wire code; 0 = none. The real-time
/// loop's `Reason` `i` (its `Reason::ALL` order) travels as `i + 1`.
pub const CAUSE_NAMES: [&str; 17] = [
    "none",
    "inputs_ready",
    "recovered",
    "features_stale",
    "features_invalid",
    "stereo_mismatch",
    "joint_state_stale",
    "joint_state_invalid",
    "near_singular",
    "overrun_limit",
    "limit_violated",
    "position_limit",
    "joint_jump",
    "over_acceleration",
    "over_torque",
    "non_finite_output",
    "fault_reset",
];

/// The name of a transition-cause wire code, `None` if unknown.
pub fn cause_name(code: u32) -> Option<&'static str> {
    CAUSE_NAMES.get(code as usize).copied()
}

/// Names of the controller kinds ([`ControllerStatus::controller`]), index = wire code (the
/// names of `vcc_core::control::ControllerKind`).
pub const CONTROLLER_NAMES: [&str; 4] = ["kinematic", "classical", "smc", "smc-velocity"];

/// Number of rejection causes, the length of the `*_rejects` arrays of [`ControllerStatus`].
pub const REJECT_CAUSES: usize = 10;

/// Names of the rejection causes, index = position in the `*_rejects` arrays (the order and
/// names of [`crate::reject::RejectCause::ALL`]).
pub const REJECT_NAMES: [&str; REJECT_CAUSES] = [
    "non_finite",
    "out_of_range",
    "stale",
    "timestamp",
    "sequence",
    "duplicate",
    "stereo_mismatch",
    "malformed",
    "unusable",
    "other",
];

/// Controller status (`vcc.ControllerStatus.v2`, 808 bytes, align 8), published once per
/// status period by the real-time loop process.
///
/// v2 (issue 14) keeps the 168 bytes of v1 in front and adds what the loop is doing: the last
/// transition and why it waits or holds (cause codes, [`CAUSE_NAMES`]), the visual error, the
/// conditioning, the reference, the last command, a summary of the adaptive controller's
/// parameter estimate, rejections by cause ([`REJECT_NAMES`]) and timing percentiles. A value
/// that does not exist (no frame yet, a controller without an estimate) is NaN.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("vcc.ControllerStatus.v2")]
pub struct ControllerStatus {
    /// Sample time, ns, `CLOCK_MONOTONIC`.
    pub t_ns: u64,
    /// Sequence number, +1 per sample.
    pub seq: u64,
    /// [`ControllerState`] wire value.
    pub state: u32,
    /// Latched [`FaultReasons`] bits.
    pub faults: u32,
    /// Control cycles run.
    pub cycles: u64,
    /// Cycles whose deadline was missed.
    pub overruns: u64,
    /// Current run of consecutive missed deadlines.
    pub consecutive_overruns: u32,
    /// Longest run of consecutive missed deadlines.
    pub max_consecutive_overruns: u32,
    /// Stereo feature samples accepted.
    pub features_accepted: u64,
    /// Stereo feature samples rejected by validation.
    pub features_rejected: u64,
    /// Joint-state samples accepted.
    pub joint_states_accepted: u64,
    /// Joint-state samples rejected by validation.
    pub joint_states_rejected: u64,
    /// Joint commands published.
    pub commands_sent: u64,
    /// Joint commands that could not be published.
    pub commands_failed: u64,
    /// Control period, ns.
    pub period_ns: u64,
    /// Compute time of the last cycle, ns.
    pub compute_last_ns: u64,
    /// Longest compute time, ns.
    pub compute_max_ns: u64,
    /// Wake-up lateness of the last cycle, ns.
    pub lateness_last_ns: u64,
    /// Largest wake-up lateness, ns.
    pub lateness_max_ns: u64,
    /// Age (now - capture time) of the features used by the last cycle, ns.
    pub feature_age_last_ns: u64,
    /// Largest feature age used, ns.
    pub feature_age_max_ns: u64,
    /// `seq` of the last accepted [`super::StereoFeatures`].
    pub last_features_seq: u64,
    /// `seq` of the last accepted [`super::JointState`].
    pub last_joint_state_seq: u64,
    // ---- v2 ----
    /// The controller kind, index into [`CONTROLLER_NAMES`].
    pub controller: u32,
    /// [`super::CommandMode`] wire value of the last command.
    pub command_mode: u32,
    /// Cause of the last state transition ([`CAUSE_NAMES`] code, 0 = none yet).
    pub last_cause: u32,
    /// [`ControllerState`] before the last transition (its `to` state when there was none).
    pub last_from: u32,
    /// [`ControllerState`] after the last transition.
    pub last_to: u32,
    /// Why the controller waits (Waiting) or holds (Holding) or faulted (Fault), a
    /// [`CAUSE_NAMES`] code; 0 while running.
    pub wait_cause: u32,
    /// State transitions so far.
    pub transitions: u64,
    /// The cycle of the last transition.
    pub last_transition_cycle: u64,
    /// `seq` of the [`super::Target`] in force, 0 = the configuration's goal.
    pub target_seq: u64,
    /// `seq` of the last joint command.
    pub command_seq: u64,
    /// The visual error `e = [X_s - X_sd; e_w]` of the held frame against the reference: px
    /// (virtual composite camera image, x, y, disparity-like z), then rad (rotation vector of
    /// `R_s R_sd^T`). NaN without a frame or for the classical law.
    pub e: [f64; 6],
    /// `|e_lin|`, px (the classical law: `|s - s_d|` over its 16 pixel coordinates).
    pub e_lin_px: f64,
    /// `|e_w|`, rad.
    pub e_ang_rad: f64,
    /// `cond(J_X(p_o))` of the held frame (VCC kinds; NaN otherwise).
    pub cond_jx: f64,
    /// `cond(J(q))` of the robot Jacobian at the held joint state.
    pub cond_j: f64,
    /// The conditioning the safety machine watches (`max(cond J, cond J_X)`, infinite when
    /// singular, NaN when not evaluated).
    pub conditioning: f64,
    /// The reference's centre feature `X_sd`, px.
    pub reference_xs: [f64; 3],
    /// The reference's visual frame `R_sd` as a rotation vector, rad.
    pub reference_rotvec: [f64; 3],
    /// The last command's values: N m (torque) or rad/s (velocity); 0 for hold.
    pub command: [f64; 6],
    /// Parameters of the adaptive controller's estimate (72 for the SMC), 0 = no estimate.
    pub theta_count: u32,
    /// Explicit padding, 0.
    pub reserved: u32,
    /// `|Theta_hat - Theta_hat(0)|` (2-norm over the parameters, mixed units).
    pub theta_dev_norm: f64,
    /// `|Theta_hat - Theta_hat(0)| / |Theta_hat(0)|`.
    pub theta_rel_dev: f64,
    /// `max_i |Theta_hat_i - Theta_hat_i(0)|`.
    pub theta_max_abs_dev: f64,
    /// The estimated link masses `m_hat_1..6` (parameters `10 i` of `Theta_hat`), kg.
    pub theta_masses: [f64; 6],
    /// Feature rejections by cause ([`REJECT_NAMES`] order).
    pub feature_rejects: [u64; REJECT_CAUSES],
    /// Joint-state rejections by cause.
    pub joint_state_rejects: [u64; REJECT_CAUSES],
    /// Target rejections by cause.
    pub target_rejects: [u64; REJECT_CAUSES],
    /// Targets accepted.
    pub targets_accepted: u64,
    /// Compute time percentiles since start: p50, ns.
    pub compute_p50_ns: u64,
    /// Compute time p99, ns.
    pub compute_p99_ns: u64,
    /// Compute time p99.9, ns.
    pub compute_p999_ns: u64,
    /// Wake-up lateness p50, ns.
    pub lateness_p50_ns: u64,
    /// Wake-up lateness p99, ns.
    pub lateness_p99_ns: u64,
    /// Wake-up lateness p99.9, ns.
    pub lateness_p999_ns: u64,
    /// Age (status time - sample time) of the newest accepted joint state, ns (`u64::MAX` =
    /// none yet).
    pub joint_state_age_ns: u64,
    /// Cycles since the last accepted frame (`u64::MAX` = none yet).
    pub cycles_since_features: u64,
    /// Cycles since the last accepted joint state (`u64::MAX` = none yet).
    pub cycles_since_joint_state: u64,
}

impl Default for ControllerStatus {
    /// All zero, the measured values NaN and the "none yet" counters `u64::MAX`.
    fn default() -> Self {
        Self {
            t_ns: 0,
            seq: 0,
            state: 0,
            faults: 0,
            cycles: 0,
            overruns: 0,
            consecutive_overruns: 0,
            max_consecutive_overruns: 0,
            features_accepted: 0,
            features_rejected: 0,
            joint_states_accepted: 0,
            joint_states_rejected: 0,
            commands_sent: 0,
            commands_failed: 0,
            period_ns: 0,
            compute_last_ns: 0,
            compute_max_ns: 0,
            lateness_last_ns: 0,
            lateness_max_ns: 0,
            feature_age_last_ns: 0,
            feature_age_max_ns: 0,
            last_features_seq: 0,
            last_joint_state_seq: 0,
            controller: 0,
            command_mode: 0,
            last_cause: 0,
            last_from: 0,
            last_to: 0,
            wait_cause: 0,
            transitions: 0,
            last_transition_cycle: 0,
            target_seq: 0,
            command_seq: 0,
            e: [f64::NAN; 6],
            e_lin_px: f64::NAN,
            e_ang_rad: f64::NAN,
            cond_jx: f64::NAN,
            cond_j: f64::NAN,
            conditioning: f64::NAN,
            reference_xs: [f64::NAN; 3],
            reference_rotvec: [f64::NAN; 3],
            command: [0.0; 6],
            theta_count: 0,
            reserved: 0,
            theta_dev_norm: f64::NAN,
            theta_rel_dev: f64::NAN,
            theta_max_abs_dev: f64::NAN,
            theta_masses: [f64::NAN; 6],
            feature_rejects: [0; REJECT_CAUSES],
            joint_state_rejects: [0; REJECT_CAUSES],
            target_rejects: [0; REJECT_CAUSES],
            targets_accepted: 0,
            compute_p50_ns: 0,
            compute_p99_ns: 0,
            compute_p999_ns: 0,
            lateness_p50_ns: 0,
            lateness_p99_ns: 0,
            lateness_p999_ns: 0,
            joint_state_age_ns: u64::MAX,
            cycles_since_features: u64::MAX,
            cycles_since_joint_state: u64::MAX,
        }
    }
}

impl ControllerStatus {
    /// The decoded state, `None` if the wire value is unknown.
    pub fn controller_state(&self) -> Option<ControllerState> {
        ControllerState::from_u32(self.state)
    }

    /// The state's name (`"unknown"` for an unknown wire value).
    pub fn state_name(&self) -> &'static str {
        self.controller_state()
            .map_or("unknown", ControllerState::name)
    }

    /// The controller kind's name (`"unknown"` for an unknown code).
    pub fn controller_name(&self) -> &'static str {
        CONTROLLER_NAMES
            .get(self.controller as usize)
            .copied()
            .unwrap_or("unknown")
    }

    /// The last transition's cause name (`"unknown"` for an unknown code).
    pub fn last_cause_name(&self) -> &'static str {
        cause_name(self.last_cause).unwrap_or("unknown")
    }

    /// The wait/hold cause name (`"none"` while running, `"unknown"` for an unknown code).
    pub fn wait_cause_name(&self) -> &'static str {
        cause_name(self.wait_cause).unwrap_or("unknown")
    }
}

impl Message for ControllerStatus {
    const SERVICE: ServiceKind = ServiceKind::ControllerStatus;
    const TYPE_NAME: &'static str = "vcc.ControllerStatus.v2";
    fn seq(&self) -> u64 {
        self.seq
    }
    fn t_ns(&self) -> u64 {
        self.t_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reject::RejectCause;

    #[test]
    fn reject_names_follow_the_causes() {
        assert_eq!(RejectCause::ALL.len(), REJECT_CAUSES);
        for (c, n) in RejectCause::ALL.iter().zip(REJECT_NAMES) {
            assert_eq!(c.name(), n);
        }
    }

    #[test]
    fn names_decode_and_unknown_codes_say_so() {
        let s = ControllerStatus {
            state: 2,
            controller: 2,
            last_cause: 1,
            wait_cause: 0,
            ..ControllerStatus::default()
        };
        assert_eq!(
            (
                s.state_name(),
                s.controller_name(),
                s.last_cause_name(),
                s.wait_cause_name()
            ),
            ("running", "smc", "inputs_ready", "none")
        );
        let bad = ControllerStatus {
            state: 9,
            controller: 4,
            last_cause: 17,
            ..s
        };
        assert_eq!(bad.state_name(), "unknown");
        assert_eq!(bad.controller_name(), "unknown");
        assert_eq!(bad.last_cause_name(), "unknown");
    }
}
