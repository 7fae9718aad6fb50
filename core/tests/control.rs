//! The visual chain and the adaptive sliding-mode controller (docs/method.md §7) on the UR5 seen by
//! rig O, with the base placed so that the flange marker starts at the rig's workspace centre
//! facing the cameras (as the simulator places it):
//! `J_s` against finite differences of the measured features (and the paper's `J_img R J`
//! without the lever arm failing the same check), `Jdot_s qdot_r` against a semi-analytic form,
//! the joint surface identity of step 6, the velocity mode with `K_1 = K_2 = 0` against the
//! kinematic law, the singularity guard, saturation, errors and the adaptation law.
//!
//! `step_timing` prints a rough timing of `SmcController::step` (meaningful with `--release`).

use vcc_core::control::{
    ChainOptions, Guard, KinematicLaw, MarkerMount, OutputMode, SignMode, SmcConfig, SmcController,
    SmcInputs, VisualChain, VisualReference,
};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::pose::Pose;
use vcc_core::rigs::rig_o;
use vcc_core::robot::Chain;
use vcc_core::so3::{exp, log};
use vcc_core::vcc::{MarkerFeatures, VccModel};
use vcc_core::{Error, Mat3, Mat6, Vec3, Vec6};

/// The simulator's start configuration (vcc-sim `ur5::Q_START`).
fn q_start() -> Vec6 {
    Vec6::new(0.0, -1.5, 1.55, -0.05, std::f64::consts::FRAC_PI_2, 0.0)
}

/// The chain on rig O with the marker at the origin, orientation `R_0W` at `q_start`.
fn visual_chain(opts: ChainOptions) -> VisualChain {
    let s = rig_o().unwrap();
    let model = VccModel::from_setup(&s).unwrap();
    let ur5 = Chain::ur5();
    let mount = MarkerMount::default();
    let start = Pose::new(s.world.r, Vec3::zeros()).unwrap();
    let t_fo = Pose::new(mount.rot_fo, mount.r_fo).unwrap();
    let t_b6 = ur5.flange(&q_start()).unwrap();
    let base = start.compose(&t_fo.inverse()).compose(&t_b6.inverse());
    VisualChain::new(model, ur5, base, mount, opts).unwrap()
}

fn chain() -> VisualChain {
    visual_chain(ChainOptions::default())
}

/// Noise-free features of the marker at configuration `q`.
fn features(c: &VisualChain, q: &Vec6) -> MarkerFeatures {
    let pose = c.marker_pose(q).unwrap();
    let obs =
        StereoObservation::project(c.model().rig(), &SquareMarker::default(), &pose.t, &pose.r)
            .unwrap();
    c.model().marker_features(&obs).unwrap()
}

fn goal_reference(c: &VisualChain) -> VisualReference {
    let q = q_start() + Vec6::new(0.08, -0.05, 0.1, 0.06, -0.07, 0.1);
    VisualReference::from_features(c, &features(c, &q)).unwrap()
}

fn config(output: OutputMode) -> SmcConfig {
    let ur5 = Chain::ur5();
    let mut c = SmcConfig::starting(&ur5.theta_friction(), ur5.limits());
    c.output = output;
    c
}

/// Largest relative column error of `j` against central differences (step 1e-5 rad) of the
/// measured features `[X_s(o); R_s]` along each joint (the angular rows by
/// `log(R_s(q + h e_k) R_s(q - h e_k)^T) / 2h`).
fn fd_mismatch(c: &VisualChain, q: &Vec6, j: &Mat6) -> f64 {
    let h = 1e-5;
    let mut worst: f64 = 0.0;
    for k in 0..6 {
        let mut e = Vec6::zeros();
        e[k] = h;
        let (fp, fm) = (features(c, &(q + e)), features(c, &(q - e)));
        let dx = (fp.centre - fm.centre) / (2.0 * h);
        let (rp, rm) = (c.visual_frame(&fp).unwrap(), c.visual_frame(&fm).unwrap());
        let dw = log(&(rp * rm.transpose())).unwrap() / (2.0 * h);
        let fd = Vec6::new(dx.x, dx.y, dx.z, dw.x, dw.y, dw.z);
        let col = j.column(k).into_owned();
        worst = worst.max((col - fd).norm() / fd.norm());
    }
    worst
}

