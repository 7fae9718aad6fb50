//! Inputs of the controller benchmarks, shared by `vcc bench`, `benches/core.rs` and the
//! harness's zero-allocation test: random valid marker observations of rig O and, for
//! the sliding-mode controller, random valid joint states of a UR5 whose flange carries the
//! marker. Everything is generated before any timing; the streams are deterministic in the seed.

use crate::montecarlo::{PoseBox, StudyConfig, acceptable, pose_pair, stream_seed};
use crate::scenario::{ObjectPose, paper_poses};
use vcc_core::control::{
    ChainOptions, MarkerMount, SmcConfig, SmcController, VisualChain, VisualReference,
};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::pose::Pose;
use vcc_core::rigs::{RigSetup, rig_o};
use vcc_core::robot::Chain;
use vcc_core::vcc::{MarkerFeatures, VccModel};
use vcc_core::{Vec3, Vec6};

/// The rig of the benchmarks (the paper's rig O).
pub const RIG: &str = "o";
/// Gain of every kinematic law, 1/s (the paper scenario's).
pub const LAMBDA: f64 = 5.0;
/// Control period of the sliding-mode controller, s (1 kHz).
pub const DT: f64 = 1e-3;
/// The arm's configuration when the marker is at the centre of rig O's workspace, rad
/// (flange horizontal, far from the UR5 singularities; as the UR5 simulator's start).
pub const Q_HOME: [f64; 6] = vcc_core::robot::placement::Q_START;
/// Half-width of the uniform joint perturbation around [`Q_HOME`], rad.
pub const Q_SPREAD: f64 = 0.25;
/// Half-width of the uniform joint velocities, rad/s.
pub const QDOT_SPREAD: f64 = 0.3;
/// Largest `cond(J(q))` of a sampled joint state (below the guard's damping band).
pub const MAX_COND_J: f64 = 1e3;

/// Uniform in `[lo, hi)` from the hash stream `(seed, what, index)`.
pub fn uniform(seed: u64, what: u64, index: u64, lo: f64, hi: f64) -> f64 {
    let h = stream_seed(seed, what, index);
    lo + (hi - lo) * ((h >> 11) as f64 / (1u64 << 53) as f64)
}

/// Rig O, the goal observation of the paper scenario (what every law servoes to) and `n` random
/// valid observations of rig O's Monte Carlo box (docs/method.md §9 acceptance test: both images with
/// a 10 px margin, `D > 0.10` m, facing both cameras).
pub struct KinematicInputs {
    /// Rig O (true = estimated).
    pub setup: RigSetup,
    /// The taught goal.
    pub desired: StereoObservation,
    /// The observations the steps cycle through.
    pub obs: Vec<StereoObservation>,
}

/// [`KinematicInputs`] of `n` observations (`n` even).
pub fn kinematic(n: usize, seed: u64) -> Result<KinematicInputs, String> {
    let setup = rig_o().map_err(|e| e.to_string())?;
    let marker = SquareMarker::default();
    let (_, goal) = paper_poses(&setup);
    let desired = StereoObservation::project(&setup.rig, &marker, &goal.p, &goal.r)
        .map_err(|e| e.to_string())?;
    let pose_box = PoseBox::builtin(RIG).ok_or("no pose box for rig o")?;
    let cfg = StudyConfig::protocol(n.div_ceil(2), seed, pose_box);
    let mut obs = Vec::with_capacity(n + 1);
    for i in 0..n.div_ceil(2) {
        let (a, b) = pose_pair(&setup, &cfg, i).map_err(|e| e.to_string())?;
        for p in [a, b] {
            obs.push(
                StereoObservation::project(&setup.rig, &marker, &p.p, &p.r)
                    .map_err(|e| e.to_string())?,
            );
        }
    }
    obs.truncate(n);
    Ok(KinematicInputs {
        setup,
        desired,
        obs,
    })
}

/// One input of the sliding-mode controller.
#[derive(Debug, Clone, Copy)]
pub struct SmcSample {
    /// The marker's pixels at `q`.
    pub obs: StereoObservation,
    /// Its composite features.
    pub features: MarkerFeatures,
    /// Joint angles, rad.
    pub q: Vec6,
    /// Joint velocities, rad/s.
    pub qdot: Vec6,
}

