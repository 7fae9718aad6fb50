//! The loop thread formats and logs nothing once armed: every log line of a run (state
//! transitions, the wait reasons, the fault reset) comes from the status/log thread, for the
//! 6-joint and the 7-joint arm alike, both through `vcc_rt::app::run`. A counting `log::Log`
//! records the thread of each record; the run has Waiting -> Servoing, a position-limit fault,
//! a SIGUSR1 fault reset and Servoing again, driven by joint states and frames this test
//! publishes. The same run checks that the process publishes `ControllerStatus` reaching
//! `running` (what `vcc monitor` and `vcc demo` wait for).
//!
//! One test function (the logger is global to the process): 6 joints, then 7.

use std::path::Path;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::pose::Pose;
use vcc_core::rigs::RigSetup;
use vcc_ipc::msgs::{ControllerStatus, JointState, MAX_JOINTS, StereoFeatures};
use vcc_ipc::{Domain, Topic};
use vcc_rt::app::{self, LoopCycle};
use vcc_rt::config::Config;

/// Every record: the thread's name and the message.
struct Recorder(Mutex<Vec<(String, String)>>);

impl log::Log for Recorder {
    fn enabled(&self, _: &log::Metadata<'_>) -> bool {
        true
    }
    fn log(&self, r: &log::Record<'_>) {
        let name = std::thread::current()
            .name()
            .unwrap_or("<unnamed>")
            .to_owned();
        if let Ok(mut v) = self.0.lock() {
            v.push((name, r.args().to_string()));
        }
    }
    fn flush(&self) {}
}

static RECORDER: Recorder = Recorder(Mutex::new(Vec::new()));

fn config(domain: &str, model: Option<&str>) -> Config {
    let mut c = Config::from_toml("rig = \"o\"\n").unwrap();
    c.robot.model = model.map(str::to_owned);
    c.ipc.domain = domain.to_owned();
    c.loop_.realtime = vcc_rt::config::RealtimeMode::Off;
    // long enough for running -> fault -> reset -> running (about 1 s) on a loaded machine
    c.loop_.duration_s = 4.0;
    c.loop_.status_every = 20;
    c
}