#[test]
fn visual_jacobian_matches_finite_differences_with_the_lever_arm() {
    let c = chain();
    for q in [
        q_start(),
        q_start() + Vec6::new(0.2, -0.1, 0.15, 0.3, -0.25, 0.7),
        q_start() + Vec6::new(-0.15, 0.12, -0.2, -0.2, 0.3, -1.0),
    ] {
        let p_o = c.marker_pose(&q).unwrap().t;
        let js = c.jacobian(&q, &p_o).unwrap();
        let err = fd_mismatch(&c, &q, &js);
        eprintln!("J_s: worst relative column error {err:.3e}");
        assert!(err < 1e-6, "J_s off by {err:e} at {q}");
        // the factor's matrix and product agree with it
        let fac = c.factor(&q, &p_o).unwrap();
        assert!((fac.matrix() - js).abs().max() < 1e-9 * js.abs().max());
        let x = Vec6::new(0.3, -0.2, 0.1, 0.4, -0.5, 0.6);
        assert!((fac.solve(&(js * x)) - x).norm() < 1e-9);
    }
}

#[test]
fn the_papers_jacobian_without_the_lever_arm_fails_the_same_check() {
    let c = chain();
    let q = q_start() + Vec6::new(0.2, -0.1, 0.15, 0.3, -0.25, 0.7);
    let p_o = c.marker_pose(&q).unwrap().t;
    let paper = c.paper_printed_jacobian(&q, &p_o).unwrap();
    let err = fd_mismatch(&c, &q, &paper);
    eprintln!("paper J_img R J: worst relative column error {err:.3}");
    // 5 cm lever arm: the wrist columns are off by tens of percent
    assert!(err > 0.1, "paper J_img R J only {err:e} off");
    // the angular rows agree: only the linear rows lack -S(R_bf r_fo)
    let js = c.jacobian(&q, &p_o).unwrap();
    let d = paper - js;
    assert!(d.fixed_rows::<3>(3).abs().max() < 1e-12);
    assert!(d.fixed_rows::<3>(0).abs().max() > 1.0);
}

#[test]
fn jdot_by_central_difference_matches_the_semi_analytic_form() {
    // Jdot_s x = dJ_X/dt Ad J x + J_img dAd/dt J x + J_img Ad Jdot x, with Jdot analytic
    // (Chain::jacobian_dot), dAd/dt from rdot = w_f x r and dJ_X/dt by a fine difference.
    let c = chain();
    let ur5 = Chain::ur5();
    let q = q_start() + Vec6::new(0.1, -0.2, 0.1, 0.2, -0.1, 0.3);
    let qd = Vec6::new(0.3, -0.4, 0.5, -0.6, 0.7, -0.8);
    let x = Vec6::new(-0.2, 0.1, 0.3, 0.5, -0.4, 0.2);
    let p_o = c.marker_pose(&q).unwrap().t;
    let got = c.jdot_qdot_r(&q, &qd, &p_o, &x).unwrap();

    let base = *c.base();
    let j = ur5.jacobian(&q).unwrap();
    let jd = ur5.jacobian_dot(&q, &qd).unwrap();
    let r_bf = ur5.flange(&q).unwrap().r;
    let r = r_bf * c.mount().t;
    let w_f = (j * qd).fixed_rows::<3>(3).into_owned();
    let rdot = w_f.cross(&r);
    let ad = |r: &Vec3, u: &Vec6| {
        let (v, w) = (
            u.fixed_rows::<3>(0).into_owned(),
            u.fixed_rows::<3>(3).into_owned(),
        );
        let a = base.r * (v + w.cross(r));
        let b = base.r * w;
        Vec6::new(a.x, a.y, a.z, b.x, b.y, b.z)
    };
    let model = c.model();
    let jx = model.jacobian(&p_o).unwrap();
    let pdot = ad(&r, &(j * qd)).fixed_rows::<3>(0).into_owned();
    let h = 1e-6;
    let jxd = (model.jacobian(&(p_o + pdot * h)).unwrap()
        - model.jacobian(&(p_o - pdot * h)).unwrap())
        / (2.0 * h);
    let img = |m: &Mat3, u: &Vec6| {
        let a = m * u.fixed_rows::<3>(0);
        Vec6::new(a.x, a.y, a.z, u[3], u[4], u[5])
    };
    let u = ad(&r, &(j * x));
    let u_dot_ad = {
        let w = (j * x).fixed_rows::<3>(3).into_owned();
        let a = base.r * w.cross(&rdot);
        Vec6::new(a.x, a.y, a.z, 0.0, 0.0, 0.0)
    };
    let mut expected = img(&jxd, &u) + img(&jx, &(u_dot_ad + ad(&r, &(jd * x))));
    // J_w = I: the angular block of dJ_X/dt is zero
    expected[3] -= u[3];
    expected[4] -= u[4];
    expected[5] -= u[5];
    let rel = (got - expected).norm() / expected.norm();
    assert!(rel < 1e-6, "{got} vs {expected}: {rel:e}");
}

