//! The loop's controller and goal from its configuration: the gains of `[controller]` and
//! `[limits]` handed to the one controller registry of `vcc-core`
//! ([`vcc_core::control::registry`]), and the configuration's `[goal]` as a marker pose, its
//! desired corner view and (where the VCC model can see it) its visual reference.

use vcc_core::control::{
    Controller, ControllerGains, ControllerKind, SmcConfig, VisualChain, VisualReference,
};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::pose::Pose;
use vcc_core::so3::exp;
use vcc_core::{Vec3, Vec6};

use crate::config::Config;
use crate::target::reference_of_pose;

/// A servo goal: the marker pose, the corner pixels it gives in both cameras (the classical
/// law's `s_d`) and the VCC reference (`None` if the pose is not valid for the VCC model:
/// behind the virtual camera or beyond the validity checks; only the classical law can servo
/// to such a goal).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    /// The marker pose `T_0o` (frame 0, m).
    pub pose: Pose,
    /// The desired corner pixels (distorted, as the cameras see them), px.
    pub desired: StereoObservation,
    /// The VCC visual reference.
    pub reference: Option<VisualReference>,
    /// Why the VCC reference could not be formed, if it could not.
    pub vcc_error: Option<vcc_core::Error>,
}

impl Goal {
    /// The goal of a marker pose for `chain` (its rig and VCC model) and `marker`. Errors: a
    /// corner behind a camera (the projection's error).
    pub fn of_pose(
        chain: &VisualChain,
        marker: &SquareMarker,
        pose: Pose,
    ) -> Result<Self, vcc_core::Error> {
        let desired = StereoObservation::project(chain.model().rig(), marker, &pose.t, &pose.r)?;
        let vcc = chain
            .model()
            .marker_features(&desired)
            .and_then(|f| chain.model().check_marker(&f).map(|_| ()))
            .and_then(|()| reference_of_pose(chain, &pose));
        let (reference, vcc_error) = match vcc {
            Ok(r) => (Some(r), None),
            Err(e) => (None, Some(e)),
        };
        Ok(Self {
            pose,
            desired,
            reference,
            vcc_error,
        })
    }
}

/// The configuration's goal marker pose (relative to the marker pose at `robot.q_ref`, in its
/// axes) and its goal (see [`Goal`]), with the controller's model.
pub fn goal(cfg: &Config, chain: &VisualChain) -> Result<Goal, vcc_core::Error> {
    Goal::of_pose(chain, &cfg.marker.marker(), goal_pose(cfg, chain)?)
}

/// The goal marker pose of the configuration (frame 0): `p = p_ref + R_ref offset_m`,
/// `R = R_ref exp(rotvec)` with `(p_ref, R_ref)` the marker pose at `robot.q_ref`.
pub fn goal_pose(cfg: &Config, chain: &VisualChain) -> Result<Pose, vcc_core::Error> {
    let start = chain.marker_pose(&Vec6::from(cfg.robot.q_ref))?;
    let dp = Vec3::from(cfg.goal.offset_m);
    let rot = Vec3::from(cfg.goal.rotvec_deg).map(f64::to_radians);
    Pose::new(start.r * exp(&rot), start.t + start.r * dp)
}

/// The gains and limits of the configuration, as the registry takes them.
pub fn gains(cfg: &Config) -> ControllerGains {
    ControllerGains {
        k_p: Vec6::from(cfg.controller.k_p),
        speed_limit: Vec6::from(cfg.limits.velocity.six()),
        torque_limit: Vec6::from(cfg.limits.torque.six()),
        kappa: cfg.controller.kappa,
        adaptation: cfg.controller.adaptation,
    }
}

/// Builds the configured controller on `chain` for `goal`. `smc_base` gives the SMC gains not in
/// the file (the UR5's [`tuned_smc`](vcc_core::robot::ur5::tuned_smc)). A VCC kind needs a goal
/// the VCC model can see: otherwise the error is the reason it cannot.
pub fn build(
    cfg: &Config,
    chain: VisualChain,
    smc_base: SmcConfig,
    goal: &Goal,
) -> Result<Controller, vcc_core::Error> {
    let kind: ControllerKind = cfg.controller.kind;
    if kind.uses_vcc()
        && let Some(e) = goal.vcc_error
    {
        return Err(e);
    }
    Controller::build(kind, chain, smc_base, &gains(cfg), &goal.desired)
}
