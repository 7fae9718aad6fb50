//! Closed-loop properties of the simulated UR5 on rig O (issue 4): the true plant has 20 % heavier
//! links, a 1 kg payload and friction the controller's nominal model lacks; the cameras run at
//! 30 Hz with one frame of latency, 0.5 px noise and 5 % dropped frames (seeded).
//!
//! The asserted numbers are the measured ones with a margin; `--nocapture` prints them.

use vcc_core::Vec6;
use vcc_core::control::SignMode;
use vcc_core::rigs::rig_o;
use vcc_sim::stereo_sim::CameraConfig;
use vcc_sim::ur5::{ARMATURE, PlantParams, Q_START, Ur5Plant};
use vcc_sim::ur5_scenario::{
    ControllerKind, GoalOffset, Task, Ur5Config, Ur5Run, Ur5Scene, run_ur5,
};

fn scene() -> Ur5Scene {
    let s = rig_o().unwrap();
    Ur5Scene::new("o", s, s).unwrap()
}

fn run(task: Task, cfg: &Ur5Config) -> Ur5Run {
    let r = run_ur5(&scene(), task, cfg).unwrap();
    let m = &r.metrics;
    eprintln!(
        "{} {} adapt={} sign={:?}: final {:.3} px {:.4} rad ({:.2} mm {:.3} deg), RMS {:.3} px \
         {:.4} rad, max {:.2} px, settle {:?}, max tau {:?}, dtau rms {:.4}, sat {}, errors {}",
        r.task.name(),
        cfg.controller.name(),
        cfg.adaptation,
        cfg.sign,
        m.final_px,
        m.final_rad,
        m.final_mm,
        m.final_deg,
        m.rms_px,
        m.rms_rad,
        m.max_px,
        m.settle_time,
        m.max_tau.as_slice(),
        m.tau_step_rms,
        m.torque_saturated_ticks,
        m.controller_errors
    );
    r
}

#[test]
fn smc_regulation_converges_despite_the_parameter_mismatch() {
    let mut cfg = Ur5Config::new(ControllerKind::Smc, 3.0);
    cfg.record_every = 0;
    let r = run(Task::Regulate(GoalOffset::default()), &cfg);
    let m = &r.metrics;
    // measured: final 0.30 px, 0.19 deg (0.74 mm), settled at 0.69 s; no saturation, no errors
    assert!(m.final_px < 1.0, "{}", m.final_px);
    assert!(m.final_deg < 1.0, "{}", m.final_deg);
    assert!(m.final_mm < 2.0, "{}", m.final_mm);
    let t = m.settle_time.expect("settles below 2 px and 1 deg");
    assert!(t < 1.2, "settled at {t}");
    assert_eq!(m.controller_errors, 0);
    assert_eq!(m.torque_saturated_ticks, 0);
    // torque sanity: within the limits, finite
    let lim = [150.0, 150.0, 150.0, 28.0, 28.0, 28.0];
    for (t, l) in m.max_tau.iter().zip(lim) {
        assert!(t.is_finite() && *t < l, "{t} vs {l}");
    }
    // the start was 45 px from the goal: the error really went down
    assert!(m.max_px > 40.0);
}

#[test]
fn kinematic_law_regulates_through_the_velocity_loop() {
    let mut cfg = Ur5Config::new(ControllerKind::Kinematic, 3.0);
    cfg.record_every = 0;
    let r = run(Task::Regulate(GoalOffset::default()), &cfg);
    let m = &r.metrics;
    assert!(m.final_px < 1.0 && m.final_deg < 1.0, "{m:?}");
    assert!(m.settle_time.is_some_and(|t| t < 1.2), "{m:?}");
}