/// A few ticks of a moving arm: the controller sees noise-free features of `q(t)`.
fn drive(ctrl: &mut SmcController, reference: &VisualReference, ticks: usize) -> (Vec6, Vec6, f64) {
    let c = *ctrl.chain();
    let dt = 1e-3;
    let mut q = q_start();
    let qd = Vec6::new(0.05, -0.03, 0.04, 0.06, -0.05, 0.08);
    let mut t = 0.0;
    for _ in 0..ticks {
        let f = features(&c, &q);
        let inp = SmcInputs {
            features: &f,
            q,
            qdot: qd,
            reference,
            t,
            dt,
        };
        ctrl.step(&inp).unwrap();
        q += qd * dt;
        t += dt;
    }
    (q - qd * dt, qd, t - dt)
}

#[test]
fn joint_surface_identity_of_step_6() {
    let c = chain();
    let reference = goal_reference(&c);
    let cfg = config(OutputMode::Torque);
    let mut ctrl = SmcController::new(c, cfg, Chain::ur5().theta_friction()).unwrap();
    let (q, _, _) = drive(&mut ctrl, &reference, 50);
    let d = *ctrl.diagnostics();
    let s = *ctrl.state();
    let f = features(&c, &q);
    let p_o = c.model().triangulate(&f.centre).unwrap();
    let fac = c.factor(&q, &p_o).unwrap();
    let rhs = fac
        .solve(&(d.s_delta + cfg.k_1.component_mul(&s.sigma1) + cfg.k_2.component_mul(&s.sigma2)));
    assert!(
        (d.s_q - rhs).norm() < 1e-9 * rhs.norm().max(1e-3),
        "{} vs {rhs}",
        d.s_q
    );
    assert!(d.s_q.norm() > 1e-3, "a non-trivial surface");
}

