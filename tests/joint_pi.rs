//! `vcc_core::control::JointVelocityPi` (the torque-mode hold of vcc-rt, and the simulator's
//! driver velocity loop) on the simulated UR5 whose true parameters differ from the model
//! (`PlantParams::default()`: masses +20 %, a 1 kg payload, friction): following a velocity ramp
//! from motion to standstill, the arm tracks the ramp, comes to rest and holds its position
//! against the gravity error; bad inputs are errors that leave the loop's state alone.

use vcc_core::Vec6;
use vcc_core::control::JointVelocityPi;
use vcc_core::robot::Chain;
use vcc_sim::ur5::{ARMATURE, PlantParams, Q_START, Ur5Plant};

const DT: f64 = 1e-3;

#[test]
fn the_hold_follows_the_ramp_to_rest_and_holds_against_a_wrong_model() {
    let nominal = Chain::ur5();
    let params = PlantParams::default();
    let truth = params.true_chain(&nominal).unwrap();
    let mut plant =
        Ur5Plant::new(truth, params.armature, params.substeps, Vec6::from(Q_START)).unwrap();
    let v0 = Vec6::new(0.4, -0.3, 0.5, 0.6, -0.6, 0.8);
    plant.qdot = v0;
    let mut pi = JointVelocityPi::new(nominal, Vec6::from(ARMATURE), 100.0).unwrap();
    // The ramp of vcc-rt's shaper: 2 rad/s^2 towards zero per joint.
    let decel = 2.0 * DT;
    let mut cmd = v0;
    let mut worst_tracking = 0.0f64;
    let mut q_rest = None;
    for k in 0..3000 {
        cmd = cmd.map(|v| {
            if v.abs() <= decel {
                0.0
            } else {
                v - decel.copysign(v)
            }
        });
        let tau = pi.torque(&plant.q, &plant.qdot, &cmd, DT).unwrap();
        assert!(tau.iter().all(|t| t.is_finite()));
        plant.step(&tau, DT).unwrap();
        if k > 50 && k < 400 {
            worst_tracking = worst_tracking.max((plant.qdot - cmd).amax());
        }
        // No joint ever moves faster than it did at the start (plus a little overshoot).
        for (v, v0) in plant.qdot.iter().zip(v0.iter()) {
            assert!(v.abs() <= v0.abs() + 0.05, "step {k}: {}", plant.qdot);
        }
        if k == 2000 {
            q_rest = Some(plant.q);
        }
    }
    // The ramp ends after 0.4 s; the speed lags the ramp by well under the 0.8 rad/s it
    // started from (0.078 rad/s measured).
    eprintln!("worst speed error on the ramp {worst_tracking:.3} rad/s");
    assert!(
        worst_tracking < 0.1,
        "tracking error {worst_tracking} rad/s"
    );
    assert!(plant.qdot.amax() < 1e-4, "still moving: {}", plant.qdot);
    let drift = (plant.q - q_rest.unwrap()).amax();
    assert!(drift < 1e-4, "drifted {drift} rad in the last second");
    // The integral took up the gravity error of the wrong model.
    assert!(pi.integral().amax() > 0.0);
}

#[test]
fn bad_inputs_are_errors_and_change_nothing() {
    assert!(JointVelocityPi::new(Chain::ur5(), Vec6::zeros(), 0.0).is_err());
    assert!(JointVelocityPi::new(Chain::ur5(), Vec6::zeros(), f64::NAN).is_err());
    assert!(JointVelocityPi::new(Chain::ur5(), Vec6::repeat(-1.0), 50.0).is_err());
    let mut pi = JointVelocityPi::new(Chain::ur5(), Vec6::zeros(), 50.0).unwrap();
    assert!(pi.with_torque_limit(Vec6::zeros()).is_err());
    let q = Vec6::from(Q_START);
    pi.torque(&q, &Vec6::zeros(), &Vec6::repeat(0.1), DT)
        .unwrap();
    let before = *pi.integral();
    let mut nan = Vec6::zeros();
    nan[2] = f64::NAN;
    assert!(pi.torque(&q, &nan, &Vec6::zeros(), DT).is_err());
    assert!(pi.torque(&nan, &Vec6::zeros(), &Vec6::zeros(), DT).is_err());
    assert!(pi.torque(&q, &Vec6::zeros(), &nan, DT).is_err());
    assert!(pi.torque(&q, &Vec6::zeros(), &Vec6::zeros(), 0.0).is_err());
    assert_eq!(*pi.integral(), before);
    // Saturation is reported.
    let mut strong = JointVelocityPi::new(Chain::ur5(), Vec6::zeros(), 200.0)
        .unwrap()
        .with_torque_limit(Vec6::repeat(1.0))
        .unwrap();
    let tau = strong
        .torque(&q, &Vec6::zeros(), &Vec6::repeat(1.0), DT)
        .unwrap();
    assert!(strong.clamped() && tau.amax() <= 1.0);
}
