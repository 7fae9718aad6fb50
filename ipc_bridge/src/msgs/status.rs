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

/// Controller status (`vcc.ControllerStatus.v1`, 168 bytes, align 8), published once per
/// status period by the real-time loop process.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("vcc.ControllerStatus.v1")]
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
}

impl ControllerStatus {
    /// The decoded state, `None` if the wire value is unknown.
    pub fn controller_state(&self) -> Option<ControllerState> {
        ControllerState::from_u32(self.state)
    }
}

impl Message for ControllerStatus {
    const SERVICE: ServiceKind = ServiceKind::ControllerStatus;
    const TYPE_NAME: &'static str = "vcc.ControllerStatus.v1";
    fn seq(&self) -> u64 {
        self.seq
    }
    fn t_ns(&self) -> u64 {
        self.t_ns
    }
}
