//! End-to-end test of the Python side: installs the pinned `iceoryx2` wheel into a virtual
//! environment (`ipc_bridge/python/setup_venv.sh`), runs the example feature producer
//! (`ipc_bridge/python/feature_producer.py`) and checks that a Rust subscriber receives every
//! sample, in order, with content identical to the producer's formula; then runs the example
//! listener (`ipc_bridge/python/listener.py`) against a Rust `JointCommand` publisher and checks
//! every field it prints, to the last bit; and checks that the Python helpers refuse a squatted
//! service and an empty management segment as the Rust side does.

mod ipc_support;

use std::process::{Command, Stdio};
use std::time::Duration;

use ipc_support::{LONG, TestDomain};
use vcc_ipc::msgs::{JointCommand, MAX_POINTS, StereoFeatures};
use vcc_ipc::validate::{FeatureRules, Freshness, Validator};
use vcc_ipc::{Topic, clock::monotonic_ns};

use ipc_support::{PY_DIR, venv_python};

/// The content `feature_producer.make_sample` writes for `seq` (times excluded).
fn expected_features(seq: u64) -> StereoFeatures {
    let mut s = StereoFeatures {
        seq,
        frame_id: seq + 1000,
        ..StereoFeatures::default()
    };
    let n = 4 + seq % 5;
    s.n_points = n as u32;
    let mut mask: u32 = (1u32 << n) - 1;
    if seq.is_multiple_of(3) {
        mask &= !(1u32 << (seq % n));
    }
    s.valid_mask = mask;
    for i in 0..n as usize {
        if mask & (1 << i) != 0 {
            let u = (100 + 10 * i) as f64 + (seq % 64) as f64 / 32.0;
            let v = (50 + 20 * i) as f64 + (seq % 7) as f64 / 2.0;
            s.left[i] = [u, v];
            s.right[i] = [u + 30.25, v - 1.5];
        }
    }
    s
}

