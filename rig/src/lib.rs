//! # vcc-rig
//!
//! The user's stereo rig, read from the files they have: rig files in TOML
//! ([`file`](mod@file)) and stereo calibrations written by OpenCV (YAML or XML) or ROS
//! ([`import`]), checked field by field, lengths checked for plausible units ([`units`]), and
//! turned into `vcc-core`'s [`RigSetup`](vcc_core::rigs::RigSetup). `std` only at this edge; it
//! depends on `vcc-core` and the parsers, nothing else, so the real-time process (`vcc-rt`) can
//! read a rig without linking the simulators. The accepted forms of a rig value are
//! [`FORMS`]. The virtual camera is chosen for the rig and the rig checked over its workspace
//! before it servoes by [`tune`].
//!
//! Units and frames follow docs/method.md §1 (m, rad, s, px; everything in frame 0 unless
//! stated).

pub mod error;
pub mod file;
pub mod import;
pub mod tune;
pub mod units;

pub use error::{Error, Result};
pub use file::{RigDocument, VirtualCameraSource, resolve_rig, resolve_rig_document};
pub use import::Calibration;
pub use units::LengthUnit;

/// The accepted forms of a rig value (`--rig` of the `vcc` subcommands, `rig =` of a vcc-rt
/// configuration), as printed by `--help`; [`resolve_rig_document`] reads them.
pub const FORMS: &str = "\
Accepted forms:
  o | a | tripod      a built-in rig (docs/method.md §9; o = the paper's rig O);
                      ./o for a file named like one
  FILE.toml           a rig file (TOML, see configs/o.toml), in metres
  FILE.yml | FILE.yaml | FILE.xml
                      an OpenCV FileStorage (YAML or XML) saved after stereoCalibrate:
                      M1 D1 M2 D2 R T (or cameraMatrix1 distCoeffs1 ...), image size
  opencv:INTRINSICS,EXTRINSICS
                      the intrinsics.yml + extrinsics.yml pair of OpenCV's
                      stereo_calib.cpp (each YAML or XML)
  ros:LEFT.yaml,RIGHT.yaml
                      two ROS camera_info files (left camera first)
Units: lengths are in metres; a baseline outside 1 mm to 5 m (or, in a rig file, a
camera centre beyond 20 m) is refused as implausible. A rig file declares another unit
with units = \"mm\" (or \"cm\") in [extrinsics]. A calibration saved in mm, or one without
an image size, is imported through a rig file that declares it (paths relative to it):
  name = \"bench\"
  [calibration]
  file = \"stereo.yml\"       # or opencv = [\"intrinsics.yml\", \"extrinsics.yml\"]
                            # or ros = [\"left.yaml\", \"right.yaml\"]
  units = \"mm\"              # m (default), cm or mm
  image_size = [1280, 720]  # width, height in px, if the calibration has none";
