//! The sliding-mode controller's parameter estimate without persistent excitation (docs/method.md
//! §7.1): with the leakage (sigma-modification) it stays within `sup |Gamma Y_r^T S_q| / sigma` of
//! `Theta_hat(0)`; without it, it drifts past that bound; the sign projection clamps masses,
//! diagonal inertias and friction coefficients at 0.

use vcc_core::control::{
    ChainOptions, MarkerMount, SmcConfig, SmcController, SmcInputs, VisualChain, VisualReference,
    project_signs,
};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::pose::Pose;
use vcc_core::rigs::rig_o;
use vcc_core::robot::{Chain, N_RIGID, ThetaFriction};
use vcc_core::vcc::{MarkerFeatures, VccModel};
use vcc_core::{Vec3, Vec6};

fn q_start() -> Vec6 {
    Vec6::new(0.0, -1.5, 1.55, -0.05, std::f64::consts::FRAC_PI_2, 0.0)
}

/// The chain on rig O with the marker at the origin at `q_start` (as `core/tests/control.rs`).
fn chain() -> VisualChain {
    let s = rig_o().unwrap();
    let model = VccModel::from_setup(&s).unwrap();
    let ur5 = Chain::ur5();
    let mount = MarkerMount::default();
    let start = Pose::new(s.world.r, Vec3::zeros()).unwrap();
    let t_fo = Pose::new(mount.rot_fo, mount.r_fo).unwrap();
    let t_b6 = ur5.flange(&q_start()).unwrap();
    let base = start.compose(&t_fo.inverse()).compose(&t_b6.inverse());
    VisualChain::new(model, ur5, base, mount, ChainOptions::default()).unwrap()
}

fn features(c: &VisualChain, q: &Vec6) -> MarkerFeatures {
    let pose = c.marker_pose(q).unwrap();
    let obs =
        StereoObservation::project(c.model().rig(), &SquareMarker::default(), &pose.t, &pose.r)
            .unwrap();
    c.model().marker_features(&obs).unwrap()
}

/// A blocked arm (q fixed, qdot = 0) with the goal away: `S_q` stays non-zero, nothing excites
/// the parameters. Returns the largest `|Theta_hat,i - Theta_0,i| / (sup_t |(Gamma Y^T S_q)_i| /
/// sigma_ref)` over the parameters with a non-zero gradient, after `ticks` ms.
fn blocked_drift(leakage: f64, sigma_ref: f64, ticks: usize) -> f64 {
    let c = chain();
    let q = q_start();
    let reference = VisualReference::from_features(
        &c,
        &features(&c, &(q + Vec6::new(0.08, -0.05, 0.1, 0.06, -0.07, 0.1))),
    )
    .unwrap();
    let ur5 = Chain::ur5();
    let theta0 = ur5.theta_friction();
    let mut cfg = SmcConfig::starting(&theta0, ur5.limits());
    cfg.gamma *= 1e3;
    cfg.leakage = leakage;
    let mut ctrl = SmcController::new(c, cfg, theta0).unwrap();
    let f = features(&c, &q);
    let mut sup = ThetaFriction::zeros();
    for k in 0..ticks {
        let inp = SmcInputs {
            features: &f,
            q,
            qdot: Vec6::zeros(),
            reference: &reference,
            t: k as f64 * 1e-3,
            dt: 1e-3,
        };
        ctrl.step(&inp).unwrap();
        let d = *ctrl.diagnostics();
        let y = ur5
            .regressor_friction(&q, &Vec6::zeros(), &d.qdot_r, &d.qddot_r)
            .unwrap();
        let rate = cfg.gamma.component_mul(&(y.transpose() * d.s_q)).abs();
        sup = sup.sup(&rate);
    }
    let dev = (ctrl.theta_hat() - theta0).abs();
    dev.iter()
        .zip(sup.iter())
        .filter(|(_, s)| **s > 1e-12)
        .map(|(d, s)| d / (s / sigma_ref))
        .fold(0.0, f64::max)
}

#[test]
fn leakage_bounds_the_estimate_without_excitation() {
    let sigma = 2.0;
    // 5 s = 10 time constants
    let with = blocked_drift(sigma, sigma, 5000);
    assert!(with <= 1.0 + 1e-9, "deviation {with} x the bound");
    // the plain gradient law drifts past the same bound (the test can fail)
    let without = blocked_drift(0.0, sigma, 5000);
    assert!(
        without > 2.0,
        "plain law only reached {without} x the bound"
    );
}

#[test]
fn sign_projection_clamps_only_the_constrained_parameters() {
    let mut theta = ThetaFriction::from_fn(|i, _| if i % 2 == 0 { -1.0 } else { 2.0 });
    theta[3] = f64::NAN;
    project_signs(&mut theta);
    for link in 0..6 {
        for off in 0..10 {
            let i = link * 10 + off;
            let orig = if i % 2 == 0 { -1.0 } else { 2.0 };
            let constrained = matches!(off, 0 | 4 | 6 | 9);
            if i == 3 {
                assert!(theta[i].is_nan(), "NaN must reach the finiteness check");
            } else if constrained && orig < 0.0 {
                assert_eq!(theta[i], 0.0, "parameter {i}");
            } else {
                assert_eq!(theta[i], orig, "parameter {i}");
            }
        }
    }
    for i in N_RIGID..theta.len() {
        assert!(theta[i] >= 0.0);
    }
}
