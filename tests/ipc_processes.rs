//! Multi-process tests of the iceoryx2 bridge: `vcc sim-robot`, `vcc sim-camera`,
//! `vcc replay` and `vcc listen` against subscribers and publishers in this test process.
//!
//! Every test has its own domain (own service names and iceoryx2 file prefix), bounds every
//! wait, and kills its children on drop. No wall-clock assertions: counts, order, content and
//! error variants only.

mod ipc_support;

use std::time::Duration;

use ipc_support::{LONG, TestDomain, VccProcess, wait_for};
use vcc_ipc::clock::monotonic_ns;
use vcc_ipc::msgs::{CommandMode, JointCommand, JointState, MarkerPose, StereoFeatures};
use vcc_ipc::node::{Liveness, list_nodes, remove_dead_nodes_named};
use vcc_ipc::validate::{
    FeatureRules, Freshness, JointStateRules, MarkerPoseRules, Validate, Validator,
};
use vcc_ipc::{Received, Subscriber, Topic};

/// Feature rules with a generous age limit (content checks, not this machine's scheduling).
fn lenient_features() -> FeatureRules {
    FeatureRules {
        freshness: Freshness::max_age(10_000_000_000),
        ..FeatureRules::REFERENCE
    }
}

fn receive_n<M: Validate>(sub: &Subscriber<M>, n: usize) -> Vec<Received<M>> {
    let mut got = Vec::new();
    wait_for(LONG, || {
        while let Some(r) = sub.receive().expect("receive") {
            got.push(r);
        }
        (got.len() >= n).then_some(())
    })
    .unwrap_or_else(|| panic!("received {} of {n} samples", got.len()));
    got
}

#[test]
fn roundtrip_commands_to_sim_robot_and_joint_states_back() {
    let d = TestDomain::new("roundtrip");
    let robot = VccProcess::spawn(&[
        "sim-robot",
        "--domain",
        &d.name,
        "--velocity-loop",
        "ideal",
        "--quiet",
    ]);
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "test-roundtrip").expect("node");
    let states = Topic::<JointState>::open(&node, &domain)
        .expect("state service")
        .subscriber(None)
        .expect("state subscriber");
    let cmd_topic = Topic::<JointCommand>::open(&node, &domain).expect("command service");
    let cmds = cmd_topic.publisher().expect("command publisher");
    let mut validator = Validator::<JointState>::new(JointStateRules {
        freshness: Freshness::max_age(10_000_000_000),
        ..JointStateRules::UR5
    });
    let mut accept = |r: &Received<JointState>| {
        validator
            .accept(r, monotonic_ns())
            .unwrap_or_else(|e| panic!("joint state {} rejected: {e}", r.msg.seq));
        r.msg
    };

    let first = wait_for(LONG, || states.receive().expect("receive")).expect("no joint state");
    let first = accept(&first);
    assert_eq!(first.mode, CommandMode::Hold as u32);
    assert_eq!(first.last_command_seq, 0);

    // Joint 1 at 0.2 rad/s (ideal velocity loop: the joint follows exactly).
    let sent = std::cell::Cell::new(0u64);
    let command = |mode: CommandMode, v0: f64| {
        let seq = sent.get() + 1;
        sent.set(seq);
        let mut c = JointCommand {
            t_ns: monotonic_ns(),
            seq,
            session: 0x5e55_1011,
            cycle: seq,
            mode: mode as u32,
            joints: 6,
            ..JointCommand::default()
        };
        c.values[0] = v0;
        cmds.publish(&c).expect("publish command");
        seq
    };
    let mut last = first;
    let moving = wait_for(LONG, || {
        command(CommandMode::Velocity, 0.2);
        std::thread::sleep(Duration::from_millis(2));
        while let Some(r) = states.receive().expect("receive") {
            last = accept(&r);
        }
        (last.q[0] - first.q[0] > 0.02).then_some(last)
    })
    .expect("the arm did not follow the velocity command");
    assert_eq!(moving.mode, CommandMode::Velocity as u32);
    assert_eq!(moving.qdot[0], 0.2);
    assert!(moving.qdot[1..].iter().all(|v| *v == 0.0));
    assert!(moving.last_command_seq >= 1 && moving.last_command_seq <= sent.get());
    assert!(
        moving.q[1..]
            .iter()
            .zip(first.q[1..].iter())
            .all(|(a, b)| a == b)
    );

    // A command with a non-finite value is rejected by the robot: the applied seq stays behind.
    let bad_seq = command(CommandMode::Velocity, f64::NAN);
    robot
        .errors()
        .iter()
        .for_each(|l| assert!(!l.contains("panicked"), "{l}"));
    let rejected = wait_for(LONG, || {
        robot
            .errors()
            .into_iter()
            .find(|l| l.contains(&format!("rejected command seq {bad_seq}")))
    })
    .expect("the robot did not report the bad command");
    assert!(rejected.contains("not finite"), "{rejected}");

    // No more commands: after the 50 ms command timeout the arm holds (zero velocity).
    let held = wait_for(LONG, || {
        while let Some(r) = states.receive().expect("receive") {
            last = accept(&r);
        }
        (last.mode == CommandMode::Hold as u32).then_some(last)
    })
    .expect("the arm did not fall back to hold");
    assert!(held.last_command_seq < bad_seq);
    assert!(held.qdot.iter().all(|v| *v == 0.0));
    let later = receive_n(&states, 5);
    for r in &later {
        let s = accept(r);
        assert_eq!(s.q, held.q, "a holding arm does not move");
    }
    let stats = validator.stats();
    assert_eq!(stats.rejected, 0);
    assert!(stats.accepted > 10);
}