#[test]
fn velocity_mode_with_k1_k2_zero_is_the_kinematic_law_once_s_sd_has_decayed() {
    let c = chain();
    let reference = goal_reference(&c);
    let mut cfg = config(OutputMode::Velocity);
    cfg.k_1 = Vec6::zeros();
    cfg.k_2 = Vec6::zeros();
    let mut ctrl = SmcController::new(c, cfg, Chain::ur5().theta_friction()).unwrap();
    let mut law = KinematicLaw::new(c, cfg.k_p, cfg.speed_limit).unwrap();
    let q = q_start() + Vec6::new(0.02, 0.01, -0.02, 0.03, 0.01, -0.02);
    let qd = Vec6::new(0.1, -0.2, 0.1, 0.05, 0.0, -0.1);
    let f = features(&c, &q);
    let at = |t: f64| SmcInputs {
        features: &f,
        q,
        qdot: qd,
        reference: &reference,
        t,
        dt: 1e-3,
    };
    ctrl.reset(&at(0.0)).unwrap();
    // at t0, qdot_r = J_s^-1 (dW_sd - K_p e + S_s(t0)): the kinematic law plus J_s^-1 S_s(t0)
    let u0 = ctrl.step(&at(0.0)).unwrap();
    let k = law.step(&f, &q, &reference).unwrap();
    assert_eq!(u0.speed_scale, 1.0);
    assert_eq!(k.speed_scale, 1.0);
    let p_o = c.model().triangulate(&f.centre).unwrap();
    let fac = c.factor(&q, &p_o).unwrap();
    let extra = fac.solve(&ctrl.state().s_s0);
    assert!((u0.qdot - k.qdot - extra).norm() < 1e-9 * extra.norm());
    // after 5 s, exp(-kappa t) = e^-100
    let u = ctrl.step(&at(5.0)).unwrap();
    assert!(
        (u.qdot - k.qdot).norm() < 1e-12 * k.qdot.norm(),
        "{} vs {}",
        u.qdot,
        k.qdot
    );
    assert_eq!(u.output, OutputMode::Velocity);
    assert_eq!(u.tau, Vec6::zeros());
}

#[test]
fn guard_refuses_the_ur5_singularities_and_damps_inside_the_band() {
    let c = chain();
    let p_o = c.marker_pose(&q_start()).unwrap().t;
    let mut wrist = q_start();
    wrist[4] = 0.0;
    let mut elbow = q_start();
    elbow[2] = 0.0;
    for q in [wrist, elbow] {
        match c.factor(&q, &p_o) {
            Err(Error::RobotSingular { cond }) => assert!(cond > 1e4, "{cond}"),
            other => panic!("expected RobotSingular at {q}, got {other:?}"),
        }
    }
    // just off the wrist singularity: cond in (1e3, 1e4] -> damped least squares
    let guard = Guard::default();
    let mut found = false;
    for k in 0..200 {
        let mut q = q_start();
        q[4] = 1e-4 * 1.05f64.powi(k);
        let cond = Chain::ur5().jacobian_cond(&q).unwrap();
        if cond > guard.dls_cond && cond <= guard.max_cond {
            let fac = c.factor(&q, &p_o).unwrap();
            assert!(fac.damped() && fac.lambda_sq() > 0.0);
            let x = fac.solve(&Vec6::new(10.0, -5.0, 3.0, 0.1, 0.2, -0.1));
            assert!(x.iter().all(|v| v.is_finite()));
            found = true;
        }
        if cond <= guard.dls_cond {
            assert!(!c.factor(&q, &p_o).unwrap().damped());
        }
    }
    assert!(found, "no configuration in the DLS band");
    assert_eq!(guard.lambda_sq(guard.dls_cond), 0.0);
    // the controller returns the typed error and keeps its state
    let reference = goal_reference(&c);
    let mut ctrl =
        SmcController::new(c, config(OutputMode::Torque), Chain::ur5().theta_friction()).unwrap();
    drive(&mut ctrl, &reference, 5);
    let before = ctrl;
    let f = features(&c, &q_start());
    let inp = SmcInputs {
        features: &f,
        q: wrist,
        qdot: Vec6::zeros(),
        reference: &reference,
        t: 1.0,
        dt: 1e-3,
    };
    assert!(matches!(ctrl.step(&inp), Err(Error::RobotSingular { .. })));
    assert_eq!(ctrl, before);
    // the fallback holds the arm against the estimated gravity, with damping
    let qd = Vec6::new(0.1, 0.0, -0.1, 0.0, 0.2, 0.0);
    let fb = ctrl.fallback(&q_start(), &qd);
    let z = Vec6::zeros();
    let y = Chain::ur5().regressor(&q_start(), &z, &z, &z).unwrap();
    let g_hat = y * ctrl.theta_hat().fixed_rows::<60>(0);
    let expected = g_hat - config(OutputMode::Torque).k_d.component_mul(&qd);
    assert!(
        (fb.tau - expected).norm() < 1e-9,
        "{} vs {expected}",
        fb.tau
    );
    let fresh =
        SmcController::new(c, config(OutputMode::Torque), Chain::ur5().theta_friction()).unwrap();
    let g = Chain::ur5().gravity(&q_start()).unwrap();
    assert!((fresh.fallback(&q_start(), &z).tau - g).norm() < 1e-9);
}

