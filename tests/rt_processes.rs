//! Multi-process tests of the real-time loop `vcc-rt` (issue 6) with `vcc sim-robot` and
//! `vcc sim-camera`: the demo converges, also on a parallel rig (`--rig`); the simulators, vcc-rt
//! and the demo given one configuration with an explicit base all place the robot on it; a bad
//! configuration gives exit code 64 and names the
//! field; SIGKILL of the camera -> Holding within 3 frame periods with finite commands, and
//! Servoing again after it restarts; NaN features are rejected and counted while the loop runs;
//! vcc-rt restarts (after SIGKILL and SIGTERM) while the producers run. The CPU-hog tests are in
//! `rt_overruns.rs` (their own test binary, so the hog never starves these tests' processes).
//!
//! Each test has its own domain (service prefix and iceoryx2 file prefix), bounded waits, and
//! kills its children on drop. No wall-clock assertions: counts and order only (the Holding
//! bound is checked on the loop's own cycle count since the last valid frame).

mod ipc_support;
mod rt_support;

use std::process::Command;
use std::time::{Duration, Instant};

use ipc_support::{LONG, TestDomain, VCC, VccProcess};
use rt_support::{
    DEMO_CONFIG, RtProcess, camera, demo_setting, derived_config, robot, stamped, summary_counts,
};
use vcc_ipc::Topic;
use vcc_ipc::msgs::{CommandMode, JointCommand, JointState, MarkerPose, StereoFeatures};

fn rt(d: &TestDomain) -> RtProcess {
    RtProcess::spawn(&["--config", DEMO_CONFIG, "--domain", &d.name])
}

/// `last valid frame N cycles` of a transition line.
fn cycles_since_frame(line: &str) -> u64 {
    let rest = line.split("last valid frame ").nth(1).expect("detail");
    rest.split(' ').next().unwrap().parse().expect("count")
}