#[test]
fn subscriber_started_before_its_publisher_receives_every_sample() {
    const N: u64 = 40;
    let d = TestDomain::new("sub-first");
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "test-sub-first").expect("node");
    let sub = Topic::<StereoFeatures>::open(&node, &domain)
        .expect("service")
        .subscriber(None)
        .expect("subscriber");
    let _cam = VccProcess::spawn(&[
        "sim-camera",
        "--domain",
        &d.name,
        "--rate",
        "50",
        "--noise",
        "0",
        "--drop",
        "0",
        "--latency-ms",
        "0",
        "--count",
        &N.to_string(),
        "--quiet",
    ]);
    let got = receive_n(&sub, N as usize);
    let mut v = Validator::<StereoFeatures>::new(lenient_features());
    for (k, r) in got.iter().enumerate() {
        let a = v.accept(r, monotonic_ns()).expect("valid features");
        assert_eq!(r.msg.seq, k as u64 + 1);
        assert_eq!(r.msg.frame_id, k as u64 + 1, "no drops requested");
        assert_eq!(r.msg.n_points, 4);
        assert_eq!(r.msg.valid_mask, 0b1111);
        assert_eq!(a.missed, 0);
        r.msg.to_observation().expect("four corners");
    }
}

#[test]
fn subscriber_started_after_its_publisher_gets_history_then_live_samples() {
    let d = TestDomain::new("sub-late");
    let cam = VccProcess::spawn(&[
        "sim-camera",
        "--domain",
        &d.name,
        "--rate",
        "50",
        "--drop",
        "0",
        "--latency-ms",
        "0",
    ]);
    // The camera's status line (every second) says how many frames it has published.
    cam.wait_line(LONG, |l| {
        l.split_whitespace()
            .find_map(|w| w.strip_prefix("published="))
            .and_then(|n| n.parse::<u64>().ok())
            .is_some_and(|n| n >= 5)
    })
    .expect("sim-camera did not publish");
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "test-sub-late").expect("node");
    let sub = Topic::<StereoFeatures>::open(&node, &domain)
        .expect("service")
        .subscriber(None)
        .expect("subscriber");
    let got = receive_n(&sub, 20);
    assert!(
        got[0].msg.seq >= 5,
        "the first sample is from before the subscription (history 1): seq {}",
        got[0].msg.seq
    );
    let mut v = Validator::<StereoFeatures>::new(lenient_features());
    for (k, r) in got.iter().enumerate() {
        let a = v.accept(r, monotonic_ns()).expect("valid features");
        if k > 0 {
            assert_eq!(a.missed, 0, "live samples are contiguous");
        }
    }
}

fn node_named(d: &TestDomain, name: &str) -> Option<vcc_ipc::node::NodeInfo> {
    list_nodes(&d.domain())
        .expect("list nodes")
        .into_iter()
        .find(|n| n.name == name)
}

