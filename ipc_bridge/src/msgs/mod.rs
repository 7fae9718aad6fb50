//! The message types (iceoryx2 payloads) exchanged by the vcc-servo processes.
//!
//! **Rules every type here follows** (so that C, C++, Python/ctypes and Rust agree byte for byte;
//! `tests/layout.rs` checks all four against each other):
//! * `#[repr(C)]`, `#[derive(ZeroCopySend)]`, an explicit versioned iceoryx2 type name
//!   (`vcc.<Type>.v<N>`, also [`Message::TYPE_NAME`]); a changed layout gets a new version, so an
//!   old peer fails to connect with `IncompatibleTypes` instead of misreading bytes.
//! * Only `u32`, `u64`, `i64`, `f64` and arrays of them (and, for image pixels only, arrays of
//!   `MaybeUninit<u8>` whose length is a multiple of 8: [`images`]), ordered so that there is **no implicit
//!   padding**: every byte belongs to a named field (reserved fields pad explicitly). Size is a
//!   multiple of 8, alignment 8.
//! * No `bool` and no Rust `enum` fields: every bit pattern a foreign producer writes is a valid
//!   value of the Rust type, so copying a sample out of shared memory is sound whatever the
//!   producer did. Enumerations travel as `u32` and are decoded (and rejected when unknown) by
//!   [`crate::validate`].
//! * Every payload starts with its timestamp(s) and `seq`: times are `CLOCK_MONOTONIC` in ns
//!   ([`crate::clock::monotonic_ns`], Python `time.monotonic_ns()`, C `clock_gettime`), `seq`
//!   increases by one per published sample of that producer.
//!
//! Units: pixels in px (image coordinates of the distorted, as-imaged picture, x right, y down,
//! origin at the top-left pixel corner as in OpenCV), joint angles rad, speeds rad/s, torques N m,
//! positions m, rotations as row-major 3x3 matrices.

pub mod features;
pub mod images;
pub mod joint;
pub mod layout;
pub mod marker_pose;
mod points;
pub mod status;
pub mod target;

pub use features::StereoFeatures;
pub use images::{
    IMAGE_CAPACITY, IMAGE_MAX_HEIGHT, IMAGE_MAX_WIDTH, ImageHeader, ImagePublisher,
    ImageSubscriber, PixelFormat, StereoImages, TrueCorners,
};
pub use joint::{CommandMode, JointCommand, JointState, first6, head, joint_array};
pub use marker_pose::MarkerPose;
pub use status::{ControllerState, ControllerStatus, FaultReasons};
pub use target::{Target, TargetFrame, TargetKind};

use crate::services::ServiceKind;
use iceoryx2::prelude::ZeroCopySend;

/// Point capacity of [`StereoFeatures`] and [`Target`]: up to 8 left/right point pairs.
pub const MAX_POINTS: usize = 8;

/// The joint count of the 6-joint arms (the UR5 and the other 6-joint models) and of the
/// [`ControllerStatus`] joint arrays.
pub const JOINTS: usize = 6;

/// Joint capacity of [`JointState`] and [`JointCommand`] (the active count is their `joints`
/// field): arms of 1 to 7 joints (the 7-joint Franka Panda).
pub const MAX_JOINTS: usize = 7;

/// A message type of this crate: an iceoryx2 payload with a fixed service, a versioned type name
/// and a sequence number and timestamp.
pub trait Message: ZeroCopySend + Copy + core::fmt::Debug + Default + 'static {
    /// The service that carries this type.
    const SERVICE: ServiceKind;
    /// The iceoryx2 type name (the same string as the `#[type_name]` attribute, the C macro
    /// `VCC_<TYPE>_TYPE_NAME` and the Python classes' `type_name()`).
    const TYPE_NAME: &'static str;
    /// The producer's sequence number.
    fn seq(&self) -> u64;
    /// The message's reference time (ns, `CLOCK_MONOTONIC`): the capture time for
    /// [`StereoFeatures`], the sample time otherwise.
    fn t_ns(&self) -> u64;
}

/// A rotation matrix as the row-major `[[f64; 3]; 3]` that [`Target`] and [`MarkerPose`] carry.
pub fn rotation_rows(r: &vcc_core::Mat3) -> [[f64; 3]; 3] {
    [
        [r.m11, r.m12, r.m13],
        [r.m21, r.m22, r.m23],
        [r.m31, r.m32, r.m33],
    ]
}

/// The matrix of a message's row-major `[[f64; 3]; 3]` rotation (not checked: validate the
/// message first, [`crate::validate::check_rotation`]).
pub fn rotation_matrix(rows: &[[f64; 3]; 3]) -> vcc_core::Mat3 {
    let [[a, b, c], [d, e, f], [g, h, i]] = *rows;
    vcc_core::Mat3::new(a, b, c, d, e, f, g, h, i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotations_travel_row_major_and_round_trip() {
        let r = vcc_core::so3::exp(&vcc_core::Vec3::new(0.3, -0.2, 1.1));
        let rows = rotation_rows(&r);
        for (i, row) in rows.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert_eq!(*v, r[(i, j)]);
            }
        }
        assert_eq!(rotation_matrix(&rows), r);
    }
}
