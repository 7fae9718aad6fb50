//! The 7-joint Franka Panda (robots/panda.urdf) through the processes: `vcc sim-robot` publishes
//! `vcc.JointState.v3` with 7 joints and follows 7-joint velocity commands, and `vcc demo
//! --robot robots/panda.urdf` (sim-robot, sim-camera, vcc rt with the redundant kinematic law)
//! converges with every joint state inside the model's position and speed limits.

mod ipc_support;

use std::time::Duration;

use ipc_support::{LONG, TestDomain, VccProcess, seven_joint_demo_converges, wait_for};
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

#[test]
fn the_panda_demo_converges_with_joint_limits_respected() {
    seven_joint_demo_converges("p7-demo", &["--robot", PANDA]);
}