#[test]
fn sigkilled_producer_is_reported_dead_and_its_resources_are_removed() {
    let d = TestDomain::new("kill");
    let domain = d.domain();
    let cam = VccProcess::spawn(&["sim-camera", "--domain", &d.name, "--rate", "50", "--quiet"]);
    let (node, _) = vcc_ipc::create_node(&domain, "test-kill").expect("node");
    let topic = Topic::<StereoFeatures>::open(&node, &domain).expect("service");
    let sub = topic.subscriber(None).expect("subscriber");
    receive_n(&sub, 3);
    let alive = node_named(&d, "vcc-sim-camera").expect("camera node listed");
    assert_eq!(alive.liveness, Liveness::Alive);
    assert_eq!(alive.pid, i32::try_from(cam.pid()).unwrap());
    let node_dir = format!("/tmp/iceoryx2/nodes/{}", alive.id);
    assert!(std::path::Path::new(&node_dir).is_dir(), "{node_dir}");

    let mut cam = cam;
    cam.signal(libc::SIGKILL);
    cam.wait_exit(LONG).expect("the camera did not die");
    // A running subscriber gets no notice: the samples just stop.
    std::thread::sleep(Duration::from_millis(100));
    while sub.receive().expect("receive").is_some() {}
    std::thread::sleep(Duration::from_millis(100));
    assert!(sub.receive().expect("receive").is_none());

    let dead = node_named(&d, "vcc-sim-camera").expect("dead node still listed");
    assert_eq!(dead.liveness, Liveness::Dead);
    assert_eq!(
        topic.number_of_publishers(),
        1,
        "its publisher is still registered"
    );
    // `vcc listen --nodes` reports it without cleaning it up.
    let mut lister = VccProcess::spawn(&["listen", "--domain", &d.name, "--nodes", "--json"]);
    lister.wait_exit(LONG).expect("listen --nodes did not exit");
    let line = lister
        .lines()
        .into_iter()
        .find(|l| l.contains("\"vcc-sim-camera\""))
        .expect("listed");
    assert!(line.contains("\"state\":\"dead\""), "{line}");

    assert_eq!(remove_dead_nodes_named(&domain, "vcc-sim-camera"), Ok(1));
    assert!(node_named(&d, "vcc-sim-camera").is_none());
    assert!(!std::path::Path::new(&node_dir).exists(), "{node_dir}");
    wait_for(LONG, || (topic.number_of_publishers() == 0).then_some(()))
        .expect("the dead publisher was not removed");

    // The single publisher slot is free again: a new producer connects, its sequence restarts.
    let _cam2 = VccProcess::spawn(&["sim-camera", "--domain", &d.name, "--rate", "50", "--quiet"]);
    let mut v = Validator::<StereoFeatures>::new(lenient_features());
    let got = receive_n(&sub, 3);
    assert_eq!(got[0].msg.seq, 1);
    for r in &got {
        v.accept(r, monotonic_ns()).expect("valid");
    }
}

#[test]
fn a_starting_process_removes_the_resources_of_dead_nodes() {
    let d = TestDomain::new("startclean");
    let mut cam = VccProcess::spawn(&["sim-camera", "--domain", &d.name, "--rate", "50"]);
    cam.wait_line(LONG, |l| l.contains("published="))
        .expect("sim-camera did not start");
    cam.signal(libc::SIGKILL);
    cam.wait_exit(LONG).expect("the camera did not die");
    assert_eq!(
        node_named(&d, "vcc-sim-camera").map(|n| n.liveness),
        Some(Liveness::Dead)
    );
    let mut l = VccProcess::spawn(&["listen", "--domain", &d.name, "--duration", "0.1"]);
    let status = l.wait_exit(LONG).expect("listen did not exit");
    assert!(status.success());
    assert!(
        l.errors()
            .iter()
            .any(|e| e.contains("removed the resources of 1 dead node(s)")),
        "{:?}",
        l.errors()
    );
    assert!(node_named(&d, "vcc-sim-camera").is_none());
}