/// Publishes joint states `q` (joint 1 at `q_bad`, beyond its position limit, from the first
/// `running` status until a `fault` status) and 30 Hz frames of `pose` until `done`, watching
/// `ControllerStatus`: the state names seen in order (consecutive repeats once). Sends SIGUSR1
/// 50 ms after a fault is published.
fn drive(
    domain: &Domain,
    rig: &RigSetup,
    marker: &SquareMarker,
    pose: &Pose,
    q: &[f64],
    q_bad: f64,
    done: &std::sync::atomic::AtomicBool,
) -> Vec<String> {
    let (node, _) = vcc_ipc::create_node(domain, "quiet-driver").unwrap();
    let j_pub = Topic::<JointState>::open(&node, domain)
        .unwrap()
        .publisher()
        .unwrap();
    let f_pub = Topic::<StereoFeatures>::open(&node, domain)
        .unwrap()
        .publisher()
        .unwrap();
    let s_sub = Topic::<ControllerStatus>::open(&node, domain)
        .unwrap()
        .subscriber(None)
        .unwrap();
    let obs = StereoObservation::project(&rig.rig, marker, &pose.t, &pose.r).unwrap();
    let mut frame = StereoFeatures::default();
    frame.set_observation(&obs);
    let mut states: Vec<String> = Vec::new();
    let (mut seq, mut fseq, mut last_frame_ns) = (0u64, 0u64, 0u64);
    // 0: until running, 1: bad joint states until fault, 2: good ones again, 3: reset sent
    let mut phase = 0;
    let mut servo_again = false;
    let mut fault_seen = None;
    let t0 = Instant::now();
    while !done.load(std::sync::atomic::Ordering::Acquire) && t0.elapsed() < Duration::from_secs(25)
    {
        let _ = j_pub.update_connections();
        let _ = f_pub.update_connections();
        let _ = s_sub.update_connections();
        let now = vcc_ipc::clock::monotonic_ns();
        seq += 1;
        let mut js = JointState {
            t_ns: now,
            seq,
            joints: q.len() as u32,
            ..JointState::default()
        };
        js.q[..q.len()].copy_from_slice(q);
        if phase == 1 {
            js.q[0] = q_bad;
        }
        let _ = j_pub.publish(&js);
        if now.saturating_sub(last_frame_ns) >= 33_000_000 {
            last_frame_ns = now;
            fseq += 1;
            let mut f = frame;
            f.seq = fseq;
            f.frame_id = fseq;
            f.t_capture_ns = now.saturating_sub(10_000_000);
            f.t_publish_ns = now;
            let _ = f_pub.publish(&f);
        }
        while let Ok(Some(s)) = s_sub.receive() {
            let name = s.msg.state_name().to_owned();
            if states.last() != Some(&name) {
                states.push(name.clone());
            }
            match (phase, name.as_str()) {
                (0, "running") => phase = 1,
                (1, "fault") => {
                    phase = 2;
                    fault_seen = Some(Instant::now());
                }
                (3, "running") => servo_again = true,
                // (4: running again; the joint states and frames go on until the run ends)
                _ => {}
            }
        }
        // the reset once good joint states have replaced the bad ones for 50 ms
        if phase == 2 && fault_seen.is_some_and(|t| t.elapsed() > Duration::from_millis(50)) {
            phase = 3;
            // SAFETY: kill on this process with SIGUSR1, whose handler vcc-rt installed (it
            // only sets an atomic flag).
            unsafe { libc::kill(libc::getpid(), libc::SIGUSR1) };
        }
        if servo_again {
            phase = 4;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(q.len() <= MAX_JOINTS);
    drop((j_pub, f_pub, s_sub));
    drop(node);
    states
}

/// Runs `cycle` through `app::run` (for `loop.duration_s`) while [`drive`] feeds it; checks
/// the states published, the transitions counted and the threads of the log records.
#[allow(clippy::too_many_arguments)]
fn run_case<C: LoopCycle + Send>(
    label: &str,
    cfg: &Config,
    cycle: C,
    rig: &RigSetup,
    marker: &SquareMarker,
    pose: &Pose,
    q: &[f64],
    q_bad: f64,
) {
    RECORDER.0.lock().unwrap().clear();
    let domain = Domain::new(&cfg.ipc.domain).unwrap();
    let done = std::sync::atomic::AtomicBool::new(false);
    let (summary, states) = std::thread::scope(|s| {
        let driver = s.spawn(|| drive(&domain, rig, marker, pose, q, q_bad, &done));
        let r = app::run(cfg, cycle);
        done.store(true, std::sync::atomic::Ordering::Release);
        (r, driver.join().unwrap())
    });
    let summary = summary.unwrap_or_else(|e| panic!("{label}: {e}"));
    // ControllerStatus reached running, the fault, and running again after the reset
    let i = states.iter().position(|s| s == "running");
    let j = states.iter().position(|s| s == "fault");
    let k = states.iter().rposition(|s| s == "running");
    assert!(
        matches!((i, j, k), (Some(i), Some(j), Some(k)) if i < j && j < k),
        "{label}: states published {states:?}; log {:?}",
        RECORDER.0.lock().map(|r| r.clone()).unwrap_or_default()
    );
    let count = |from: &str, to: &str| {
        summary
            .transitions
            .iter()
            .find(|t| t.from == from && t.to == to)
            .map_or(0, |t| t.count)
    };
    assert!(
        count("waiting", "servoing") >= 2,
        "{label}: {:?}",
        summary.transitions
    );
    assert_eq!(
        count("fault", "waiting"),
        1,
        "{label}: {:?}",
        summary.transitions
    );
    assert!(summary.servo_cycles > 0, "{label}");
    let records = RECORDER.0.lock().unwrap().clone();
    let loop_thread = "vcc-rt-loop";
    let armed = records
        .iter()
        .position(|(t, m)| t == loop_thread && m.starts_with("armed"))
        .unwrap_or_else(|| panic!("{label}: no `armed` record: {records:?}"));
    let after: Vec<_> = records[armed + 1..]
        .iter()
        .filter(|(t, _)| t == loop_thread)
        .collect();
    assert!(
        after.is_empty(),
        "{label}: the loop thread logged after arming: {after:?}"
    );
    // ... while the transitions and the reset were logged (by the status thread)
    for want in [
        "waiting -> servoing",
        "servoing -> fault",
        "fault -> waiting",
    ] {
        assert!(
            records
                .iter()
                .any(|(t, m)| t != loop_thread && m.contains(want)),
            "{label}: no `{want}` record: {records:?}"
        );
    }
}

#[test]
fn the_loop_thread_logs_nothing_for_six_and_seven_joints() {
    log::set_logger(&RECORDER).unwrap();
    log::set_max_level(log::LevelFilter::Trace);
    let pid = std::process::id();

    // 6 joints: the built-in UR5
    let cfg = config(&format!("quiet6-{pid}"), None);
    let s = vcc_rt::setup::resolve(&cfg, Path::new(".")).unwrap();
    let (rig, marker, start) = (s.rig.setup, s.marker, s.start);
    let cycle = vcc_rt::cli::six_joint_cycle(&cfg, s).unwrap();
    let q = vcc_core::robot::placement::Q_START;
    run_case("6 joints", &cfg, cycle, &rig, &marker, &start, &q, 7.0);

    // 7 joints: the Franka Panda
    let panda = concat!(env!("CARGO_MANIFEST_DIR"), "/../robots/panda.urdf");
    let cfg = config(&format!("quiet7-{pid}"), Some(panda));
    let s = vcc_rt::redundant::resolve_redundant(&cfg, Path::new(".")).unwrap();
    let cycle = vcc_rt::redundant::RedundantCycle::new(&cfg, &s).unwrap();
    let q = vcc_rt::redundant::Q_START_7;
    let bad = s.limits.q_max[0] + 0.1;
    run_case(
        "7 joints",
        &cfg,
        cycle,
        &s.rig.setup,
        &s.marker,
        &s.start,
        &q,
        bad,
    );
}
