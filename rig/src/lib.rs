//! # vcc-rig
//!
//! The user's stereo rig, read from the files they have: rig files in TOML ([`file`]) and
//! stereo calibrations written by OpenCV or ROS ([`import`]), checked field by field and turned
//! into `vcc-core`'s [`RigSetup`](vcc_core::rigs::RigSetup); the virtual camera chosen for the rig
//! and the rig checked over its workspace before it servoes ([`tune`]). `std` only at this edge; it depends
//! on `vcc-core` and the parsers, nothing else, so the real-time process (`vcc-rt`) can read a
//! rig without linking the simulators.
//!
//! Units and frames follow docs/method.md §1 (m, rad, s, px; everything in frame 0 unless
//! stated).

pub mod error;
pub mod file;
pub mod import;
pub mod tune;

pub use error::{Error, Result};
pub use file::{RigDocument, VirtualCameraSource, resolve_rig, resolve_rig_document};
