//! [`Target`]: what the controller should servo to.

use super::{MAX_POINTS, Message};
use crate::services::ServiceKind;
use iceoryx2::prelude::ZeroCopySend;

/// Which half of a [`Target`] is meaningful (the `kind` field, a `u32` on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum TargetKind {
    /// A desired visual pose, given as the desired pixels of the marker points in both images
    /// (`n_points`, `valid_mask`, `left`, `right`; what the servo laws are built from: the
    /// desired `X_s` and visual frame follow from them, docs/method.md §2, §4.2).
    Features = 1,
    /// A 3-D goal pose of the marker (`position`, `rotation`, in the frame `frame` names).
    Pose = 2,
}

impl TargetKind {
    /// Decodes a wire value; `None` for an unknown value.
    pub fn from_u32(v: u32) -> Option<Self> {
        [Self::Features, Self::Pose]
            .into_iter()
            .find(|k| *k as u32 == v)
    }
}

/// The frame of a [`TargetKind::Pose`] target (the `frame` field).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum TargetFrame {
    /// Frame 0, the rig reference (docs/method.md §1).
    Rig = 0,
    /// The task frame W of the rig (docs/method.md §1).
    Task = 1,
}

impl TargetFrame {
    /// Decodes a wire value; `None` for an unknown value.
    pub fn from_u32(v: u32) -> Option<Self> {
        [Self::Rig, Self::Task].into_iter().find(|k| *k as u32 == v)
    }
}

/// A servo target (`vcc.Target.v1`, 384 bytes, align 8).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("vcc.Target.v1")]
pub struct Target {
    /// Time the target was set, ns, `CLOCK_MONOTONIC`.
    pub t_ns: u64,
    /// Sequence number, +1 per sample.
    pub seq: u64,
    /// [`TargetKind`] wire value.
    pub kind: u32,
    /// [`TargetFrame`] wire value (used by [`TargetKind::Pose`]; write 0 otherwise).
    pub frame: u32,
    /// Point slots in use (features targets), `<= MAX_POINTS`.
    pub n_points: u32,
    /// Bit `i` set = desired point `i` given.
    pub valid_mask: u32,
    /// Desired left-image pixels `(u, v)`, px.
    pub left: [[f64; 2]; MAX_POINTS],
    /// Desired right-image pixels `(u, v)`, px.
    pub right: [[f64; 2]; MAX_POINTS],
    /// Goal position of the marker centre, m.
    pub position: [f64; 3],
    /// Goal rotation `R_0o` (or `R_Wo`), row-major.
    pub rotation: [[f64; 3]; 3],
}

impl Target {
    /// The decoded kind, `None` if the wire value is unknown.
    pub fn target_kind(&self) -> Option<TargetKind> {
        TargetKind::from_u32(self.kind)
    }
}

super::points::point_methods!(Target);

impl Message for Target {
    const SERVICE: ServiceKind = ServiceKind::Target;
    const TYPE_NAME: &'static str = "vcc.Target.v1";
    fn seq(&self) -> u64 {
        self.seq
    }
    fn t_ns(&self) -> u64 {
        self.t_ns
    }
}
