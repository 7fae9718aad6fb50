//! # vcc-sim
//!
//! The `std` side of vcc-servo: the object, stereo-camera
//! and robot simulators and the scenarios of docs/method.md §9.
//!
//! Units and frames follow docs/method.md §1 (m, rad, s, px; everything in frame 0 unless stated).

pub mod bench_inputs;
pub mod csv_out;
pub mod diagnostic;
pub mod error;
pub mod map;
pub mod montecarlo;
pub mod outcome;
pub mod plot;
pub(crate) mod plot_common;
pub mod redundant_scenario;
pub mod render;
pub mod scenario;
pub mod stereo_sim;
pub mod ur5;
pub mod ur5_plot;
pub mod ur5_scenario;

pub use error::{Error, Result};