#[test]
fn sigterm_stops_a_process_cleanly_and_removes_its_resources() {
    let d = TestDomain::new("sigterm");
    let mut robot = VccProcess::spawn(&["sim-robot", "--domain", &d.name]);
    robot
        .wait_line(LONG, |l| l.starts_with("sim-robot: t="))
        .expect("sim-robot did not run");
    assert!(node_named(&d, "vcc-sim-robot").is_some());
    robot.signal(libc::SIGTERM);
    let status = robot.wait_exit(LONG).expect("sim-robot ignored SIGTERM");
    assert!(status.success(), "{status:?}");
    assert!(
        robot.lines().iter().any(|l| l.contains("stopped after")),
        "{:?}",
        robot.lines()
    );
    assert!(node_named(&d, "vcc-sim-robot").is_none());
    // What is left of the domain is iceoryx2's per-prefix management segment only.
    let left: Vec<_> = d
        .files()
        .into_iter()
        .filter(|f| !f.to_string_lossy().ends_with(".global_mgmt"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// A valid feature sample at `now`, four points.
/// A valid frame: the marker facing rig O's cameras at the rig's workspace centre, as
/// `vcc listen --rig o` (the default) expects it, stereo-consistent with the rig.
fn valid_features(seq: u64, now: u64) -> StereoFeatures {
    use vcc_core::marker::{SquareMarker, StereoObservation};
    use vcc_core::robot::placement::{facing_pose, workspace_centre};
    let setup = vcc_core::rigs::rig_o().expect("rig O");
    let pose = facing_pose(&setup, &workspace_centre("o", &setup)).expect("facing pose");
    let obs = StereoObservation::project(&setup.rig, &SquareMarker::default(), &pose.t, &pose.r)
        .expect("in view");
    let mut f = StereoFeatures {
        t_capture_ns: now - 2_000_000,
        t_publish_ns: now,
        seq,
        frame_id: seq,
        ..StereoFeatures::default()
    };
    f.set_observation(&obs);
    f
}

#[test]
fn malformed_features_are_rejected_by_the_listener_with_the_right_error() {
    let d = TestDomain::new("malformed");
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "test-malformed").expect("node");
    let topic = Topic::<StereoFeatures>::open(&node, &domain).expect("service");
    let publisher = topic.publisher().expect("publisher");
    let mut listener = VccProcess::spawn(&[
        "listen",
        "--domain",
        &d.name,
        "--topics",
        "stereo_features",
        "--json",
        "--max-rate",
        "0",
        "--count",
        "10",
    ]);
    wait_for(LONG, || (topic.number_of_subscribers() >= 1).then_some(()))
        .expect("the listener did not subscribe");

    let now = monotonic_ns();
    let mut cases: Vec<(StereoFeatures, &str)> = Vec::new();
    cases.push((valid_features(1, now), "accepted"));
    let mut f = valid_features(2, now);
    f.left[0][0] = f64::NAN;
    cases.push((f, "NonFinite"));
    let mut f = valid_features(3, now);
    f.n_points = 9;
    cases.push((f, "PointCountExceedsCapacity"));
    let mut f = valid_features(4, now);
    f.valid_mask |= 1 << 5;
    cases.push((f, "ValidityMaskOutOfRange"));
    let mut f = valid_features(5, now);
    f.right[2] = [700.0, 10.0];
    cases.push((f, "PixelOutsideImage"));
    cases.push((valid_features(1, now), "DuplicateSequence"));
    let mut f = valid_features(7, now);
    f.t_publish_ns = now + 5_000_000_000;
    cases.push((f, "TimestampInFuture"));
    let mut f = valid_features(8, now);
    f.t_capture_ns = now - 5_000_000_000;
    cases.push((f, "Stale"));
    let mut f = valid_features(9, now);
    f.t_publish_ns = f.t_capture_ns - 1;
    cases.push((f, "PublishedBeforeCapture"));
    cases.push((valid_features(10, now), "accepted"));
    for (f, _) in &cases {
        publisher.publish(f).expect("publish");
    }
    let status = listener.wait_exit(LONG).expect("the listener did not stop");
    assert!(status.success(), "{status:?} {:?}", listener.errors());
    let lines: Vec<serde_json::Value> = listener
        .lines()
        .iter()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    assert_eq!(lines.len(), cases.len(), "{lines:?}");
    for (j, (f, want)) in lines.iter().zip(cases.iter()) {
        assert_eq!(j["seq"], f.seq, "{j}");
        if *want == "accepted" {
            assert_eq!(j["accepted"], true, "{j}");
        } else {
            assert_eq!(j["accepted"], false, "{j}");
            assert_eq!(j["error"], *want, "{j}");
        }
    }
    // The last sample follows the first accepted one; the rejected ones count as missed.
    assert_eq!(lines[9]["missed"], 8);
}

/// The recording `replay_publishes_...` replays: 10 feature frames 10 ms apart and 25 joint
/// states 4 ms apart, written in the `vcc listen --record` format.
fn write_recording(path: &std::path::Path) -> (Vec<StereoFeatures>, Vec<JointState>) {
    let base = 5_000_000_000u64;
    let mut feats = Vec::new();
    for k in 0..10u64 {
        let mut f = valid_features(k + 1, base + k * 10_000_000 + 3_000_000);
        // Values with many digits (the recording must keep every bit), within a pixel of the
        // consistent view (the listener checks the stereo geometry).
        f.left[1][0] += 0.123456789;
        f.left[1][1] += k as f64 / 30.0;
        if k == 4 {
            f.set_point(2, None);
        }
        feats.push(f);
    }
    let mut js = Vec::new();
    for k in 0..25u64 {
        let mut j = JointState {
            t_ns: base + k * 4_000_000,
            seq: 100 + k,
            last_command_seq: k / 2,
            mode: CommandMode::Velocity as u32,
            joints: 6,
            ..JointState::default()
        };
        for i in 0..6 {
            j.q[i] = 0.1 * i as f64 + k as f64 * 1e-3;
            j.qdot[i] = -0.25 + i as f64 / 7.0;
            j.tau[i] = 3.0 * i as f64 - 1.0 / 3.0;
        }
        js.push(j);
    }
    let mut header = vec![
        "stream",
        "t_ns",
        "t_publish_ns",
        "seq",
        "frame_id",
        "n_points",
        "valid_mask",
    ]
    .into_iter()
    .map(String::from)
    .collect::<Vec<_>>();
    for side in ["l", "r"] {
        for i in 0..8 {
            header.push(format!("{side}u{i}"));
            header.push(format!("{side}v{i}"));
        }
    }
    for n in ["q", "qdot", "tau"] {
        for j in 0..6 {
            header.push(format!("{n}{j}"));
        }
    }
    header.push("last_command_seq".into());
    header.push("mode".into());
    let mut text = header.join(",") + "\n";
    for f in &feats {
        let mut row = vec![
            "features".to_string(),
            f.t_capture_ns.to_string(),
            f.t_publish_ns.to_string(),
            f.seq.to_string(),
            f.frame_id.to_string(),
            f.n_points.to_string(),
            f.valid_mask.to_string(),
        ];
        for side in [&f.left, &f.right] {
            for p in side {
                row.push(p[0].to_string());
                row.push(p[1].to_string());
            }
        }
        row.extend(std::iter::repeat_n(String::new(), 20));
        text += &(row.join(",") + "\n");
    }
    for j in &js {
        let mut row = vec![
            "joint_state".to_string(),
            j.t_ns.to_string(),
            String::new(),
            j.seq.to_string(),
        ];
        row.extend(std::iter::repeat_n(String::new(), 3 + 32));
        for v in [&j.q, &j.qdot, &j.tau] {
            row.extend(v.iter().take(6).map(|x| x.to_string()));
        }
        row.push(j.last_command_seq.to_string());
        row.push(j.mode.to_string());
        text += &(row.join(",") + "\n");
    }
    std::fs::write(path, text).expect("write recording");
    (feats, js)
}

#[test]
fn replay_publishes_recorded_streams_in_order_and_listen_records_them_again() {
    let d = TestDomain::new("replay");
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(&d.name);
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let rec = dir.join("in.csv");
    let rec2 = dir.join("again.csv");
    let (feats, js) = write_recording(&rec);
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "test-replay").expect("node");
    let fsub = Topic::<StereoFeatures>::open(&node, &domain)
        .expect("features")
        .subscriber(None)
        .expect("subscriber");
    let jtopic = Topic::<JointState>::open(&node, &domain).expect("joint states");
    let jsub = jtopic.subscriber(None).expect("subscriber");
    let mut recorder = VccProcess::spawn(&[
        "listen",
        "--domain",
        &d.name,
        "--topics",
        "stereo_features,joint_state",
        "--record",
        rec2.to_str().unwrap(),
        "--max-rate",
        "0",
        "--count",
        "35",
    ]);
    wait_for(LONG, || (jtopic.number_of_subscribers() >= 2).then_some(()))
        .expect("the recorder did not subscribe");
    let mut replay = VccProcess::spawn(&["replay", rec.to_str().unwrap(), "--domain", &d.name]);

    let mut gf: Vec<StereoFeatures> = Vec::new();
    let mut gj: Vec<JointState> = Vec::new();
    wait_for(LONG, || {
        while let Some(r) = fsub.receive().expect("receive") {
            gf.push(r.msg);
        }
        while let Some(r) = jsub.receive().expect("receive") {
            gj.push(r.msg);
        }
        (gf.len() >= feats.len() && gj.len() >= js.len()).then_some(())
    })
    .unwrap_or_else(|| panic!("received {} features, {} joint states", gf.len(), gj.len()));
    let status = replay.wait_exit(LONG).expect("replay did not finish");
    assert!(status.success(), "{:?}", replay.errors());
    assert!(
        replay
            .lines()
            .iter()
            .any(|l| l.contains("published 10 features and 25 joint states")),
        "{:?}",
        replay.lines()
    );

    let same_f = |a: &StereoFeatures, b: &StereoFeatures| {
        (a.seq, a.frame_id, a.n_points, a.valid_mask, a.left, a.right)
            == (b.seq, b.frame_id, b.n_points, b.valid_mask, b.left, b.right)
    };
    let same_j = |a: &JointState, b: &JointState| {
        (a.seq, a.q, a.qdot, a.tau, a.last_command_seq, a.mode)
            == (b.seq, b.q, b.qdot, b.tau, b.last_command_seq, b.mode)
    };
    assert_eq!(gf.len(), feats.len());
    assert_eq!(gj.len(), js.len());
    for (g, w) in gf.iter().zip(feats.iter()) {
        assert!(same_f(g, w), "{g:?} != {w:?}");
        // Shifted to the replay clock, the capture-to-publish latency kept.
        assert_eq!(
            g.t_publish_ns - g.t_capture_ns,
            w.t_publish_ns - w.t_capture_ns
        );
        assert!(g.t_publish_ns > w.t_publish_ns);
        assert!(g.check(&lenient_features(), monotonic_ns()).is_ok());
    }
    for (g, w) in gj.iter().zip(js.iter()) {
        assert!(same_j(g, w), "{g:?} != {w:?}");
    }
    assert!(
        gf.windows(2)
            .all(|p| p[0].t_publish_ns <= p[1].t_publish_ns)
    );
    assert!(gj.windows(2).all(|p| p[0].t_ns <= p[1].t_ns));

    // What the recorder wrote replays to the same content.
    let status = recorder.wait_exit(LONG).expect("the recorder did not stop");
    assert!(status.success(), "{:?}", recorder.errors());
    let text = std::fs::read_to_string(&rec2).expect("recording");
    let rows: Vec<&str> = text.lines().collect();
    assert_eq!(rows.len(), 1 + 35, "{text}");
    assert_eq!(
        rows[0],
        std::fs::read_to_string(&rec)
            .unwrap()
            .lines()
            .next()
            .unwrap()
    );
    let n_features = rows.iter().filter(|r| r.starts_with("features,")).count();
    assert_eq!(n_features, 10);
    let mut r2 = VccProcess::spawn(&["replay", rec2.to_str().unwrap(), "--domain", &d.name]);
    let mut again: Vec<StereoFeatures> = Vec::new();
    wait_for(LONG, || {
        while let Some(r) = fsub.receive().expect("receive") {
            again.push(r.msg);
        }
        (again.len() >= feats.len()).then_some(())
    })
    .expect("second replay");
    assert!(r2.wait_exit(LONG).is_some_and(|s| s.success()));
    for (g, w) in again.iter().zip(feats.iter()) {
        assert!(same_f(g, w), "{g:?} != {w:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sim_camera_images_the_marker_pose_published_by_sim_robot() {
    let d = TestDomain::new("campose");
    let _robot = VccProcess::spawn(&["sim-robot", "--domain", &d.name, "--quiet"]);
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "test-campose").expect("node");
    let poses = Topic::<MarkerPose>::open(&node, &domain)
        .expect("poses")
        .subscriber(None)
        .expect("subscriber");
    // Wait until the holding arm has settled (its first millimetres of sag under gravity).
    let lenient = MarkerPoseRules {
        freshness: Freshness::max_age(10_000_000_000),
    };
    let mut latest: Option<MarkerPose> = None;
    let mut previous: Option<MarkerPose> = None;
    let settled = wait_for(LONG, || {
        std::thread::sleep(Duration::from_millis(100));
        while let Some(r) = poses.receive().expect("receive") {
            r.msg.check(&lenient, monotonic_ns()).expect("valid pose");
            latest = Some(r.msg);
        }
        let (Some(a), Some(b)) = (latest, previous) else {
            previous = latest;
            return None;
        };
        previous = latest;
        let moved = (0..3)
            .map(|i| (a.position[i] - b.position[i]).abs())
            .fold(0.0, f64::max);
        (moved < 1e-6).then_some(a)
    })
    .expect("the arm did not settle");
    let feats = Topic::<StereoFeatures>::open(&node, &domain)
        .expect("features")
        .subscriber(None)
        .expect("subscriber");
    let cam = VccProcess::spawn(&[
        "sim-camera",
        "--domain",
        &d.name,
        "--source",
        "robot",
        "--noise",
        "0",
        "--drop",
        "0",
        "--latency-ms",
        "0",
        "--rate",
        "50",
    ]);
    let got = receive_n(&feats, 5);
    // The arm holds still (no commands), so every frame images the settled pose: the corners of
    // the marker at the published pose, projected through rig O without noise.
    let setup = vcc_core::rigs::builtin("o").unwrap();
    let p = vcc_core::Vec3::from(settled.position);
    let r = settled.rotation;
    let rot = vcc_core::Mat3::new(
        r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
    );
    let want = vcc_core::marker::StereoObservation::project(
        &setup.rig,
        &vcc_core::marker::SquareMarker::default(),
        &p,
        &rot,
    )
    .expect("marker in view");
    for g in &got {
        let obs = g.msg.to_observation().expect("all corners");
        for (a, b) in obs
            .left
            .iter()
            .chain(obs.right.iter())
            .zip(want.left.iter().chain(want.right.iter()))
        {
            assert!((a - b).norm() < 0.01, "{a} vs {b}");
        }
    }
    assert!(
        cam.wait_line(LONG, |l| l.contains("source=robot"))
            .is_some(),
        "{:?}",
        cam.lines()
    );
}

#[test]
fn sim_camera_occluded_corner_and_dropped_frames() {
    let d = TestDomain::new("occlude");
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "test-occlude").expect("node");
    let sub = Topic::<StereoFeatures>::open(&node, &domain)
        .expect("service")
        .subscriber(None)
        .expect("subscriber");
    let _cam = VccProcess::spawn(&[
        "sim-camera",
        "--domain",
        &d.name,
        "--rate",
        "50",
        "--occlude",
        "2",
        "--drop",
        "0.5",
        "--seed",
        "7",
        "--latency-ms",
        "5",
        "--count",
        "15",
        "--quiet",
    ]);
    let got = receive_n(&sub, 15);
    let mut v = Validator::<StereoFeatures>::new(lenient_features());
    for (k, r) in got.iter().enumerate() {
        let a = v.accept(r, monotonic_ns()).expect("valid features");
        assert_eq!(a.missed, 0, "seq counts publications: no gaps");
        assert_eq!(r.msg.seq, k as u64 + 1);
        assert_eq!((r.msg.n_points, r.msg.valid_mask), (4, 0b1101));
        assert_eq!(r.msg.left[1], [0.0, 0.0]);
        assert_eq!(
            r.msg.to_observation(),
            Err(vcc_ipc::IpcError::PointMissing { index: 1 })
        );
        assert!(r.msg.t_publish_ns >= r.msg.t_capture_ns + 5_000_000);
    }
    // Dropped frames show as gaps in frame_id (half of them, seeded).
    let last = got.last().unwrap().msg.frame_id;
    assert!(last > 15, "frame ids 1..={last} for 15 published frames");
}
