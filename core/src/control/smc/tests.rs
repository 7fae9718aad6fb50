//! The lean [`SmcController::step`] against the step before session 12 kept as the reference
//! (`reference.rs`): every command, estimate, state, diagnostic and error equal to 1e-12
//! relative (in practice bit for bit) over random joint states, references, gains and errors.

extern crate std;

use super::super::visual_chain::{ChainOptions, MarkerMount};
use super::*;
use crate::marker::{SquareMarker, StereoObservation};
use crate::pose::Pose;
use crate::rigs::rig_o;
use crate::robot::Chain;
use crate::vcc::VccModel;

/// A small deterministic generator (xorshift64*), uniform in `[lo, hi)`.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let x = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d);
        (x >> 11) as f64 / (1u64 << 53) as f64
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
    fn vec6(&mut self, a: f64) -> Vec6 {
        Vec6::from_fn(|_, _| self.uniform(-a, a))
    }
}

fn q_start() -> Vec6 {
    Vec6::new(0.0, -1.5, 1.55, -0.05, core::f64::consts::FRAC_PI_2, 0.0)
}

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

fn features(c: &VisualChain, q: &Vec6) -> Option<MarkerFeatures> {
    let pose = c.marker_pose(q).ok()?;
    let obs =
        StereoObservation::project(c.model().rig(), &SquareMarker::default(), &pose.t, &pose.r)
            .ok()?;
    c.model().marker_features(&obs).ok()
}

/// `|a - b|_inf <= 1e-12 max(|b|_inf, 1e-300)`; returns the relative difference.
fn close<const R: usize>(a: &nalgebra::SVector<f64, R>, b: &nalgebra::SVector<f64, R>) -> f64 {
    let scale = b.amax().max(1e-300);
    let d = (a - b).amax() / scale;
    assert!(d <= 1e-12, "relative difference {d:e}: {a} vs {b}");
    d
}

fn close_s(a: f64, b: f64) -> f64 {
    close(&Vec6::repeat(a), &Vec6::repeat(b))
}

/// Compares the two controllers' results and states; returns the largest relative difference.
fn compare(
    a: &SmcController,
    b: &SmcController,
    ra: &Result<Command>,
    rb: &Result<Command>,
) -> f64 {
    let mut worst: f64 = 0.0;
    match (ra, rb) {
        (Ok(x), Ok(y)) => {
            assert_eq!(x.output, y.output);
            assert_eq!(x.torque_saturated, y.torque_saturated);
            worst = worst.max(close(&x.tau, &y.tau));
            worst = worst.max(close(&x.qdot, &y.qdot));
            worst = worst.max(close_s(x.speed_scale, y.speed_scale));
        }
        (Err(x), Err(y)) => assert_eq!(x, y),
        _ => panic!("the steps disagree: {ra:?} vs {rb:?}"),
    }
    worst = worst.max(close(a.theta_hat(), b.theta_hat()));
    let (sa, sb) = (a.state(), b.state());
    assert_eq!(sa.started, sb.started);
    for (x, y) in [
        (&sa.sigma1, &sb.sigma1),
        (&sa.sigma2, &sb.sigma2),
        (&sa.s_s0, &sb.s_s0),
    ] {
        worst = worst.max(close(x, y));
    }
    worst = worst.max(close_s(sa.t0, sb.t0));
    let (da, db) = (a.diagnostics(), b.diagnostics());
    assert_eq!(da.damped, db.damped);
    for (x, y) in [
        (&da.e, &db.e),
        (&da.s_s, &db.s_s),
        (&da.s_sd, &db.s_sd),
        (&da.s_delta, &db.s_delta),
        (&da.s_q, &db.s_q),
        (&da.qdot_r, &db.qdot_r),
        (&da.qddot_r, &db.qddot_r),
        (&da.tau_unclamped, &db.tau_unclamped),
    ] {
        worst = worst.max(close(x, y));
    }
    worst = worst.max(close_s(da.cond_j, db.cond_j));
    worst
}

