//! [`JointState`] (robot driver -> controller) and [`JointCommand`] (controller -> robot driver).

use super::{MAX_JOINTS, Message};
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

/// Measured joint state (`vcc.JointState.v3`, 208 bytes, align 8).
///
/// v2 (issue 12) added `lease_session`; v3 (issue 15) carries up to [`MAX_JOINTS`] joints with
/// the active count `joints` (entries at and beyond `joints` are 0).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("vcc.JointState.v3")]
pub struct JointState {
    /// Sample time, ns, `CLOCK_MONOTONIC`.
    pub t_ns: u64,
    /// Sequence number, +1 per sample.
    pub seq: u64,
    /// The number of joints of the arm (1..=[`MAX_JOINTS`]): entries `0..joints` of `q`, `qdot`
    /// and `tau` are the joints, base to tip; the rest are 0.
    pub joints: u32,
    /// The [`CommandMode`] the driver is in (wire value).
    pub mode: u32,
    /// Joint angles, rad (prismatic joints: m).
    pub q: [f64; MAX_JOINTS],
    /// Joint speeds, rad/s (prismatic joints: m/s).
    pub qdot: [f64; MAX_JOINTS],
    /// Measured (or, in simulation, applied) joint torques, N m (prismatic joints: N).
    pub tau: [f64; MAX_JOINTS],
    /// `seq` of the last [`JointCommand`] the driver applied (0 = none yet).
    pub last_command_seq: u64,
    /// The session id of the controller that holds the robot's command lease (0 = none, or a
    /// driver without a lease; [`crate::lease`]). A controller that sees another session here
    /// does not hold the robot.
    pub lease_session: u64,
}

impl JointState {
    /// The active joint count as a `usize`, capped at [`MAX_JOINTS`] (a validated state has
    /// `1..=MAX_JOINTS`).
    pub fn active(&self) -> usize {
        (self.joints as usize).min(MAX_JOINTS)
    }
}

impl Message for JointState {
    const SERVICE: ServiceKind = ServiceKind::JointState;
    const TYPE_NAME: &'static str = "vcc.JointState.v3";
    fn seq(&self) -> u64 {
        self.seq
    }
    fn t_ns(&self) -> u64 {
        self.t_ns
    }
}

/// A joint command (`vcc.JointCommand.v3`, 104 bytes, align 8).
///
/// v2 (issue 12) added `session`; v3 (issue 15) carries up to [`MAX_JOINTS`] joints with the
/// active count `joints` (in place of v2's reserved word; entries at and beyond it are 0).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("vcc.JointCommand.v3")]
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
    /// The number of joints commanded (1..=[`MAX_JOINTS`], the arm's joint count): entries
    /// `0..joints` of `values` are the joints, base to tip; the rest are 0.
    pub joints: u32,
    /// Torques (N m) or velocities (rad/s) per joint, as `mode` says; ignored for hold.
    pub values: [f64; MAX_JOINTS],
}

impl JointCommand {
    /// The decoded mode, `None` if the wire value is unknown.
    pub fn command_mode(&self) -> Option<CommandMode> {
        CommandMode::from_u32(self.mode)
    }

    /// The active joint count as a `usize`, capped at [`MAX_JOINTS`].
    pub fn active(&self) -> usize {
        (self.joints as usize).min(MAX_JOINTS)
    }
}

impl Message for JointCommand {
    const SERVICE: ServiceKind = ServiceKind::JointCommand;
    const TYPE_NAME: &'static str = "vcc.JointCommand.v3";
    fn seq(&self) -> u64 {
        self.seq
    }
    fn t_ns(&self) -> u64 {
        self.t_ns
    }
}

/// `v` (at most [`MAX_JOINTS`] values; more are ignored) in a wire array, the rest 0.
pub fn joint_array(v: &[f64]) -> [f64; MAX_JOINTS] {
    let mut a = [0.0; MAX_JOINTS];
    for (d, s) in a.iter_mut().zip(v) {
        *d = *s;
    }
    a
}

/// The first six entries of a wire array (the 6-joint arms' view).
pub fn first6(a: &[f64; MAX_JOINTS]) -> [f64; 6] {
    [a[0], a[1], a[2], a[3], a[4], a[5]]
}

/// The first `n` entries of a wire array (all of it if `n > MAX_JOINTS`): a message's active
/// joints are `head(&msg.q, msg.active())`.
pub fn head(a: &[f64; MAX_JOINTS], n: usize) -> &[f64] {
    a.get(..n).unwrap_or(a)
}
