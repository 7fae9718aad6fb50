//! Zero heap allocations over 10,000 `step` calls of the adaptive sliding-mode controller (torque
//! and velocity output) and of the joint-space kinematic law (docs/method.md §7), including error
//! paths. Its own test binary so that `AllocDisabler` is the global allocator, as in
//! `tests/no_alloc.rs`; the `warn_*` features make a violation count instead of abort.

use assert_no_alloc::{AllocDisabler, assert_no_alloc, reset_violation_count, violation_count};
use vcc_core::control::{
    ChainOptions, KinematicLaw, MarkerMount, OutputMode, SmcConfig, SmcController, SmcInputs,
    VisualChain, VisualReference,
};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::pose::Pose;
use vcc_core::rigs::rig_o;
use vcc_core::robot::Chain;
use vcc_core::vcc::{MarkerFeatures, VccModel};
use vcc_core::{Vec3, Vec6};

#[global_allocator]
static A: AllocDisabler = AllocDisabler;

fn q_start() -> Vec6 {
    Vec6::new(0.0, -1.5, 1.55, -0.05, std::f64::consts::FRAC_PI_2, 0.0)
}

#[test]
fn no_controller_allocates_in_step() {
    let s = rig_o().unwrap();
    let ur5 = Chain::ur5();
    let mount = MarkerMount::default();
    let start = Pose::new(s.world.r, Vec3::zeros()).unwrap();
    let t_fo = Pose::new(mount.rot_fo, mount.r_fo).unwrap();
    let base = start
        .compose(&t_fo.inverse())
        .compose(&ur5.flange(&q_start()).unwrap().inverse());
    let c = VisualChain::new(
        VccModel::from_setup(&s).unwrap(),
        ur5,
        base,
        mount,
        ChainOptions::default(),
    )
    .unwrap();
    let feat = |q: &Vec6| -> MarkerFeatures {
        let p = c.marker_pose(q).unwrap();
        let obs = StereoObservation::project(&s.rig, &SquareMarker::default(), &p.t, &p.r).unwrap();
        c.model().marker_features(&obs).unwrap()
    };
    let goal = q_start() + Vec6::new(0.05, -0.04, 0.06, 0.05, -0.05, 0.1);
    let mut reference = VisualReference::from_features(&c, &feat(&goal)).unwrap();
    reference.dw = Vec6::new(3.0, -2.0, 1.0, 0.01, 0.02, -0.01);
    // 100 configurations along a path, and their features
    let path: Vec<(Vec6, MarkerFeatures)> = (0..100)
        .map(|k| {
            let q = q_start() + (goal - q_start()) * (f64::from(k) / 100.0);
            (q, feat(&q))
        })
        .collect();
    let mut bad = path[0].1;
    bad.corners[1].y = f64::NAN;
    let mut singular = q_start();
    singular[4] = 0.0;
    let theta0 = ur5.theta_friction();
    let mut cfg = SmcConfig::starting(&theta0, ur5.limits());
    let torque = SmcController::new(c, cfg, theta0).unwrap();
    cfg.output = OutputMode::Velocity;
    let velocity = SmcController::new(c, cfg, theta0).unwrap();
    for mut ctrl in [torque, velocity] {
        reset_violation_count();
        let mut ok = 0usize;
        assert_no_alloc(|| {
            for k in 0..10_000usize {
                let (q, f) = &path[k % path.len()];
                let (features, q) = match k % 97 {
                    0 => (&bad, *q),
                    1 => (f, singular),
                    _ => (f, *q),
                };
                let inp = SmcInputs {
                    features,
                    q,
                    qdot: Vec6::new(0.01, -0.02, 0.01, 0.03, -0.01, 0.02),
                    reference: &reference,
                    t: k as f64 * 1e-3,
                    dt: 1e-3,
                };
                match ctrl.step(&inp) {
                    Ok(u) => {
                        assert!(u.tau.iter().chain(u.qdot.iter()).all(|v| v.is_finite()));
                        ok += 1;
                    }
                    Err(_) => {
                        let u = ctrl.fallback(&q, &inp.qdot);
                        assert!(u.tau.iter().all(|v| v.is_finite()));
                    }
                }
            }
        });
        assert_eq!(
            violation_count(),
            0,
            "allocations in {:?}",
            ctrl.config().output
        );
        assert!(ok > 9_700, "only {ok} successful steps");
    }
    let mut law = KinematicLaw::new(c, Vec6::repeat(4.0), ur5.limits().speed).unwrap();
    reset_violation_count();
    let mut ok = 0usize;
    assert_no_alloc(|| {
        for k in 0..10_000usize {
            let (q, f) = &path[k % path.len()];
            let f = if k % 97 == 0 { &bad } else { f };
            if law.step(f, q, &reference).is_ok() {
                ok += 1;
            }
        }
    });
    assert_eq!(violation_count(), 0, "allocations in the kinematic law");
    assert!(ok > 9_800, "only {ok} successful steps");
}