#[test]
fn lean_step_matches_the_reference_step() {
    let c = chain();
    let ur5 = Chain::ur5();
    let theta_nom = ur5.theta_friction();
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let goal = features(
        &c,
        &(q_start() + Vec6::new(0.08, -0.05, 0.1, 0.06, -0.07, 0.1)),
    )
    .unwrap();
    let mut worst: f64 = 0.0;
    let (mut oks, mut errs, mut saturated, mut damped, mut scaled) = (0, 0, 0, 0, 0);
    for variant in 0..8 {
        let mut cfg = SmcConfig::starting(&theta_nom, ur5.limits());
        match variant {
            1 => cfg.leakage = 0.5,
            2 => cfg.project = true,
            3 => cfg.sign = SignMode::Exact,
            4 => cfg.armature = Vec6::new(0.1, 0.2, 0.05, 0.01, 0.01, 0.02),
            5 => cfg.adaptation = false,
            6 => cfg.output = OutputMode::Velocity,
            7 => {
                // saturation and speed scaling on most steps
                cfg.torque_limit = Vec6::repeat(5.0);
                cfg.speed_limit = Vec6::repeat(0.05);
                cfg.gamma *= 1e3;
                cfg.leakage = 2.0;
                cfg.project = true;
            }
            _ => {}
        }
        // a perturbed initial estimate, so that the adaptation moves it
        let theta0 = theta_nom.map(|x| x * (1.0 + 0.3 * rng.uniform(-1.0, 1.0)) + 0.01);
        let mut a = SmcController::new(c, cfg, theta0).unwrap();
        let mut b = a;
        let mut reference = VisualReference::from_features(&c, &goal).unwrap();
        let mut f = goal;
        for tick in 0..400 {
            // a new camera frame every few ticks (the memo path in between)
            if tick % 3 == 0 {
                let q = q_start() + rng.vec6(0.25);
                if let Some(x) = features(&c, &q) {
                    f = x;
                }
            }
            if tick % 50 == 0 {
                reference.dw = rng.vec6(20.0);
                reference.ddw = rng.vec6(50.0);
            }
            let mut q = q_start() + rng.vec6(0.3);
            let mut qdot = rng.vec6(1.0);
            match tick % 97 {
                // the wrist singularity: refused or damped by the guard
                10 => q[4] = 0.0,
                11 => q[4] = 2e-3,
                20 => qdot[2] = f64::NAN,
                30 => q[0] = f64::INFINITY,
                _ => {}
            }
            let inp = SmcInputs {
                features: &f,
                q,
                qdot,
                reference: &reference,
                t: tick as f64 * 1e-3,
                dt: if tick % 97 == 40 { 0.0 } else { 1e-3 },
            };
            if tick == 200 {
                let (ra, rb) = (a.reset_keep_estimate(&inp), b.reset_keep_estimate(&inp));
                assert_eq!(ra, rb);
            }
            let ra = a.step(&inp);
            let rb = b.step_reference(&inp);
            worst = worst.max(compare(&a, &b, &ra, &rb));
            match &rb {
                Ok(cmd) => {
                    oks += 1;
                    saturated += usize::from(cmd.torque_saturated);
                    scaled += usize::from(cmd.speed_scale < 1.0);
                    damped += usize::from(b.diagnostics().damped);
                }
                Err(_) => errs += 1,
            }
            // the fallback reads the estimate
            let (fa, fb) = (a.fallback(&q, &qdot), b.fallback(&q, &qdot));
            assert_eq!(fa.torque_saturated, fb.torque_saturated);
            worst = worst.max(close(&fa.tau, &fb.tau));
        }
    }
    // the test covered every path
    assert!(oks > 2000 && errs >= 8 * 4, "ok {oks}, errors {errs}");
    assert!(
        saturated > 100 && scaled > 100 && damped > 0,
        "{saturated} {scaled} {damped}"
    );
    std::println!(
        "largest relative difference {worst:e} over {oks} steps, {errs} errors, \
         {saturated} saturated, {scaled} speed-scaled, {damped} damped"
    );
}

#[test]
fn analytic_jdot_agrees_with_the_central_difference() {
    let c = chain();
    let mut rng = Rng(7);
    let mut worst: f64 = 0.0;
    for _ in 0..200 {
        let q = q_start() + rng.vec6(0.3);
        let qdot = rng.vec6(1.0);
        let qdot_r = rng.vec6(1.0);
        let p_o = c.marker_pose(&q).unwrap().t;
        let a = c.jdot_qdot_r_analytic(&q, &qdot, &p_o, &qdot_r).unwrap();
        let b = c.jdot_qdot_r(&q, &qdot, &p_o, &qdot_r).unwrap();
        let d = (a - b).amax() / b.amax();
        assert!(d < 1e-6, "{d:e}: {a} vs {b}");
        worst = worst.max(d);
    }
    // the two differ by the central difference's truncation error, not by rounding
    assert!(worst > 1e-13, "{worst:e}");
    std::println!(
        "analytic vs central-difference Jdot_s qdot_r: largest relative difference {worst:e}"
    );
}
