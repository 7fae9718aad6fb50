//! # vcc-core
//!
//! `no_std`, allocation-free mathematics of the *Virtual Composite Camera* (VCC) model for 6-D
//! image-based visual servoing, the classical stereo IBVS baseline it is compared with, and the
//! kinematic servo laws built on both.
//!
//! Conventions (docs/method.md §1): SI units (m, rad, s) and pixels (px); everything is expressed in
//! **frame 0** (the rig reference, the paper's `0_w`) unless stated. Camera `c` has centre `c_c` and
//! rotation `R_c0` (rows = camera axes in frame 0, x right, y down, z forward), so
//! `p_c = R_c0 (p - c_c)`. Equation tags such as "eq 9" are those of the source paper ("A new
//! method for solving 6D IBVS with Virtual Composite camera model").
//!
//! Nothing in this crate allocates or panics on bad numbers: every fallible function returns
//! [`Error`].
#![no_std]
#![forbid(unsafe_code)]
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

pub mod camera;
pub mod control;
pub mod error;
pub mod features_ls;
pub mod ibvs;
pub mod linalg;
pub mod marker;
pub mod orientation;
pub mod pose;
pub mod rigs;
pub mod robot;
pub mod servo;
pub mod so3;
pub mod vcc;

pub use error::{Error, Result};

/// 2-vector of `f64` (pixels `(u, v)` in px, or normalised image coordinates).
pub type Vec2 = nalgebra::Vector2<f64>;
/// 3-vector of `f64` (a point or a direction; the frame is stated where it is used).
pub type Vec3 = nalgebra::Vector3<f64>;
/// 6-vector of `f64` (a twist `[v; w]` or a visual pose error).
pub type Vec6 = nalgebra::Vector6<f64>;
/// 3x3 matrix of `f64` (a rotation, an intrinsic matrix or a Jacobian).
pub type Mat3 = nalgebra::Matrix3<f64>;
/// 6x6 matrix of `f64`.
pub type Mat6 = nalgebra::Matrix6<f64>;