#[test]
fn python_producer_samples_arrive_complete_and_identical() {
    const N: u64 = 300;
    let python = venv_python();
    let d = TestDomain::new("python");
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "test-python-subscriber").expect("node");
    let topic = Topic::<StereoFeatures>::open(&node, &domain).expect("service");
    let sub = topic.subscriber(None).expect("subscriber");
    // Generous age limit: the check is on content, not on this machine's scheduling.
    let rules = FeatureRules {
        freshness: Freshness::max_age(10_000_000_000),
        ..FeatureRules::REFERENCE
    };
    let mut validator = Validator::<StereoFeatures>::new(rules);

    let mut child = Command::new(&python)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .arg(format!("{PY_DIR}/feature_producer.py"))
        .args([
            "--domain",
            &d.name,
            "--count",
            &N.to_string(),
            "--rate",
            "200",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the Python producer");
    struct Kill<'a>(&'a mut std::process::Child);
    impl Drop for Kill<'_> {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let guard = Kill(&mut child);

    let mut got: Vec<StereoFeatures> = Vec::new();
    let t0 = std::time::Instant::now();
    let mut exited_at = None;
    while (got.len() as u64) < N && t0.elapsed() < LONG {
        match sub.receive().expect("receive") {
            Some(r) => {
                validator
                    .accept(&r, monotonic_ns())
                    .unwrap_or_else(|e| panic!("sample {} rejected: {e}", r.msg.seq));
                got.push(r.msg);
            }
            None => {
                if exited_at.is_none() && matches!(guard.0.try_wait(), Ok(Some(_))) {
                    exited_at = Some(std::time::Instant::now());
                }
                // After the producer exits, anything still buffered arrives at once.
                if exited_at.is_some_and(|t| t.elapsed() > Duration::from_secs(1)) {
                    break;
                }
                std::thread::sleep(Duration::from_micros(200));
            }
        }
    }
    let status = loop {
        if let Ok(Some(s)) = guard.0.try_wait() {
            break s;
        }
        assert!(t0.elapsed() < LONG, "the Python producer did not exit");
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut stdout = String::new();
    let mut stderr = String::new();
    use std::io::Read;
    if let Some(mut o) = guard.0.stdout.take() {
        o.read_to_string(&mut stdout).ok();
    }
    if let Some(mut e) = guard.0.stderr.take() {
        e.read_to_string(&mut stderr).ok();
    }
    assert!(status.success(), "producer failed: {status:?}\n{stderr}");
    assert!(
        stdout.contains(&format!("published {N} samples")),
        "producer said: {stdout}"
    );

    assert_eq!(got.len() as u64, N, "received {} of {N} samples", got.len());
    for (k, s) in got.iter().enumerate() {
        let seq = k as u64 + 1;
        let want = expected_features(seq);
        assert_eq!(s.seq, seq, "order");
        assert_eq!(s.frame_id, want.frame_id, "seq {seq}");
        assert_eq!(s.n_points, want.n_points, "seq {seq}");
        assert_eq!(s.valid_mask, want.valid_mask, "seq {seq}");
        for i in 0..MAX_POINTS {
            for c in 0..2 {
                assert_eq!(
                    s.left[i][c].to_bits(),
                    want.left[i][c].to_bits(),
                    "seq {seq} left[{i}][{c}]"
                );
                assert_eq!(
                    s.right[i][c].to_bits(),
                    want.right[i][c].to_bits(),
                    "seq {seq} right[{i}][{c}]"
                );
            }
        }
        assert_eq!(s.t_publish_ns - s.t_capture_ns, 5_000_000, "seq {seq}");
    }
    let stats = validator.stats();
    assert_eq!((stats.accepted, stats.rejected, stats.missed), (N, 0, 0));
}

/// The `JointCommand` the Rust side publishes as sample `seq` (values with no short binary
/// form, so the JSON round trip through Python is checked to the last bit).
fn command(seq: u64) -> JointCommand {
    let mut values = [0.0; vcc_ipc::msgs::JOINTS];
    for (i, v) in values.iter_mut().enumerate() {
        *v = seq as f64 / 3.0 - i as f64 * 0.1 + 1e-9 * seq as f64;
    }
    JointCommand {
        t_ns: 1_000_000_000 + seq,
        seq,
        session: 0x8000_0000_0000_0001 ^ seq,
        cycle: 10 * seq,
        state_seq: seq + 7,
        mode: (seq % 3) as u32,
        joints: vcc_ipc::msgs::JOINTS as u32,
        values: vcc_ipc::msgs::joint_array(&values),
    }
}

#[test]
fn python_listener_prints_every_command_exactly() {
    use std::io::{BufRead, BufReader};
    const N: u64 = 50;
    let python = venv_python();
    let d = TestDomain::new("pylisten");
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "test-python-commander").expect("node");
    let topic = Topic::<JointCommand>::open(&node, &domain).expect("service");
    let publisher = topic.publisher().expect("publisher");

    let mut child = Command::new(&python)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .arg(format!("{PY_DIR}/listener.py"))
        .args(["--domain", &d.name, "--service", "joint_command"])
        .args(["--count", &N.to_string(), "--timeout", "60"])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start the Python listener");
    struct Kill(std::process::Child);
    impl Drop for Kill {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let mut lines = BufReader::new(child.stdout.take().expect("stdout")).lines();
    let mut guard = Kill(child);
    let mut next_line = || -> serde_json::Value {
        let line = lines
            .next()
            .expect("the listener ended early")
            .expect("read a line");
        serde_json::from_str(&line).unwrap_or_else(|e| panic!("not JSON ({e}): {line}"))
    };
    assert_eq!(next_line(), serde_json::json!({"ready": true}));
    let t0 = std::time::Instant::now();
    while topic.number_of_subscribers() == 0 {
        assert!(t0.elapsed() < LONG, "the listener never subscribed");
        std::thread::sleep(Duration::from_millis(5));
    }
    publisher.update_connections().expect("connect");

    // Lockstep: the next command only after the listener printed the previous one (the service
    // keeps no history and a buffer of 4, so this checks content, not this machine's scheduling).
    for seq in 1..=N {
        let sent = command(seq);
        assert_eq!(publisher.publish(&sent).expect("publish"), 1, "seq {seq}");
        let got = next_line();
        let u = |k: &str| got[k].as_u64().unwrap_or_else(|| panic!("{k}: {got}"));
        assert_eq!(
            (u("t_ns"), u("seq"), u("cycle"), u("state_seq")),
            (sent.t_ns, sent.seq, sent.cycle, sent.state_seq),
            "{got}"
        );
        assert_eq!((u("mode"), u("joints")), (sent.mode as u64, 6), "{got}");
        assert_eq!(u("session"), sent.session, "{got}");
        let values: Vec<f64> = got["values"]
            .as_array()
            .expect("values")
            .iter()
            .map(|v| v.as_f64().expect("a number"))
            .collect();
        assert_eq!(values.len(), sent.values.len());
        for (i, (a, b)) in values.iter().zip(sent.values.iter()).enumerate() {
            assert_eq!(
                a.to_bits(),
                b.to_bits(),
                "seq {seq} values[{i}]: {a} vs {b}"
            );
        }
    }
    let t0 = std::time::Instant::now();
    let status = loop {
        if let Ok(Some(s)) = guard.0.try_wait() {
            break s;
        }
        assert!(t0.elapsed() < LONG, "the Python listener did not exit");
        std::thread::sleep(Duration::from_millis(10));
    };
    assert!(status.success(), "listener failed: {status:?}");
}

/// Runs the Python producer in `d` and returns its exit status and standard error (bounded).
fn run_producer(python: &str, d: &TestDomain) -> (std::process::ExitStatus, String) {
    let mut child = Command::new(python)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .arg(format!("{PY_DIR}/feature_producer.py"))
        .args(["--domain", &d.name, "--count", "10"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the Python producer");
    let t0 = std::time::Instant::now();
    let status = loop {
        if let Ok(Some(s)) = child.try_wait() {
            break s;
        }
        if t0.elapsed() > LONG {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the Python producer hangs");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut err = String::new();
    use std::io::Read;
    let _ = child
        .stderr
        .take()
        .expect("stderr")
        .read_to_string(&mut err);
    (status, err)
}

/// The Python helpers refuse what the Rust side refuses: a feature service created first with
/// other settings (`max_publishers = 4`), naming the service and the setting, and an empty file
/// under the domain's management-segment name, naming the file, instead of hanging.
#[test]
fn python_producer_refuses_a_squatted_service_and_an_empty_segment() {
    let python = venv_python();
    let d = TestDomain::new("pysquat");
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "test-python-squatter").expect("node");
    let q = vcc_ipc::Qos::of(vcc_ipc::ServiceKind::StereoFeatures);
    let squat = node
        .service_builder(
            &domain
                .service_name(vcc_ipc::ServiceKind::StereoFeatures)
                .unwrap(),
        )
        .publish_subscribe::<StereoFeatures>()
        .enable_safe_overflow(q.safe_overflow)
        .history_size(q.history_size)
        .subscriber_max_buffer_size(q.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(q.subscriber_max_borrowed_samples)
        .max_publishers(4)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .create()
        .expect("squat");
    let (status, err) = run_producer(&python, &d);
    assert!(!status.success(), "{err}");
    assert!(
        err.contains("QosMismatch")
            && err.contains("service camera/stereo_features has max_publishers = 4"),
        "{err}"
    );
    drop(squat);
    drop(node);

    let e = TestDomain::new("pyempty");
    let mgmt = std::fs::read_dir("/dev/shm")
        .expect("/dev/shm")
        .flatten()
        .map(|f| f.file_name().to_string_lossy().into_owned())
        .find(|n| n.starts_with(&d.prefix()) && n.ends_with(".global_mgmt"))
        .expect("the first domain's management segment");
    let path = format!("/dev/shm/{}{}", e.prefix(), &mgmt[d.prefix().len()..]);
    std::fs::write(&path, b"").expect("create the empty file");
    let (status, err) = run_producer(&python, &e);
    let _ = std::fs::remove_file(&path);
    assert!(!status.success(), "{err}");
    assert!(
        err.contains("UnusableFile") && err.contains(&path) && err.contains("empty"),
        "{err}"
    );
}