/// Runs `vcc demo` in the test domain with a 120 s timeout and `args`; its standard output,
/// after asserting that it exited 0.
fn run_demo(d: &TestDomain, args: &[&str]) -> String {
    let out = Command::new(VCC)
        .args(["demo", "--domain", &d.name, "--timeout", "120"])
        .args(args)
        .output()
        .expect("run vcc demo");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "vcc demo {args:?} failed: {text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// `controller.kind = "classical"` (the 16-feature law in joint space) in the three-process
/// demo: sim-robot, sim-camera and the loop at 1 kHz with the same safety machine.
#[test]
fn classical_controller_converges_in_the_three_process_demo() {
    let d = TestDomain::new("rt-classical");
    let cfg = derived_config(
        "classical",
        &[("kind = \"kinematic\"", "kind = \"classical\"")],
    );
    let text = run_demo(&d, &["--no-plot", "--config", cfg.to_str().unwrap()]);
    assert!(text.contains("controller classical"), "{text}");
    assert!(text.contains("converged: yes"), "{text}");
    assert!(text.contains("waiting->servoing x1"), "{text}");
    let _ = std::fs::remove_file(&cfg);
}

#[test]
fn demo_converges() {
    let d = TestDomain::new("rt-demo");
    let dir = std::env::temp_dir().join(format!("vcc-rt-demo-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plot = dir.join("demo.png");
    let text = run_demo(&d, &["--plot", plot.to_str().unwrap()]);
    assert!(text.contains("converged: yes"), "{text}");
    assert!(text.contains("wake-up latency: p50"), "{text}");
    assert!(text.contains("waiting->servoing x1"), "{text}");
    let final_px: f64 = text
        .split("|e_lin| = ")
        .last()
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .expect("final error");
    assert!(final_px < 2.0, "{text}");
    assert!(plot.with_extension("csv").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The last `|e_lin| = X px` of a demo's output.
fn final_error_px(text: &str) -> f64 {
    text.split("|e_lin| = ")
        .last()
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .expect("final error")
}

#[test]
fn demo_converges_on_a_parallel_rig() {
    // configs/parallel-tuned.toml: 12 cm baseline, parallel axes, R_vl = I. The automatic base
    // must put the marker in view at the start and at the goal, and the three processes must
    // all use this rig (one effective configuration).
    let d = TestDomain::new("rt-demo-par");
    let rig = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/parallel-tuned.toml");
    let out = Command::new(VCC)
        .args([
            "demo",
            "--rig",
            rig,
            "--domain",
            &d.name,
            "--timeout",
            "120",
        ])
        .arg("--no-plot")
        .output()
        .expect("run vcc demo");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "vcc demo failed: {text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("rig `parallel-tuned`"), "{text}");
    assert!(text.contains("converged: yes"), "{text}");
    assert!(!text.contains("warning"), "{text}");
    assert!(final_error_px(&text) < 2.0, "{text}");
}

/// `[x, y, z]` after `key` in `line` (the `{:?}` of a slice).
fn vec_after(line: &str, key: &str) -> [f64; 3] {
    let rest = line
        .split(key)
        .nth(1)
        .unwrap_or_else(|| panic!("{key} in {line}"));
    let inner = rest.trim_start().trim_start_matches('[');
    let inner = inner.split(']').next().unwrap();
    let v: Vec<f64> = inner
        .split(',')
        .map(|x| x.trim().parse().unwrap_or_else(|_| panic!("{line}")))
        .collect();
    [v[0], v[1], v[2]]
}

fn dist(a: [f64; 3], b: &vcc_core::Vec3) -> f64 {
    (vcc_core::Vec3::from(a) - b).norm()
}

#[test]
fn simulators_vcc_rt_and_the_demo_use_the_same_explicit_base() {
    use vcc_core::Vec3;
    use vcc_core::control::MarkerMount;
    use vcc_core::pose::Pose;
    use vcc_core::robot::Chain;
    use vcc_core::robot::placement::{Q_START, facing_pose, placement};
    use vcc_core::so3::log;

    // Rig O's automatic base moved by (4, -3, 5) cm: the marker starts elsewhere, still in view.
    let rig = vcc_core::rigs::rig_o().unwrap();
    let mount = MarkerMount::default();
    let auto = placement(&facing_pose(&rig, &Vec3::zeros()).unwrap(), &mount).unwrap();
    let base_t = auto.t + Vec3::new(0.04, -0.03, 0.05);
    let rv = log(&auto.r).unwrap().map(f64::to_degrees);
    let explicit = format!(
        "base = \"explicit\"\nbase_position = [{:?}, {:?}, {:?}]\nbase_rotvec_deg = [{:?}, {:?}, {:?}]\n#",
        base_t.x, base_t.y, base_t.z, rv.x, rv.y, rv.z
    );
    let cfg = derived_config("explicit-base", &[("base = \"auto\"", &explicit)]);
    let cfg_s = cfg.display().to_string();
    // The marker at Q_START on that base, computed here.
    let base = Pose::new(vcc_core::so3::exp(&rv.map(f64::to_radians)), base_t).unwrap();
    let t_fo = Pose::new(mount.rot_fo, mount.r_fo).unwrap();
    let flange = Chain::ur5().flange(&vcc_core::Vec6::from(Q_START)).unwrap();
    let start = base.compose(&flange).compose(&t_fo);
    assert!(
        start.t.norm() > 0.05,
        "the explicit base must move the marker"
    );

    // vcc rt --check: the base it would run with.
    let out = rt_support::vcc_rt()
        .args(["--config", &cfg_s, "--check"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(dist(vec_after(&text, "base at"), &base_t) < 1e-12, "{text}");

    // vcc sim-robot: the base it prints and the true marker pose it publishes at rest.
    let d = TestDomain::new("rt-explicit");
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "t-explicit-pose").unwrap();
    let poses = Topic::<MarkerPose>::open(&node, &domain)
        .unwrap()
        .subscriber(None)
        .unwrap();
    let robot = VccProcess::spawn(&["sim-robot", "--domain", &d.name, "--config", &cfg_s]);
    let line = robot
        .wait_line(LONG, |l| l.starts_with("sim-robot: base at"))
        .unwrap_or_else(|| panic!("{:?} {:?}", robot.lines(), robot.errors()));
    assert!(dist(vec_after(&line, "base at"), &base_t) < 1e-12, "{line}");
    assert!(
        dist(vec_after(&line, "marker start at"), &start.t) < 1e-12,
        "{line}"
    );
    let first = ipc_support::wait_for(LONG, || poses.receive().ok().flatten())
        .expect("a marker pose from sim-robot");
    // At rest on the hold loop: within 1 mm and 0.1 deg of the start.
    let p = Vec3::from(first.msg.position);
    let r = vcc_ipc::msgs::rotation_matrix(&first.msg.rotation);
    assert!((p - start.t).norm() < 1e-3, "{p:?} vs {:?}", start.t);
    assert!(vcc_core::so3::angle(&(r * start.r.transpose())) < 0.1f64.to_radians());
    drop(poses);
    drop(node);
    drop(robot);

    // vcc sim-camera: its scripted path is about the same start.
    let cam = VccProcess::spawn(&[
        "sim-camera",
        "--domain",
        &d.name,
        "--config",
        &cfg_s,
        "--source",
        "scripted",
        "--count",
        "1",
        "--quiet",
    ]);
    let line = cam
        .wait_line(LONG, |l| l.contains("scripted path about"))
        .unwrap_or_else(|| panic!("{:?} {:?}", cam.lines(), cam.errors()));
    assert!(
        dist(vec_after(&line, "scripted path about"), &start.t) < 1e-12,
        "{line}"
    );
    drop(cam);

    // vcc demo: the one configuration it gives the three processes keeps the base.
    let out = Command::new(VCC)
        .args([
            "demo",
            "--config",
            &cfg_s,
            "--domain",
            &d.name,
            "--timeout",
            "2",
        ])
        .arg("--no-plot")
        .output()
        .expect("run vcc demo");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("base explicit"), "{text}");
    let eff = text
        .lines()
        .find_map(|l| {
            l.split("configuration of sim-robot, sim-camera and vcc rt: ")
                .nth(1)
        })
        .unwrap_or_else(|| panic!("{text}"));
    let c = vcc_rt::config::Config::load(std::path::Path::new(eff.trim())).unwrap();
    assert_eq!(c.robot.base, vcc_rt::config::BaseMode::Explicit);
    assert!(
        dist(c.robot.base_position, &base_t) < 1e-12,
        "{:?}",
        c.robot
    );
    let _ = std::fs::remove_file(&cfg);
}

#[test]
fn camera_sigkill_holds_within_3_frames_then_recovers() {
    let d = TestDomain::new("rt-camkill");
    let _robot = robot(&d);
    let cam = camera(&d);
    // The joint-state staleness limit raised from 20 to 80 cycles (below the features' 84):
    // on a loaded machine a 20 ms stall of sim-robot in the window after the SIGKILL made the
    // loop hold for `joint_state_stale` first, and the `features_stale` line this test times
    // never came (seen once with all test binaries running in parallel).
    let cfg = derived_config(
        "camkill",
        &[(
            "joint_state_stale_cycles = 20",
            "joint_state_stale_cycles = 80",
        )],
    );
    let mut rtp = RtProcess::spawn(&["--config", cfg.to_str().unwrap(), "--domain", &d.name]);
    let (_, _) = rtp
        .wait_line(0, LONG, |l| l.contains("waiting -> servoing"))
        .unwrap_or_else(|| panic!("never servoing: {:#?}", rtp.lines()));

    // Watch the commands from here on.
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "t-cmd-watch").unwrap();
    let cmd_sub = Topic::<JointCommand>::open(&node, &domain)
        .unwrap()
        .subscriber(None)
        .unwrap();
    let mut commands = 0u64;
    let drain = |commands: &mut u64| {
        while let Ok(Some(c)) = cmd_sub.receive() {
            *commands += 1;
            assert!(
                c.msg.values.iter().all(|v| v.is_finite()),
                "non-finite command {:?}",
                c.msg
            );
            assert!(CommandMode::from_u32(c.msg.mode).is_some());
        }
    };
    let mark = rtp.lines().len();
    cam.signal(libc::SIGKILL);
    let (idx, line) = rtp
        .wait_line(mark, LONG, |l| {
            l.contains("servoing -> holding (features_stale)")
        })
        .unwrap_or_else(|| panic!("never holding: {:#?}", rtp.lines()));
    drain(&mut commands);
    // 3 frame periods at 30 Hz = 100 cycles at 1 kHz.
    let n = cycles_since_frame(&line);
    assert!(n <= 100, "{line}");
    drop(cam);

    // Holding: the commands ramp down and stay finite.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(500) {
        drain(&mut commands);
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(commands > 0);

    let _cam2 = camera(&d);
    let (_, back) = rtp
        .wait_line(idx + 1, LONG, |l| l.contains("holding -> servoing"))
        .unwrap_or_else(|| panic!("never recovered: {:#?}", rtp.lines()));
    assert!(back.contains("(recovered)"), "{back}");
    drain(&mut commands);
    drop(cmd_sub);
    drop(node);

    rtp.signal(libc::SIGTERM);
    let st = rtp.wait_exit(LONG).expect("vcc-rt exits on SIGTERM");
    assert_eq!(st.code(), Some(0), "{:#?}", rtp.lines());
    let lines = rtp.lines();
    assert!(
        lines.iter().any(|l| l.starts_with("transitions:")
            && l.contains("servoing->holding")
            && l.contains("holding->servoing")),
        "{lines:#?}"
    );
    let _ = std::fs::remove_file(&cfg);
}

#[test]
fn nan_features_are_rejected_and_counted() {
    let d = TestDomain::new("rt-nan");
    let _robot = robot(&d);
    // The test is the camera: valid frames of a fixed marker view, every 10th one with a NaN.
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "t-nan-camera").unwrap();
    let f_pub = Topic::<StereoFeatures>::open(&node, &domain)
        .unwrap()
        .publisher()
        .unwrap();
    // The goal's view: the error is zero, so the arm stays where it is.
    let demo = demo_setting();
    let frame = demo.view(&demo.goal);
    let mut rtp = RtProcess::spawn(&[
        "--config",
        DEMO_CONFIG,
        "--domain",
        &d.name,
        "--summary",
        &std::env::temp_dir()
            .join(format!("vcc-rt-nan-{}.json", std::process::id()))
            .display()
            .to_string(),
    ]);
    let mut seq = 0u64;
    let mut nan_sent = 0u64;
    let t0 = Instant::now();
    let mut servoing = false;
    while t0.elapsed() < LONG {
        seq += 1;
        let mut f = stamped(&frame, seq);
        if servoing && seq.is_multiple_of(10) {
            f.left[2] = [f64::NAN, 100.0];
            nan_sent += 1;
        }
        f_pub.update_connections().unwrap();
        f_pub.publish(&f).unwrap();
        std::thread::sleep(Duration::from_millis(33));
        servoing = servoing
            || rtp
                .lines()
                .iter()
                .any(|l| l.contains("waiting -> servoing"));
        if nan_sent >= 5 {
            break;
        }
    }
    assert_eq!(nan_sent, 5, "{:#?}", rtp.lines());
    // A few more good frames for the recovery.
    for _ in 0..10 {
        seq += 1;
        f_pub.publish(&stamped(&frame, seq)).unwrap();
        std::thread::sleep(Duration::from_millis(33));
    }
    rtp.signal(libc::SIGTERM);
    let st = rtp.wait_exit(LONG).expect("exit");
    assert_eq!(st.code(), Some(0), "{:#?}", rtp.lines());
    let lines = rtp.lines();
    let counts = lines
        .iter()
        .find(|l| l.starts_with("features accepted"))
        .expect("summary");
    // Every NaN frame was rejected for its NaN. On a loaded machine a frame or a joint state
    // can also be read after its age limit (a stale rejection, a correct hold): allowed, but
    // every hold must have recovered and nothing may have faulted.
    let rejected = summary_counts(&lines, "rejected by cause:", Some("features"));
    assert_eq!(rejected.get("non_finite"), Some(&nan_sent), "{lines:#?}");
    let reasons = summary_counts(&lines, "reasons:", None);
    let n = |k: &str| reasons.get(k).copied().unwrap_or(0);
    assert!(n("features_invalid") >= nan_sent, "{reasons:?}");
    let holds: u64 = [
        "features_invalid",
        "features_stale",
        "joint_state_invalid",
        "joint_state_stale",
        "near_singular",
    ]
    .iter()
    .map(|k| n(k))
    .sum();
    // Every hold recovered, except one still open at the end (a late hiccup) if it ends there.
    let open = lines.iter().any(|l| l.starts_with("final state holding")) as u64;
    assert!(
        lines.iter().any(|l| l.starts_with("final state servoing")) || open == 1,
        "{lines:#?}"
    );
    assert_eq!(n("recovered") + open, holds, "{reasons:?}");
    // The loop kept cycling: every cycle published a command.
    let cyc = lines.iter().find(|l| l.starts_with("vcc-rt: ")).unwrap();
    let cycles: u64 = cyc
        .trim_start_matches("vcc-rt: ")
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    let sent: u64 = counts
        .split("commands sent ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap();
    assert!(sent >= cycles, "{cyc} / {counts}");
}

#[test]
fn restarting_vcc_rt_while_the_producers_run() {
    let d = TestDomain::new("rt-restart");
    let _robot = robot(&d);
    let _cam = camera(&d);
    // A hard kill leaves a dead node holding the only JointCommand publisher slot: the next
    // vcc-rt can only reach Servoing (it publishes commands) after the dead node's resources
    // were removed at its start. Then a clean stop and a third start.
    for (round, sig) in [(0, libc::SIGKILL), (1, libc::SIGTERM), (2, libc::SIGTERM)] {
        let mut rtp = rt(&d);
        rtp.wait_line(0, LONG, |l| l.contains("waiting -> servoing"))
            .unwrap_or_else(|| panic!("round {round}: never servoing: {:#?}", rtp.lines()));
        rtp.signal(sig);
        let st = rtp.wait_exit(LONG).expect("exits");
        if sig == libc::SIGTERM {
            assert_eq!(st.code(), Some(0), "{:#?}", rtp.lines());
        }
    }
}

/// `setpriv` without CAP_SYS_NICE: SCHED_FIFO is refused as on a machine without real-time
/// privileges (skipped if `setpriv` is missing).
fn without_sys_nice(args: &[&str]) -> Option<std::process::Output> {
    let out = Command::new("setpriv")
        .args([
            "--inh-caps=-sys_nice",
            "--bounding-set=-sys_nice",
            VCC,
            "rt",
        ])
        .args(args)
        .output()
        .ok()?;
    Some(out)
}

#[test]
fn realtime_required_but_refused_exits_70_and_warn_goes_on() {
    let d = TestDomain::new("rt-noprio");
    let dir = std::env::temp_dir().join(format!("vcc-rt-noprio-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(DEMO_CONFIG).unwrap();
    let require = dir.join("require.toml");
    std::fs::write(
        &require,
        text.replace("realtime = \"warn\"", "realtime = \"require\""),
    )
    .unwrap();
    let req = require.display().to_string();
    let Some(out) = without_sys_nice(&["--config", &req, "--domain", &d.name, "--duration", "1"])
    else {
        eprintln!("setpriv not available: skipped");
        return;
    };
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(70), "{err}");
    assert!(
        err.contains("real-time set-up required but refused"),
        "{err}"
    );
    // The default (warn): the same refusal is logged and the loop runs (no producers: Waiting).
    let out = without_sys_nice(&[
        "--config",
        DEMO_CONFIG,
        "--domain",
        &d.name,
        "--duration",
        "0.5",
    ])
    .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{err}{text}");
    assert!(err.contains("SCHED_FIFO priority 80 refused"), "{err}");
    assert!(err.contains("without full real-time privileges"), "{err}");
    assert!(text.contains("500 cycles at 1000 Hz"), "{text}");
    assert!(text.contains("final state waiting"), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn targets_sent_at_run_time_are_servoed_to_and_a_bad_one_is_refused() {
    let d = TestDomain::new("rt-target");
    let _robot = robot(&d);
    let _cam = camera(&d);
    let mut rtp = rt(&d);
    rtp.wait_line(0, LONG, |l| l.contains("waiting -> servoing"))
        .unwrap_or_else(|| panic!("never servoing: {:#?}", rtp.lines()));

    // A goal 2 cm beside the configuration's, 5 deg more about the marker's z.
    let goal = demo_setting().goal;
    let r = goal.r * vcc_core::so3::exp(&vcc_core::Vec3::new(0.0, 0.0, 5f64.to_radians()));
    let p = goal.t + vcc_core::Vec3::new(0.02, 0.0, 0.0);
    let rv = vcc_core::so3::log(&r).unwrap().map(f64::to_degrees);
    let csv = |v: &vcc_core::Vec3| format!("{},{},{}", v.x, v.y, v.z);
    let out = Command::new(VCC)
        .args(["target", "--domain", &d.name, "--position", &csv(&p)])
        .args(["--rotvec-deg", &csv(&rv)])
        .output()
        .expect("run vcc target");
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "vcc target failed: {said}\n{}\n{:#?}",
        String::from_utf8_lossy(&out.stderr),
        rtp.lines()
    );
    assert!(said.contains("the controller took the target"), "{said}");

    // The marker reaches the new goal (the simulator publishes its true pose).
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "t-target-watch").unwrap();
    let poses = Topic::<MarkerPose>::open(&node, &domain)
        .unwrap()
        .subscriber(None)
        .unwrap();
    let t0 = Instant::now();
    let (mut dp, mut dr) = (f64::INFINITY, f64::INFINITY);
    while t0.elapsed() < LONG && !(dp < 2e-3 && dr < 0.5) {
        if let Ok(Some((m, _))) = poses.receive_latest() {
            let at = vcc_core::Vec3::from(m.msg.position);
            let rm = vcc_ipc::msgs::rotation_matrix(&m.msg.rotation);
            dp = (at - p).norm();
            dr = vcc_core::so3::log(&(r.transpose() * rm))
                .map_or(f64::INFINITY, |w| w.norm().to_degrees());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        dp < 2e-3 && dr < 0.5,
        "not at the new goal: {dp} m, {dr} deg off\n{:#?}",
        rtp.lines()
    );
    drop(poses);
    drop(node);

    // A goal out of view is refused, and the controller keeps its reference.
    let far = p + vcc_core::Vec3::new(0.0, 3.0, 0.0);
    let out = Command::new(VCC)
        .args(["target", "--domain", &d.name, "--position", &csv(&far)])
        .args(["--rotvec-deg", &csv(&rv)])
        .output()
        .expect("run vcc target");
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("rejected the target"),
        "{out:?}"
    );

    // Teach by showing: the current view as the target (the arm stays where it is).
    let out = Command::new(VCC)
        .args(["target", "--domain", &d.name, "--snapshot"])
        .output()
        .expect("run vcc target --snapshot");
    assert!(out.status.success(), "{out:?}\n{:#?}", rtp.lines());

    rtp.signal(libc::SIGTERM);
    let st = rtp.wait_exit(LONG).expect("exit");
    assert_eq!(st.code(), Some(0), "{:#?}", rtp.lines());
    let lines = rtp.lines();
    let has = |p: &dyn Fn(&str) -> bool| lines.iter().any(|l| p(l));
    assert!(
        has(&|l| l.contains("target seq 1 (pose) accepted")),
        "{lines:#?}"
    );
    assert!(
        has(&|l| l.contains("target seq 1 (pose) rejected") && l.contains("out_of_range")),
        "{lines:#?}"
    );
    assert!(
        has(&|l| l.contains("target seq 1 (features) accepted")),
        "{lines:#?}"
    );
    assert!(
        has(&|l| l.starts_with("targets accepted 2 rejected 1; in force: target seq 1")),
        "{lines:#?}"
    );
}

#[test]
fn sigusr1_clears_a_latched_fault_and_the_loop_servos_again() {
    let d = TestDomain::new("rt-reset");
    let domain = d.domain();
    // The test is robot and camera: the arm at rest at q_ref, seen by the camera; one joint
    // state reports an overspeed, which latches a fault.
    let demo = demo_setting();
    let q = demo.cfg.robot.q_ref;
    let frame = demo.view(&demo.chain.marker_pose(&vcc_core::Vec6::from(q)).unwrap());
    let (node, _) = vcc_ipc::create_node(&domain, "t-reset-producers").unwrap();
    let f_pub = Topic::<StereoFeatures>::open(&node, &domain)
        .unwrap()
        .publisher()
        .unwrap();
    let j_pub = Topic::<JointState>::open(&node, &domain)
        .unwrap()
        .publisher()
        .unwrap();
    let mut rtp = rt(&d);

    // Phases: 0 until Servoing, 1 overspeed sent until Fault, 2 SIGUSR1 sent until the reset
    // is logged, 3 until Servoing again.
    let mut phase = 0;
    let mut mark = 0;
    let (mut fseq, mut jseq) = (0u64, 0u64);
    let t0 = Instant::now();
    while phase < 4 {
        assert!(
            t0.elapsed() < LONG,
            "stuck in phase {phase}: {:#?}",
            rtp.lines()
        );
        for _ in 0..33 {
            jseq += 1;
            let mut js = JointState {
                t_ns: vcc_ipc::clock::monotonic_ns(),
                seq: jseq,
                joints: 6,
                q: vcc_ipc::msgs::joint_array(&q),
                ..JointState::default()
            };
            if phase == 1 {
                js.qdot[0] = 3.0; // limit 1 rad/s x overspeed factor 1.5
            }
            j_pub.update_connections().unwrap();
            j_pub.publish(&js).unwrap();
            std::thread::sleep(Duration::from_millis(1));
        }
        fseq += 1;
        f_pub.update_connections().unwrap();
        f_pub.publish(&stamped(&frame, fseq)).unwrap();
        let lines = rtp.lines();
        let seen = |from: usize, what: &str| {
            lines
                .iter()
                .enumerate()
                .skip(from)
                .find(|(_, l)| l.contains(what))
                .map(|(i, _)| i)
        };
        let next = match phase {
            0 => seen(mark, "waiting -> servoing"),
            1 => seen(mark, "-> fault (limit_violated)"),
            2 => seen(mark, "fault -> waiting (fault_reset)"),
            _ => seen(mark, "waiting -> servoing"),
        };
        if let Some(i) = next {
            mark = i + 1;
            phase += 1;
            if phase == 2 {
                rtp.signal(libc::SIGUSR1);
            }
        }
    }
    rtp.signal(libc::SIGTERM);
    let st = rtp.wait_exit(LONG).expect("exit");
    // No fault latched at the end: exit 0, not 71.
    assert_eq!(st.code(), Some(0), "{:#?}", rtp.lines());
    let lines = rtp.lines();
    let tr = lines
        .iter()
        .find(|l| l.starts_with("transitions:"))
        .expect("summary");
    assert!(
        tr.contains("servoing->fault x1")
            && tr.contains("fault->waiting x1")
            && tr.contains("waiting->servoing x2"),
        "{tr}"
    );
}

#[test]
fn the_torque_controller_holds_in_torque_mode_when_the_camera_dies() {
    let d = TestDomain::new("rt-torquehold");
    let _robot = robot(&d);
    let cam = camera(&d);
    let cfg = derived_config(
        "torquehold",
        &[
            ("kind = \"kinematic\"", "kind = \"smc\""),
            ("torque_hold = \"velocity\"", "torque_hold = \"torque\""),
        ],
    );
    let mut rtp = RtProcess::spawn(&["--config", &cfg.display().to_string(), "--domain", &d.name]);
    rtp.wait_line(0, LONG, |l| l.contains("waiting -> servoing"))
        .unwrap_or_else(|| panic!("never servoing: {:#?}", rtp.lines()));
    let domain = d.domain();
    let (node, _) = vcc_ipc::create_node(&domain, "t-torquehold-watch").unwrap();
    let commands = Topic::<JointCommand>::open(&node, &domain)
        .unwrap()
        .subscriber(None)
        .unwrap();
    let states = Topic::<JointState>::open(&node, &domain)
        .unwrap()
        .subscriber(None)
        .unwrap();
    // Let it servo (and move) for a while, then take the camera away.
    std::thread::sleep(Duration::from_millis(500));
    let mark = rtp.lines().len();
    cam.signal(libc::SIGKILL);
    rtp.wait_line(mark, LONG, |l| {
        l.contains("servoing -> holding (features_stale)")
    })
    .unwrap_or_else(|| panic!("never holding: {:#?}", rtp.lines()));
    drop(cam);
    while commands.receive().unwrap().is_some() {}

    // Holding, 2 s: torque commands only, finite and within the limits; the arm comes to rest
    // and stays there.
    let limits = cfg_torque_limits();
    let (mut n_torque, mut n_other) = (0u64, 0u64);
    let mut last_q = None;
    let mut q_at_1500ms = None;
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(2000) {
        while let Some(c) = commands.receive().unwrap() {
            if c.msg.mode == CommandMode::Torque as u32 {
                n_torque += 1;
                for (v, l) in c.msg.values.iter().zip(limits.iter()) {
                    assert!(v.is_finite() && v.abs() <= *l + 1e-9, "{:?}", c.msg);
                }
            } else {
                n_other += 1;
            }
        }
        if let Ok(Some((s, _))) = states.receive_latest() {
            last_q = Some(s.msg);
            if q_at_1500ms.is_none() && t0.elapsed() > Duration::from_millis(1500) {
                q_at_1500ms = Some(s.msg.q);
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(
        n_torque > 1000 && n_other == 0,
        "{n_torque} torque, {n_other} other commands"
    );
    let js = last_q.expect("joint states");
    let speed = js.qdot.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(
        speed < 0.01,
        "not at rest after 2 s of holding: {:?}",
        js.qdot
    );
    let q0 = q_at_1500ms.expect("a joint state after 1.5 s");
    let drift =
        js.q.iter()
            .zip(q0.iter())
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    eprintln!(
        "torque hold: max speed {speed:.2e} rad/s after 2 s, drift {drift:.2e} rad in the last 0.5 s"
    );
    assert!(
        drift < 5e-4,
        "drifting while holding: {drift} rad in 0.5 s: {:?} -> {:?} (qdot {:?})",
        q0,
        js.q,
        js.qdot
    );

    // The camera back: servoing again; at the end the last command is a hold.
    let _cam2 = camera(&d);
    rtp.wait_line(mark, LONG, |l| l.contains("holding -> servoing"))
        .unwrap_or_else(|| panic!("never recovered: {:#?}", rtp.lines()));
    rtp.signal(libc::SIGTERM);
    let st = rtp.wait_exit(LONG).expect("exit");
    assert_eq!(st.code(), Some(0), "{:#?}", rtp.lines());
    let mut last = None;
    while let Some(c) = commands.receive().unwrap() {
        last = Some(c.msg);
    }
    assert_eq!(
        last.map(|c| c.mode),
        Some(CommandMode::Hold as u32),
        "{last:?}"
    );
    let _ = std::fs::remove_file(&cfg);
}

/// The demo configuration's torque limits, N m.
fn cfg_torque_limits() -> [f64; 6] {
    vcc_rt::config::Config::load(std::path::Path::new(DEMO_CONFIG))
        .unwrap()
        .limits
        .torque
        .six()
}
