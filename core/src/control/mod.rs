//! Robot visual servoing (docs/method.md §7; paper Sec V, eqs 17-20): the visual chain
//! `J_s = J_img Ad J(q)` with the marker lever arm and its guarded inverse ([`visual_chain`]),
//! the adaptive second-order sliding-mode controller with torque or velocity output ([`smc`]),
//! the kinematic joint-velocity law ([`kinematic`]), the classical 16-feature law in joint space
//! ([`classical`]), the one list of controllers and their factory ([`registry`]), and a joint-velocity PI with gravity
//! feed-forward that lets a torque-controlled arm follow velocity commands ([`joint_pi`]).
//!
//! Units: px and rad for the visual error, px/s and rad/s for visual velocities, rad, rad/s and
//! rad/s^2 for the joints, N m for torques. Everything is fixed-size; nothing allocates or panics,
//! and every output is finite (an error is returned instead).

pub mod classical;
pub mod joint_pi;
pub mod kinematic;
pub mod redundant;
pub mod registry;
pub mod smc;
pub mod visual_chain;

pub use classical::{ClassicalJointDiagnostics, ClassicalJointLaw};
pub use joint_pi::JointVelocityPi;
pub use kinematic::{KinematicDiagnostics, KinematicLaw};
pub use registry::{ControlInputs, Controller, ControllerGains, ControllerKind};
pub use smc::{
    Command, DEFAULT_GAMMA, OutputMode, SignMode, SmcConfig, SmcController, SmcDiagnostics,
    SmcInputs, SmcState, gamma_diag, project_signs,
};
pub use visual_chain::{
    ChainOptions, Guard, JDOT_STEP, JsFactor, MarkerMount, VisualChain, VisualMeasurement,
    VisualReference,
};
