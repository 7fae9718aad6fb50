//! The 7-joint DH table `robots/panda-dh.toml` (Franka's modified-DH parameters, the flange row,
//! robots/panda.urdf's inertials and limits) works wherever the URDF Panda does: the vcc rt
//! set-up resolves it as the 7-joint arm with the URDF's base, start and goal, and `vcc demo
//! --robot robots/panda-dh.toml` (`vcc sim-robot` on the 7-joint plant, sim-camera, vcc rt)
//! converges with the joint limits respected. (Its kinematics against the URDF's:
//! arm/tests/panda_dh.rs.)

mod ipc_support;

use std::path::Path;

use ipc_support::seven_joint_demo_converges;
use vcc_rt::config::Config;
use vcc_rt::redundant::{AnySetup, RedundantSetup, resolve_any};

const PANDA_DH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/robots/panda-dh.toml");
const PANDA_URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/robots/panda.urdf");

fn seven(model: &str) -> RedundantSetup {
    let mut cfg = Config::from_toml("rig = \"o\"\n").unwrap();
    cfg.robot.model = Some(model.to_owned());
    match resolve_any(&cfg, Path::new(".")) {
        Ok(AnySetup::Seven(s)) => *s,
        Ok(AnySetup::Six(_)) => panic!("{model}: resolved as 6 joints"),
        Err(e) => panic!("{model}: {e}"),
    }
}

#[test]
fn the_dh_panda_resolves_like_the_urdf_panda() {
    let (d, u) = (seven(PANDA_DH), seven(PANDA_URDF));
    assert_eq!(d.arm.chain.position_limits(), u.arm.chain.position_limits());
    assert_eq!(d.limits, u.limits);
    for (what, a, b) in [
        ("base", d.base, u.base),
        ("start", d.start, u.start),
        ("goal", d.goal, u.goal),
    ] {
        assert!((a.t - b.t).norm() < 1e-9, "{what}: {} vs {}", a.t, b.t);
        assert!((a.r - b.r).abs().max() < 1e-9, "{what}");
    }
    assert!(d.arm_spec.ends_with("panda-dh.toml"), "{}", d.arm_spec);
}

#[test]
fn the_dh_panda_demo_converges_with_joint_limits_respected() {
    let text = seven_joint_demo_converges("p7dh-demo", &["--robot", PANDA_DH]);
    assert!(text.contains("7-joint arm `panda`"), "{text}");
    let log = text
        .lines()
        .find_map(|l| l.split("logs in ").nth(1))
        .expect("the demo names its logs");
    let robot = std::fs::read_to_string(Path::new(log).join("sim-robot.log")).unwrap_or_default();
    assert!(robot.contains("7-joint kinematic plant (panda)"), "{robot}");
}