#[test]
fn bad_inputs_give_typed_errors_and_outputs_stay_finite() {
    let c = chain();
    let reference = goal_reference(&c);
    let mut ctrl =
        SmcController::new(c, config(OutputMode::Torque), Chain::ur5().theta_friction()).unwrap();
    let f = features(&c, &q_start());
    let mut bad = f;
    bad.centre.x = f64::NAN;
    let base = SmcInputs {
        features: &f,
        q: q_start(),
        qdot: Vec6::zeros(),
        reference: &reference,
        t: 0.0,
        dt: 1e-3,
    };
    let mut q_nan = q_start();
    q_nan[1] = f64::NAN;
    assert_eq!(
        ctrl.step(&SmcInputs {
            features: &bad,
            ..base
        }),
        Err(Error::NonFinite)
    );
    assert_eq!(
        ctrl.step(&SmcInputs { q: q_nan, ..base }),
        Err(Error::NonFinite)
    );
    assert_eq!(
        ctrl.step(&SmcInputs { dt: 0.0, ..base }),
        Err(Error::InvalidParameter)
    );
    assert!(!ctrl.state().started, "no state change on errors");
    let u = ctrl.step(&base).unwrap();
    assert!(u.tau.iter().chain(u.qdot.iter()).all(|v| v.is_finite()));
    // configuration checks
    let mut cfg = config(OutputMode::Torque);
    cfg.k_d[2] = -1.0;
    assert_eq!(
        SmcController::new(c, cfg, Chain::ur5().theta_friction()),
        Err(Error::InvalidParameter)
    );
    cfg = config(OutputMode::Torque);
    cfg.kappa = f64::NAN;
    assert_eq!(
        SmcController::new(c, cfg, Chain::ur5().theta_friction()),
        Err(Error::NonFinite)
    );
}

#[test]
fn torque_clamp_and_speed_scaling_are_flagged() {
    let c = chain();
    let reference = goal_reference(&c);
    let mut cfg = config(OutputMode::Torque);
    cfg.torque_limit = Vec6::repeat(1.0);
    let mut ctrl = SmcController::new(c, cfg, Chain::ur5().theta_friction()).unwrap();
    let f = features(&c, &q_start());
    let inp = SmcInputs {
        features: &f,
        q: q_start(),
        qdot: Vec6::zeros(),
        reference: &reference,
        t: 0.0,
        dt: 1e-3,
    };
    let u = ctrl.step(&inp).unwrap();
    assert!(u.torque_saturated);
    assert!(u.tau.iter().all(|t| t.abs() <= 1.0));
    assert!(ctrl.diagnostics().tau_unclamped.amax() > 1.0);
    // velocity mode far from the goal with a huge gain: uniformly scaled to |qdot_i| <= pi
    let mut cfg = config(OutputMode::Velocity);
    cfg.k_p = Vec6::repeat(400.0);
    let mut ctrl = SmcController::new(c, cfg, Chain::ur5().theta_friction()).unwrap();
    ctrl.step(&inp).unwrap();
    let u = ctrl.step(&SmcInputs { t: 1.0, ..inp }).unwrap();
    assert!(u.speed_scale < 1.0);
    assert!((u.qdot.amax() - std::f64::consts::PI).abs() < 1e-12);
    let raw = u.qdot / u.speed_scale;
    // the direction is kept
    assert!((raw.normalize() - u.qdot.normalize()).norm() < 1e-12);
}