#[test]
fn adaptation_reduces_the_tracking_error() {
    let mut on = Ur5Config::new(ControllerKind::Smc, 4.0);
    on.record_every = 0;
    let mut off = on;
    off.adaptation = false;
    let a = run(Task::paper_track(), &on);
    let b = run(Task::paper_track(), &off);
    let ratio = a.metrics.rms_px / b.metrics.rms_px;
    eprintln!("RMS ratio on/off: {ratio:.4}");
    // measured (seed 1): 0.419 px vs 2.073 px, ratio 0.202; orientation 0.0074 vs 0.0137 rad
    assert!((0.15..0.28).contains(&ratio), "ratio {ratio}");
    assert!(a.metrics.rms_rad < b.metrics.rms_rad);
    assert!(a.metrics.max_px < 0.5 * b.metrics.max_px);
    // deterministic: the same run twice gives the same numbers
    let a2 = run(Task::paper_track(), &on);
    assert_eq!(a.metrics, a2.metrics);
    assert_eq!(a.theta_final, a2.theta_final);
}

#[test]
fn tanh_chatters_less_than_the_exact_sign_on_clean_images() {
    let mut cfg = Ur5Config::new(ControllerKind::Smc, 3.0);
    cfg.record_every = 0;
    cfg.camera = CameraConfig::clean();
    let a = run(Task::paper_track(), &cfg);
    cfg.sign = SignMode::Exact;
    let b = run(Task::paper_track(), &cfg);
    // measured: RMS |tau_k - tau_k-1| 0.103 vs 0.045 N m per tick, 2.3x larger with the sign
    assert!(
        b.metrics.tau_step_rms > 1.6 * a.metrics.tau_step_rms,
        "{} vs {}",
        b.metrics.tau_step_rms,
        a.metrics.tau_step_rms
    );
}

#[test]
fn plant_conserves_energy_without_friction_and_holds_under_gravity_compensation() {
    let p = PlantParams {
        friction: vcc_core::robot::Friction::ZERO,
        ..PlantParams::default()
    };
    let true_chain = p.true_chain(&vcc_core::robot::Chain::ur5()).unwrap();
    let mut plant = Ur5Plant::new(true_chain, p.armature, 1, Vec6::from(Q_START)).unwrap();
    plant.qdot = Vec6::new(0.5, -0.4, 0.6, 1.0, -1.2, 2.0);
    let e0 = plant.energy().unwrap();
    for _ in 0..1000 {
        plant.step(&Vec6::zeros(), 1e-3).unwrap();
    }
    let drift = (plant.energy().unwrap() - e0).abs() / e0.abs().max(1.0);
    eprintln!("RK4 energy drift over 1 s of free motion: {drift:.2e}");
    assert!(drift < 1e-6, "{drift}");
    // exact gravity compensation holds the arm still
    let mut still =
        Ur5Plant::new(true_chain, Vec6::from(ARMATURE), 1, Vec6::from(Q_START)).unwrap();
    for _ in 0..500 {
        let g = still.chain().gravity(&still.q).unwrap();
        still.step(&g, 1e-3).unwrap();
    }
    assert!(still.qdot.norm() < 1e-9 && (still.q - Vec6::from(Q_START)).norm() < 1e-9);
}

#[test]
fn final_torque_balances_the_true_gravity() {
    let mut cfg = Ur5Config::new(ControllerKind::Smc, 3.0);
    cfg.camera = CameraConfig::clean();
    cfg.record_every = 100;
    let r = run(Task::Regulate(GoalOffset::default()), &cfg);
    let last = r.records.last().unwrap();
    let plant = PlantParams::default()
        .true_chain(&vcc_core::robot::Chain::ur5())
        .unwrap();
    let g = plant.gravity(&last.q).unwrap();
    let resid = last.tau - g;
    eprintln!("final tau - g_true = {resid}; qdot = {}", last.qdot);
    // at rest the rest is friction (Coulomb up to 2 N m on joints 1-3, 0.4 N m on the wrist)
    assert!(last.qdot.norm() < 3e-2, "{}", last.qdot);
    for (k, (v, lim)) in resid.iter().zip([2.5, 2.5, 2.0, 0.6, 0.6, 0.6]).enumerate() {
        assert!(v.abs() < lim, "joint {}: {v}", k + 1);
    }
}