/// A UR5 carrying the marker in rig O, with the controller and `n` random valid inputs.
pub struct SmcInputs {
    /// The VCC model of rig O.
    pub model: VccModel,
    /// The static reference: the marker's features at [`Q_HOME`].
    pub reference: VisualReference,
    /// The controller with docs/method.md §7's starting gains, torque output, adaptation on and
    /// `Theta_hat(0)` = the nominal model, on the visual chain: rig O, the nominal UR5 with its
    /// base placed so that [`Q_HOME`] puts the marker at the workspace centre facing the cameras,
    /// the default mount and options.
    pub controller: SmcController,
    /// The inputs the steps cycle through: `q` uniform within [`Q_SPREAD`] of [`Q_HOME`] with
    /// `cond(J) <= MAX_COND_J` and the marker passing the docs/method.md §9 acceptance test, `qdot`
    /// uniform within [`QDOT_SPREAD`].
    pub samples: Vec<SmcSample>,
}

fn observe(
    setup: &RigSetup,
    model: &VccModel,
    pose: &Pose,
) -> Option<(StereoObservation, MarkerFeatures)> {
    if !acceptable(
        setup,
        model,
        &ObjectPose {
            p: pose.t,
            r: pose.r,
        },
    ) {
        return None;
    }
    let obs =
        StereoObservation::project(&setup.rig, &SquareMarker::default(), &pose.t, &pose.r).ok()?;
    let features = model.marker_features(&obs).ok()?;
    Some((obs, features))
}

/// [`SmcInputs`] of `n` samples.
pub fn smc(n: usize, seed: u64) -> Result<SmcInputs, String> {
    let err = |e: vcc_core::Error| e.to_string();
    let setup = rig_o().map_err(err)?;
    let model = VccModel::from_setup(&setup).map_err(err)?;
    let robot = Chain::ur5();
    let mount = MarkerMount::default();
    let q_home = Vec6::from(Q_HOME);
    // T_0b = T_0o T_fo^-1 T_b6(q_home)^-1 with the marker at the workspace centre, R_0o = R_0W
    // (it faces both cameras of rig O there).
    let t_0o = Pose::new(setup.world.r, Vec3::zeros()).map_err(err)?;
    let t_fo = Pose::new(mount.rot_fo, mount.r_fo).map_err(err)?;
    let t_b6 = robot.flange(&q_home).map_err(err)?;
    let base = t_0o.compose(&t_fo.inverse()).compose(&t_b6.inverse());
    let chain =
        VisualChain::new(model, robot, base, mount, ChainOptions::default()).map_err(err)?;
    let home = chain.marker_pose(&q_home).map_err(err)?;
    let (_, f_home) = observe(&setup, &model, &home).ok_or("the home pose is not seen")?;
    let reference = VisualReference::from_features(&chain, &f_home).map_err(err)?;
    let theta0 = robot.theta_friction();
    let cfg = SmcConfig::starting(&theta0, robot.limits());
    let controller = SmcController::new(chain, cfg, theta0).map_err(err)?;
    let mut samples = Vec::with_capacity(n);
    let mut draw = 0u64;
    while samples.len() < n {
        if draw > 1000 * n as u64 + 1000 {
            return Err("too few valid joint states around Q_HOME".into());
        }
        let i = draw;
        draw += 1;
        let q = q_home
            + Vec6::from_fn(|j, _| uniform(seed, 101, 8 * i + j as u64, -Q_SPREAD, Q_SPREAD));
        let qdot =
            Vec6::from_fn(|j, _| uniform(seed, 102, 8 * i + j as u64, -QDOT_SPREAD, QDOT_SPREAD));
        if !robot.jacobian_cond(&q).is_ok_and(|c| c <= MAX_COND_J) {
            continue;
        }
        let Ok(pose) = chain.marker_pose(&q) else {
            continue;
        };
        if let Some((obs, features)) = observe(&setup, &model, &pose) {
            samples.push(SmcSample {
                obs,
                features,
                q,
                qdot,
            });
        }
    }
    Ok(SmcInputs {
        model,
        reference,
        controller,
        samples,
    })
}