#[test]
fn adaptation_law_and_reset() {
    let c = chain();
    let reference = goal_reference(&c);
    let cfg = config(OutputMode::Torque);
    let theta0 = Chain::ur5().theta_friction();
    let mut ctrl = SmcController::new(c, cfg, theta0).unwrap();
    let (q, qd, t) = drive(&mut ctrl, &reference, 20);
    let before = *ctrl.theta_hat();
    let f = features(&c, &(q + qd * 1e-3));
    let inp = SmcInputs {
        features: &f,
        q: q + qd * 1e-3,
        qdot: qd,
        reference: &reference,
        t: t + 1e-3,
        dt: 1e-3,
    };
    let u = ctrl.step(&inp).unwrap();
    let d = *ctrl.diagnostics();
    let y = Chain::ur5()
        .regressor_friction(&inp.q, &inp.qdot, &d.qdot_r, &d.qddot_r)
        .unwrap();
    let expected = before - cfg.gamma.component_mul(&(y.transpose() * d.s_q)) * 1e-3;
    assert!((ctrl.theta_hat() - expected).norm() < 1e-12 * expected.norm());
    // tau = -K_d S_q + Y Theta_hat (no armature, no clamp here)
    let tau = -cfg.k_d.component_mul(&d.s_q) + y * ctrl.theta_hat();
    assert!(!u.torque_saturated);
    assert!((u.tau - tau).norm() < 1e-9 * tau.norm());
    // adaptation off leaves the estimate alone
    let mut off = cfg;
    off.adaptation = false;
    ctrl.set_config(off).unwrap();
    let th = *ctrl.theta_hat();
    ctrl.step(&SmcInputs {
        t: inp.t + 1e-3,
        ..inp
    })
    .unwrap();
    assert_eq!(*ctrl.theta_hat(), th);
    // reset: integrals zero, S_s(t0) from the inputs, Theta_hat back to Theta_hat(0)
    ctrl.reset(&SmcInputs { t: 7.0, ..inp }).unwrap();
    let s = ctrl.state();
    assert_eq!(s.sigma1, Vec6::zeros());
    assert_eq!(s.sigma2, Vec6::zeros());
    assert_eq!(s.t0, 7.0);
    assert_eq!(*ctrl.theta_hat(), theta0);
    // right after a reset S_sdelta = 0
    ctrl.step(&SmcInputs { t: 7.0, ..inp }).unwrap();
    assert!(ctrl.diagnostics().s_delta.norm() < 1e-9);
}

#[test]
fn exact_sign_and_tanh_differ_only_through_sgn() {
    let c = chain();
    let reference = goal_reference(&c);
    let mut a_cfg = config(OutputMode::Torque);
    a_cfg.sign = SignMode::Exact;
    let mut a = SmcController::new(c, a_cfg, Chain::ur5().theta_friction()).unwrap();
    let mut b =
        SmcController::new(c, config(OutputMode::Torque), Chain::ur5().theta_friction()).unwrap();
    drive(&mut a, &reference, 30);
    drive(&mut b, &reference, 30);
    let (sa, sb) = (a.state().sigma2, b.state().sigma2);
    // with the exact sign every step adds exactly +-dt
    for v in sa.iter() {
        let n = v / 1e-3;
        assert!((n - n.round()).abs() < 1e-9, "{v}");
    }
    assert!((sa - sb).norm() > 0.0);
    // both are bounded by t
    assert!(sa.amax() <= 0.03 + 1e-12 && sb.amax() <= 0.03 + 1e-12);
}

#[test]
fn chain_options_and_rotations_are_validated() {
    let s = rig_o().unwrap();
    let model = VccModel::from_setup(&s).unwrap();
    let bad_base = Pose {
        r: Mat3::identity() * 2.0,
        t: Vec3::zeros(),
    };
    assert_eq!(
        VisualChain::new(
            model,
            Chain::ur5(),
            bad_base,
            MarkerMount::default(),
            ChainOptions::default()
        ),
        Err(Error::InvalidParameter)
    );
    let mut o = ChainOptions::default();
    o.guard.dls_cond = 1e5; // above max_cond
    assert_eq!(
        VisualChain::new(
            model,
            Chain::ur5(),
            Pose::IDENTITY,
            MarkerMount::default(),
            o
        ),
        Err(Error::InvalidParameter)
    );
    // the marker mount rotates the marker: R_0o = R_0b R_bf R_fo
    let c = chain();
    let pose = c.marker_pose(&q_start()).unwrap();
    assert!((pose.t).norm() < 1e-12);
    assert!((pose.r - s.world.r).abs().max() < 1e-12);
    let _ = exp(&Vec3::zeros());
}

