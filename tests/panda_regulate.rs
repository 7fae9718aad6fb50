//! The 7-joint Franka Panda (robots/panda.urdf through vcc-arm) regulates to the visual goal in
//! the in-process simulator with the redundant kinematic law (minimum norm + joint centring +
//! saturation in the null space), every joint inside its limits throughout.

use std::path::PathBuf;
use vcc_arm::ArmModelN;
use vcc_core::rigs::rig_o;
use vcc_core::robot::{Chain, JointVec};
use vcc_sim::redundant_scenario::{
    PANDA_Q_START, RedundantRun, RedundantRunConfig, RedundantScene, run_redundant,
};

fn panda() -> Chain<7> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("robots/panda.urdf");
    ArmModelN::<7>::load_urdf(&p, None).unwrap().chain
}

fn report(label: &str, r: &RedundantRun<7>) {
    println!(
        "{label}: final {:.3} px, {:.3} mm, {:.3} deg; settled at {:?} s; min distance to a limit \
         {:.4} rad (joint {}); position violations {}, speed violations {}; saturated ticks {}, \
         scaled ticks {}, law errors {} of {} ticks (first {:?}); q_final {:?}",
        r.final_px,
        r.final_mm,
        r.final_deg,
        r.settled_at,
        r.min_limit_distance,
        r.min_limit_joint + 1,
        r.position_violations,
        r.speed_violations,
        r.saturated_ticks,
        r.scaled_ticks,
        r.errors,
        r.ticks,
        r.first_error,
        r.q_final.as_slice()
    );
}

#[test]
fn panda_regulates_with_joint_limits_respected() {
    let arm = panda();
    let rig = rig_o().unwrap();
    let q0 = JointVec::<7>::from(PANDA_Q_START);
    let scene = RedundantScene::new("o", rig, rig, &arm, q0).unwrap();
    let cfg = RedundantRunConfig::new(&arm, 6.0);
    let r = run_redundant(&scene, &arm, &cfg).unwrap();
    report("panda-regulate (rig O, 6 s, default cameras)", &r);
    assert_eq!(r.position_violations, 0);
    assert_eq!(r.speed_violations, 0);
    assert!(r.min_limit_distance > 0.0);
    assert!(r.final_px < 1.0, "{} px", r.final_px);
    assert!(r.final_deg < 0.5, "{} deg", r.final_deg);
    assert!(r.final_mm < 2.0, "{} mm", r.final_mm);
    assert!(r.settled_at.is_some());
    // the centring term moved the arm's self-motion: the redundant joint is not left at rest
    assert!((r.q_final - q0).norm() > 1e-3);
}

#[test]
fn panda_near_a_limit_is_held_inside_it() {
    // joint 7 starts 0.05 rad from its upper, then from its lower limit (+-2.8973 rad), without
    // joint centring: the goal's 25 deg turn drives it towards the limit in at least one of the
    // two runs, where the law saturates it instead of crossing
    let arm = panda();
    let rig = rig_o().unwrap();
    let mut saturated = 0;
    for (label, q7) in [("upper", 2.8973 - 0.05), ("lower", -2.8973 + 0.05)] {
        let mut q0 = JointVec::<7>::from(PANDA_Q_START);
        q0[6] = q7;
        let scene = RedundantScene::new("o", rig, rig, &arm, q0).unwrap();
        let mut cfg = RedundantRunConfig::new(&arm, 6.0);
        cfg.law.k_c = 0.0;
        let r = run_redundant(&scene, &arm, &cfg).unwrap();
        report(
            &format!("panda, joint 7 near its {label} limit (k_c = 0)"),
            &r,
        );
        assert_eq!(r.position_violations, 0);
        assert_eq!(r.speed_violations, 0);
        assert!(r.min_limit_distance > 0.0);
        assert_eq!(r.errors, 0);
        assert!(r.final_px < 1.0, "{} px", r.final_px);
        assert!(r.final_deg < 0.5, "{} deg", r.final_deg);
        saturated += r.saturated_ticks;
    }
    assert!(saturated > 0, "the bounds were active in one of the runs");
}
