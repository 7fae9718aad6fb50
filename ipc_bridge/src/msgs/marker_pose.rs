//! [`MarkerPose`]: the true marker pose, published by the simulators only.

use super::Message;
use crate::services::ServiceKind;
use iceoryx2::prelude::ZeroCopySend;

/// The true pose of the marker in frame 0 (`vcc.MarkerPose.v1`, 112 bytes, align 8). Published
/// on a simulation-only service by `vcc sim-robot`; `vcc sim-camera` projects it.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("vcc.MarkerPose.v1")]
pub struct MarkerPose {
    /// Time the pose holds at, ns, `CLOCK_MONOTONIC`.
    pub t_ns: u64,
    /// Sequence number, +1 per sample.
    pub seq: u64,
    /// Marker centre o in frame 0, m.
    pub position: [f64; 3],
    /// `R_0o` (columns = marker axes in frame 0), row-major.
    pub rotation: [[f64; 3]; 3],
}

impl Message for MarkerPose {
    const SERVICE: ServiceKind = ServiceKind::MarkerPose;
    const TYPE_NAME: &'static str = "vcc.MarkerPose.v1";
    fn seq(&self) -> u64 {
        self.seq
    }
    fn t_ns(&self) -> u64 {
        self.t_ns
    }
}