#[test]
fn step_timing() {
    let c = chain();
    let reference = goal_reference(&c);
    let mut ctrl =
        SmcController::new(c, config(OutputMode::Torque), Chain::ur5().theta_friction()).unwrap();
    let f = features(&c, &q_start());
    let n = 2000;
    let t0 = std::time::Instant::now();
    let mut acc = 0.0;
    for k in 0..n {
        let inp = SmcInputs {
            features: &f,
            q: q_start(),
            qdot: Vec6::new(0.01, 0.0, -0.01, 0.02, 0.0, 0.01),
            reference: &reference,
            t: f64::from(k) * 1e-3,
            dt: 1e-3,
        };
        acc += ctrl.step(&inp).unwrap().tau[0];
    }
    let per = t0.elapsed().as_secs_f64() / f64::from(n) * 1e6;
    eprintln!("SmcController::step (torque mode): {per:.1} us per call ({acc:.3e})");
}

/// The corner pixels of the marker at configuration `q`.
fn observation(c: &VisualChain, q: &Vec6) -> StereoObservation {
    let pose = c.marker_pose(q).unwrap();
    StereoObservation::project(c.model().rig(), &SquareMarker::default(), &pose.t, &pose.r).unwrap()
}

/// The classical law in joint space: its joint velocities produce exactly the object twist the
/// 16-feature law asks for (`Ad J qdot = u`, checked against finite differences of the marker
/// pose), and on ideal velocity-controlled joints it drives the corner pixels to the goal's.
#[test]
fn classical_joint_law_follows_the_ibvs_twist_and_converges() {
    use vcc_core::control::{ClassicalJointLaw, ControlInputs, Controller, ControllerKind};
    use vcc_core::ibvs::LhatVariant;
    use vcc_core::servo::ClassicalLaw4;
    let c = chain();
    let q_goal = q_start() + Vec6::new(0.08, -0.05, 0.1, 0.06, -0.07, 0.1);
    let desired = observation(&c, &q_goal);
    let k_p = Vec6::repeat(2.0);
    let mut law = ClassicalJointLaw::new(c, k_p, Vec6::repeat(10.0), &desired).unwrap();

    // One step: the commanded joint velocities realise the IBVS twist.
    let q = q_start();
    let obs = observation(&c, &q);
    let mut ibvs =
        ClassicalLaw4::from_observation(*c.model().rig(), 1.0, LhatVariant::Mean, &desired)
            .unwrap();
    let u = ibvs.step(&obs).unwrap().to_vec6().component_mul(&k_p);
    let cmd = law.step(&obs, &q).unwrap();
    assert_eq!(cmd.speed_scale, 1.0);
    let h = 1e-6;
    let p0 = c.marker_pose(&q).unwrap();
    let p1 = c.marker_pose(&(q + cmd.qdot * h)).unwrap();
    let v = (p1.t - p0.t) / h;
    let w = log(&(p1.r * p0.r.transpose())).unwrap() / h;
    let got = Vec6::new(v.x, v.y, v.z, w.x, w.y, w.z);
    assert!((got - u).norm() < 1e-5 * u.norm().max(1.0), "{got} vs {u}");

    // Closed loop on ideal joints through the registry (1 ms ticks, 4 s).
    let gains = vcc_core::control::ControllerGains {
        k_p,
        speed_limit: Vec6::repeat(1.0),
        torque_limit: Vec6::repeat(150.0),
        kappa: None,
        adaptation: false,
    };
    let mut ctrl = Controller::build(
        ControllerKind::Classical,
        c,
        config(OutputMode::Velocity),
        &gains,
        &desired,
    )
    .unwrap();
    assert_eq!(ctrl.kind(), ControllerKind::Classical);
    let mut q = q_start();
    let e0 = (0..4)
        .map(|i| (observation(&c, &q).left[i] - desired.left[i]).norm())
        .fold(0.0, f64::max);
    for k in 0..4000 {
        let obs = observation(&c, &q);
        let inputs = ControlInputs {
            features: None,
            observation: &obs,
            q,
            qdot: Vec6::zeros(),
            reference: None,
            t: k as f64 * 1e-3,
            dt: 1e-3,
        };
        let (cmd, cond) = ctrl.step(&inputs).unwrap();
        assert!(cond.is_finite() && cond >= 1.0);
        q += cmd.qdot * 1e-3;
    }
    let obs = observation(&c, &q);
    let e = (0..4)
        .map(|i| {
            (obs.left[i] - desired.left[i])
                .norm()
                .max((obs.right[i] - desired.right[i]).norm())
        })
        .fold(0.0, f64::max);
    assert!(e0 > 10.0, "the goal is {e0} px away");
    assert!(e < 0.05, "corner error {e} px after 4 s (from {e0} px)");
    // The VCC kinds refuse to step without features and a reference.
    let mut kin = Controller::build(
        ControllerKind::Kinematic,
        c,
        config(OutputMode::Velocity),
        &gains,
        &desired,
    )
    .unwrap();
    let inputs = ControlInputs {
        features: None,
        observation: &obs,
        q,
        qdot: Vec6::zeros(),
        reference: None,
        t: 0.0,
        dt: 1e-3,
    };
    assert_eq!(kin.step(&inputs).unwrap_err(), Error::InvalidParameter);
}

