//! [`JointState`] (robot driver -> controller) and [`JointCommand`] (controller -> robot driver).

use super::{JOINTS, Message};
use crate::services::ServiceKind;
use iceoryx2::prelude::ZeroCopySend;

/// What a [`JointCommand`]'s `values` mean (the `mode` field, a `u32` on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum CommandMode {
    /// Hold the current position (brakes / the driver's own position hold); `values` ignored.
    Hold = 0,
    /// Joint torques, N m.
    Torque = 1,
    /// Joint velocities, rad/s.
    Velocity = 2,
}

impl CommandMode {
    /// All modes, in wire-value order.
    pub const ALL: [CommandMode; 3] = [Self::Hold, Self::Torque, Self::Velocity];

    /// Decodes a wire value; `None` for an unknown value.
    pub fn from_u32(v: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|m| *m as u32 == v)
    }

    /// Lower-case name (`hold`, `torque`, `velocity`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Hold => "hold",
            Self::Torque => "torque",
            Self::Velocity => "velocity",
        }
    }
}

/// Measured joint state (`vcc.JointState.v2`, 184 bytes, align 8).
///
/// v2 (issue 12) added `lease_session`.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("vcc.JointState.v2")]
pub struct JointState {
    /// Sample time, ns, `CLOCK_MONOTONIC`.
    pub t_ns: u64,
    /// Sequence number, +1 per sample.
    pub seq: u64,
    /// Joint angles, rad.
    pub q: [f64; JOINTS],
    /// Joint speeds, rad/s.
    pub qdot: [f64; JOINTS],
    /// Measured (or, in simulation, applied) joint torques, N m.
    pub tau: [f64; JOINTS],
    /// `seq` of the last [`JointCommand`] the driver applied (0 = none yet).
    pub last_command_seq: u64,
    /// The session id of the controller that holds the robot's command lease (0 = none, or a
    /// driver without a lease; [`crate::lease`]). A controller that sees another session here
    /// does not hold the robot.
    pub lease_session: u64,
    /// The [`CommandMode`] the driver is in (wire value).
    pub mode: u32,
    /// Reserved, write 0.
    pub reserved: u32,
}

impl Message for JointState {
    const SERVICE: ServiceKind = ServiceKind::JointState;
    const TYPE_NAME: &'static str = "vcc.JointState.v2";
    fn seq(&self) -> u64 {
        self.seq
    }
    fn t_ns(&self) -> u64 {
        self.t_ns
    }
}

/// A joint command (`vcc.JointCommand.v2`, 96 bytes, align 8).
///
/// v2 (issue 12) added `session`.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("vcc.JointCommand.v2")]
pub struct JointCommand {
    /// Time the command was computed, ns, `CLOCK_MONOTONIC`.
    pub t_ns: u64,
    /// Sequence number, +1 per command.
    pub seq: u64,
    /// The controller instance's session id: random, non-zero, drawn once at its start
    /// ([`crate::lease::new_session_id`]). A robot driver applies only the commands of the
    /// session (and publisher) that holds its lease ([`crate::lease::CommandLease`]).
    pub session: u64,
    /// The controller cycle this command answers (the controller's cycle counter).
    pub cycle: u64,
    /// `seq` of the [`JointState`] that cycle used (0 = none).
    pub state_seq: u64,
    /// [`CommandMode`] wire value.
    pub mode: u32,
    /// Reserved, write 0.
    pub reserved: u32,
    /// Torques (N m) or velocities (rad/s) per joint, as `mode` says; ignored for hold.
    pub values: [f64; JOINTS],
}

impl JointCommand {
    /// The decoded mode, `None` if the wire value is unknown.
    pub fn command_mode(&self) -> Option<CommandMode> {
        CommandMode::from_u32(self.mode)
    }
}

impl Message for JointCommand {
    const SERVICE: ServiceKind = ServiceKind::JointCommand;
    const TYPE_NAME: &'static str = "vcc.JointCommand.v2";
    fn seq(&self) -> u64 {
        self.seq
    }
    fn t_ns(&self) -> u64 {
        self.t_ns
    }
}
