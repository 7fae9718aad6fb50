//! Embed the controller in your own loop: the kinematic VCC law of `vcc-core` driving a UR5 seen
//! by rig O, without any process, IPC or simulator. Your loop supplies the corner pixels of both
//! cameras and the joint angles; the controller returns joint velocities.
//!
//! ```sh
//! cargo run --release --example embed_controller
//! ```
//!
//! Here the "camera" is the projection of the marker through the rig and the "arm" integrates
//! the commanded joint velocities (ideal velocity control), at 1 kHz for 4 s.

use vcc_core::control::{
    ChainOptions, ControlInputs, Controller, ControllerGains, ControllerKind, MarkerMount,
    VisualChain, VisualReference,
};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::robot::Chain;
use vcc_core::robot::placement::{Q_START, facing_pose, placement, workspace_centre};
use vcc_core::robot::ur5::tuned_smc;
use vcc_core::vcc::VccModel;
use vcc_core::{Error, Vec6};

/// What a run reached: the largest corner error (px) at the start and at the end.
#[derive(Debug, Clone, Copy)]
pub struct Outcome {
    /// Largest corner error at the start, px.
    pub start_px: f64,
    /// Largest corner error after `ticks` ticks, px.
    pub end_px: f64,
}

/// Runs `kind` for `ticks` ticks of 1 ms from the start pose to a goal 8 cm and some degrees away.
pub fn run(kind: ControllerKind, ticks: usize) -> Result<Outcome, Error> {
    // 1. The rig (here the built-in rig O; a user reads theirs with vcc_rig::resolve_rig) and the
    //    arm placed so that the marker starts facing the cameras.
    let setup = vcc_core::rigs::rig_o()?;
    let mount = MarkerMount::default();
    let start = facing_pose(&setup, &workspace_centre("o", &setup))?;
    let base = placement(&start, &mount)?;
    let chain = VisualChain::new(
        VccModel::from_setup(&setup)?,
        Chain::ur5(),
        base,
        mount,
        ChainOptions::default(),
    )?;
    let marker = SquareMarker::default();
    let view = |q: &Vec6| -> Result<StereoObservation, Error> {
        let pose = chain.marker_pose(q)?;
        StereoObservation::project(&setup.rig, &marker, &pose.t, &pose.r)
    };
    // 2. The goal: the view at another joint configuration (teach by showing).
    let q_goal = Vec6::from(Q_START) + Vec6::new(0.08, -0.05, 0.1, 0.06, -0.07, 0.1);
    let desired = view(&q_goal)?;
    let reference =
        VisualReference::from_features(&chain, &chain.model().marker_features(&desired)?)?;
    // 3. The controller, from the registry.
    let gains = ControllerGains {
        k_p: Vec6::repeat(2.0),
        speed_limit: Vec6::repeat(1.0),
        torque_limit: Vec6::repeat(150.0),
        kappa: None,
        adaptation: true,
    };
    let mut ctrl = Controller::build(kind, chain, tuned_smc(chain.chain()), &gains, &desired)?;
    // 4. Your loop.
    let err = |obs: &StereoObservation| {
        (0..4)
            .map(|i| (obs.left[i] - desired.left[i]).norm())
            .fold(0.0, f64::max)
    };
    let dt = 1e-3;
    let mut q = Vec6::from(Q_START);
    let start_px = err(&view(&q)?);
    for k in 0..ticks {
        let obs = view(&q)?; // your cameras
        let features = chain.model().marker_features(&obs)?; // once per frame
        let (cmd, _cond) = ctrl.step(&ControlInputs {
            features: Some(&features),
            observation: &obs,
            q,
            qdot: Vec6::zeros(),
            reference: Some(&reference),
            t: k as f64 * dt,
            dt,
        })?;
        q += cmd.qdot * dt; // your arm
    }
    Ok(Outcome {
        start_px,
        end_px: err(&view(&q)?),
    })
}

fn main() -> Result<(), Error> {
    for kind in [ControllerKind::Kinematic, ControllerKind::Classical] {
        let o = run(kind, 4000)?;
        println!(
            "{:<10} corner error {:7.2} px -> {:.4} px after 4 s",
            kind.name(),
            o.start_px,
            o.end_px
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_velocity_laws_converge_in_an_embedded_loop() {
        for kind in [ControllerKind::Kinematic, ControllerKind::Classical] {
            let o = run(kind, 4000).unwrap();
            assert!(o.start_px > 10.0, "{kind:?}: {o:?}");
            assert!(o.end_px < 0.05, "{kind:?}: {o:?}");
        }
    }
}