/// Every kind's name round-trips and the names are those of the configuration files.
#[test]
fn controller_kinds_round_trip_their_names() {
    use vcc_core::control::ControllerKind;
    let names: Vec<&str> = ControllerKind::ALL.iter().map(|k| k.name()).collect();
    assert_eq!(names, ["kinematic", "classical", "smc", "smc-velocity"]);
    for k in ControllerKind::ALL {
        assert_eq!(ControllerKind::from_name(k.name()), Some(k));
    }
    assert_eq!(ControllerKind::from_name("pid"), None);
}

#[test]
fn the_kinematic_law_measures_once_per_frame_and_steps_as_if_it_measured_again() {
    let c = chain();
    let reference = goal_reference(&c);
    let cfg = config(OutputMode::Velocity);
    let mut law = KinematicLaw::new(c, cfg.k_p, cfg.speed_limit).unwrap();
    let q0 = q_start() + Vec6::new(0.02, 0.01, -0.02, 0.03, 0.01, -0.02);
    let q1 = q_start() + Vec6::new(-0.03, 0.02, 0.01, -0.02, 0.02, 0.01);
    let (f0, f1) = (features(&c, &q0), features(&c, &q1));
    // Frames f0, f0, f1, f0 at changing joint angles: every step equals a fresh law's.
    for (f, q) in [(&f0, &q0), (&f0, &q1), (&f1, &q1), (&f0, &q1), (&f0, &q0)] {
        let mut fresh = KinematicLaw::new(c, cfg.k_p, cfg.speed_limit).unwrap();
        assert_eq!(law.step(f, q, &reference), fresh.step(f, q, &reference));
        assert_eq!(law.diagnostics(), fresh.diagnostics());
    }
    // A new reference is measured against, not the remembered one.
    let mut other = reference;
    other.xs.x += 5.0;
    let mut fresh = KinematicLaw::new(c, cfg.k_p, cfg.speed_limit).unwrap();
    let a = law.step(&f0, &q0, &other).unwrap();
    assert_eq!(a, fresh.step(&f0, &q0, &other).unwrap());
    assert_ne!(a, law.step(&f0, &q0, &reference).unwrap());
    // An unusable frame fails every time, also after a good one.
    let mut bad = f0;
    bad.centre.z = f64::NAN;
    assert!(law.step(&bad, &q0, &reference).is_err());
    assert!(law.step(&bad, &q0, &reference).is_err());
}
