//! [`StereoFeatures`]: the marker points seen by the two cameras in one stereo frame.

use super::{MAX_POINTS, Message};
use crate::services::ServiceKind;
use iceoryx2::prelude::ZeroCopySend;

/// Stereo image features of one frame (`vcc.StereoFeatures.v1`, 296 bytes, align 8).
///
/// Point `i` is the pair `(left[i], right[i])`: the same physical point in both images (for the
/// square marker: corner `c{i+1}`, method.md §9). Only the first `n_points` slots are used and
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

impl StereoFeatures {
    /// Whether slot `i` is in use and valid.
    pub fn is_valid(&self, i: usize) -> bool {
        i < MAX_POINTS && i < self.n_points as usize && self.valid_mask & (1u32 << i) != 0
    }

    /// The pixel pair of slot `i` if it is valid.
    pub fn point(&self, i: usize) -> Option<([f64; 2], [f64; 2])> {
        if self.is_valid(i) {
            Some((*self.left.get(i)?, *self.right.get(i)?))
        } else {
            None
        }
    }

    /// Writes slot `i` (`None` = invalid, coordinates zeroed) and grows `n_points` to cover it.
    /// Slots at or beyond [`MAX_POINTS`] are ignored.
    pub fn set_point(&mut self, i: usize, pair: Option<([f64; 2], [f64; 2])>) {
        let (Some(l), Some(r)) = (self.left.get_mut(i), self.right.get_mut(i)) else {
            return;
        };
        let bit = 1u32 << i;
        match pair {
            Some((pl, pr)) => {
                *l = pl;
                *r = pr;
                self.valid_mask |= bit;
            }
            None => {
                *l = [0.0; 2];
                *r = [0.0; 2];
                self.valid_mask &= !bit;
            }
        }
        // i < MAX_POINTS = 8, so the cast is exact.
        self.n_points = self.n_points.max(i as u32 + 1);
    }
}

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

impl StereoFeatures {
    /// The four marker corners `c1..c4` (slots 0..3) as a [`vcc_core::marker::StereoObservation`].
    /// [`crate::IpcError::PointMissing`] if one of them is not valid. Validate the sample first.
    pub fn to_observation(&self) -> crate::Result<vcc_core::marker::StereoObservation> {
        use vcc_core::Vec2;
        use vcc_core::marker::CORNERS;
        let mut left = [Vec2::zeros(); CORNERS];
        let mut right = [Vec2::zeros(); CORNERS];
        for (i, (l, r)) in left.iter_mut().zip(right.iter_mut()).enumerate() {
            let Some((pl, pr)) = self.point(i) else {
                return Err(crate::IpcError::PointMissing {
                    index: u8::try_from(i).unwrap_or(u8::MAX),
                });
            };
            *l = Vec2::new(pl[0], pl[1]);
            *r = Vec2::new(pr[0], pr[1]);
        }
        Ok(vcc_core::marker::StereoObservation { left, right })
    }

    /// Slots 0..3 from an observation's corners, all valid; `n_points = 4`. Times and counters
    /// are left as they are.
    pub fn set_observation(&mut self, obs: &vcc_core::marker::StereoObservation) {
        for (i, (l, r)) in obs.left.iter().zip(obs.right.iter()).enumerate() {
            self.set_point(i, Some(([l.x, l.y], [r.x, r.y])));
        }
    }
}
