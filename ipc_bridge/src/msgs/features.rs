//! [`StereoFeatures`]: the marker points seen by the two cameras in one stereo frame.

use super::{MAX_POINTS, Message};
use crate::services::ServiceKind;
use iceoryx2::prelude::ZeroCopySend;

/// Stereo image features of one frame (`vcc.StereoFeatures.v1`, 296 bytes, align 8).
///
/// Point `i` is the pair `(left[i], right[i])`: the same physical point in both images (for the
/// square marker: corner `c{i+1}`, docs/method.md §9). Only the first `n_points` slots are used and
/// only those whose bit `i` is set in `valid_mask` are valid (an occluded or undetected point has
/// its bit cleared; its coordinates are ignored and should be written as 0).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("vcc.StereoFeatures.v1")]
pub struct StereoFeatures {
    /// Capture (exposure) time of the frame, ns, `CLOCK_MONOTONIC`.
    pub t_capture_ns: u64,
    /// Time the producer published the sample, ns, `CLOCK_MONOTONIC` (`>= t_capture_ns`).
    pub t_publish_ns: u64,
    /// Publication sequence number: +1 per published sample (a gap means lost samples).
    pub seq: u64,
    /// Camera frame counter: +1 per captured frame (a gap means frames the producer dropped).
    pub frame_id: u64,
    /// Number of point slots in use, `<= MAX_POINTS` (8).
    pub n_points: u32,
    /// Bit `i` set = point `i` valid; bits at or above `n_points` must be clear.
    pub valid_mask: u32,
    /// Left-image pixels `(u, v)`, px.
    pub left: [[f64; 2]; MAX_POINTS],
    /// Right-image pixels `(u, v)`, px.
    pub right: [[f64; 2]; MAX_POINTS],
}

super::points::point_methods!(StereoFeatures);

impl Message for StereoFeatures {
    const SERVICE: ServiceKind = ServiceKind::StereoFeatures;
    const TYPE_NAME: &'static str = "vcc.StereoFeatures.v1";
    fn seq(&self) -> u64 {
        self.seq
    }
    fn t_ns(&self) -> u64 {
        self.t_capture_ns
    }
}
