//! The 7-joint Franka Panda (robots/panda.urdf) through the processes: `vcc sim-robot` publishes
//! `vcc.JointState.v3` with 7 joints and follows 7-joint velocity commands, and `vcc demo
//! --robot robots/panda.urdf` (sim-robot, sim-camera, vcc rt with the redundant kinematic law)
//! converges with every joint state inside the model's position and speed limits.

mod ipc_support;

use std::time::Duration;

use ipc_support::{LONG, TestDomain, VCC, VccProcess, wait_for};
use vcc_ipc::Topic;
use vcc_ipc::msgs::{CommandMode, JointCommand, JointState};
use vcc_rt::redundant::Q_START_7;

const PANDA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/robots/panda.urdf");

#[test]
fn sim_robot_publishes_seven_joints_and_follows_a_seven_joint_command() {
    let d = TestDomain::new("p7-robot");
    let mut robot = VccProcess::spawn(&[
        "sim-robot",
        "--domain",
        &d.name,
        "--rig",
        "o",
        "--robot",
        PANDA,
        "--quiet",
    ]);
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "p7-test").unwrap();
    let states = Topic::<JointState>::open(&node, &domain)
        .unwrap()
        .subscriber(None)
        .unwrap();
    let commands = Topic::<JointCommand>::open(&node, &domain)
        .unwrap()
        .publisher()
        .unwrap();
    let first = wait_for(LONG, || {
        let _ = states.update_connections();
        states.receive().ok().flatten()
    })
    .expect("a joint state");
    assert_eq!(first.msg.joints, 7);
    for (j, q) in Q_START_7.iter().enumerate() {
        assert!((first.msg.q[j] - q).abs() < 1e-12, "joint {}", j + 1);
    }
    // joint 7 at 0.2 rad/s for about half a second
    let v7 = 0.2;
    let t_start = std::time::Instant::now();
    let mut seq = 0;
    while t_start.elapsed() < Duration::from_millis(500) {
        seq += 1;
        let mut values = [0.0; vcc_ipc::msgs::MAX_JOINTS];
        values[6] = v7;
        let _ = commands.update_connections();
        commands
            .publish(&JointCommand {
                t_ns: vcc_ipc::clock::monotonic_ns(),
                seq,
                session: 0x7007,
                cycle: seq,
                state_seq: 0,
                mode: CommandMode::Velocity as u32,
                joints: 7,
                values,
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    let mut last = first.msg;
    while let Ok(Some(s)) = states.receive() {
        last = s.msg;
    }
    let moved = last.q[6] - Q_START_7[6];
    assert!(moved > 0.05 && moved < 0.2, "joint 7 moved {moved} rad");
    for (j, q) in Q_START_7.iter().enumerate().take(6) {
        assert!((last.q[j] - q).abs() < 1e-12, "joint {}", j + 1);
    }
    assert_eq!(last.joints, 7);
    assert_eq!(last.lease_session, 0x7007);
    drop(states);
    drop(commands);
    drop(node);
    robot.signal(libc::SIGTERM);
    assert!(robot.wait_exit(LONG).is_some_and(|s| s.success()));
}

/// `number` after `key` in `text` (the first one).
fn number_after(text: &str, key: &str) -> f64 {
    let i = text
        .find(key)
        .unwrap_or_else(|| panic!("`{key}` in {text}"))
        + key.len();
    let s: String = text[i..]
        .trim_start()
        .chars()
        .take_while(|c| c.is_ascii_digit() || *c == '.' || *c == '-')
        .collect();
    s.parse()
        .unwrap_or_else(|_| panic!("number after `{key}` in {text}"))
}

#[test]
fn the_panda_demo_converges_with_joint_limits_respected() {
    let d = TestDomain::new("p7-demo");
    let out = std::process::Command::new(VCC)
        .args(["demo", "--domain", &d.name, "--timeout", "60", "--no-plot"])
        .args(["--robot", PANDA])
        .output()
        .expect("run vcc demo");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    println!("{text}");
    assert!(
        out.status.success(),
        "vcc demo --robot panda failed: {text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // converged includes vcc-rt's ControllerStatus saying `running` (the 7-joint loop
    // publishes it, as the 6-joint one)
    assert!(text.contains("converged at t ="), "{text}");
    assert!(number_after(&text, "vcc-rt status:") > 10.0, "{text}");
    assert!(text.contains("last state running"), "{text}");
    let initial = number_after(&text, "initial error: |e_lin| =");
    let final_px = number_after(&text, "final error: |e_lin| =");
    let final_deg = number_after(&text[text.find("final error").unwrap()..], "orientation");
    assert!(
        initial > 10.0,
        "the goal is away from the start: {initial} px"
    );
    assert!(final_px < 2.0, "{final_px} px");
    assert!(final_deg < 1.0, "{final_deg} deg");
    let states = number_after(&text, "joint limits:");
    assert!(states > 500.0, "{states} joint states checked");
    assert!(
        text.contains(" 0 outside the position limits, 0 above the speed limits"),
        "{text}"
    );
    assert!(number_after(&text, "closest to a position limit:") > 0.0);
    // the loop servoed (vcc-rt's summary) without a law error
    assert!(number_after(&text, "cycles,") > 500.0, "{text}");
    assert!(text.contains(" servoing, 0 law errors"), "{text}");
}
