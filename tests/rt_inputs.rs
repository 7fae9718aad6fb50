//! Multi-process tests of the inputs of `vcc rt` (issue 12, failures 2, 4 and 5): the test is
//! the camera and the robot driver (in-test publishers of StereoFeatures and JointState in a
//! private domain) while `vcc rt` runs the demo configuration, and it watches the commands.
//!
//! * left and right features swapped, or the same image in both slots: rejected as
//!   `stereo_mismatch`, the loop never servoes on them (it waits, or holds within the cycle
//!   that reads the first one), the commands are not pinned at the velocity limit;
//! * a joint jump of 0.5 rad held for 0.5 s: fault `joint_jump`; q = 6.35 rad (beyond the UR5's
//!   2 pi): rejected as `out_of_range`, fault `position_limit`;
//! * a producer that restarts its sequence (the same publisher with a lower `seq`, or a new
//!   publisher): accepted after the restart, no hold; one duplicated frame: counted as
//!   `duplicate`, no hold;
//! * `vcc listen` reports swapped frames and joint positions beyond the arm's range;
//! * `configs/parallel.toml` (read as a rig file): a swap is rejected by the depth test.
//!
//! The reaction (from publishing the first bad sample to the cycle that held or faulted, that
//! cycle's command carries its time) is printed; run with `--nocapture` to see it. Counts and
//! order are asserted, wall-clock times only against generous bounds.

mod ipc_support;
mod rt_support;

use std::time::{Duration, Instant};

use ipc_support::{LONG, TestDomain, VccProcess};
use rt_support::{DEMO_CONFIG, RtProcess, demo_setting, stamped, summary_counts};
use vcc_ipc::clock::monotonic_ns;
use vcc_ipc::msgs::{CommandMode, JointCommand, JointState, StereoFeatures};
use vcc_ipc::{IpcNode, Publisher, Subscriber, Topic};

/// The test as camera and robot driver: joint states every ~1 ms, a frame every 33 joint
/// states (~30 Hz), and every command of the loop collected.
struct Producers {
    domain: vcc_ipc::Domain,
    node: IpcNode,
    f_pub: Option<Publisher<StereoFeatures>>,
    j_pub: Publisher<JointState>,
    cmd_sub: Subscriber<JointCommand>,
    /// The joint positions published (the arm "at rest" there), rad.
    q: [f64; 6],
    /// The frame published (its `seq`, times and id are set per publication).
    frame: StereoFeatures,
    fseq: u64,
    jseq: u64,
    /// Every command received: the message and its receive time.
    commands: Vec<JointCommand>,
}

impl Producers {
    fn new(d: &TestDomain) -> Self {
        let domain = d.domain();
        let (node, _) = vcc_ipc::create_node(&domain, "t-inputs-producers").unwrap();
        let f_pub = Topic::<StereoFeatures>::open(&node, &domain)
            .unwrap()
            .publisher()
            .unwrap();
        let j_pub = Topic::<JointState>::open(&node, &domain)
            .unwrap()
            .publisher()
            .unwrap();
        let cmd_sub = Topic::<JointCommand>::open(&node, &domain)
            .unwrap()
            .subscriber(None)
            .unwrap();
        let demo = demo_setting();
        let q = demo.cfg.robot.q_ref;
        let frame = demo.view(&demo.chain.marker_pose(&vcc_core::Vec6::from(q)).unwrap());
        Self {
            domain,
            node,
            f_pub: Some(f_pub),
            j_pub,
            cmd_sub,
            q,
            frame,
            fseq: 0,
            jseq: 0,
            commands: Vec::new(),
        }
    }

    fn drain(&mut self) {
        while let Ok(Some(c)) = self.cmd_sub.receive() {
            self.commands.push(c.msg);
        }
    }

    /// Publishes one joint state at `q`; its publish time, ns.
    fn joint(&mut self, q: [f64; 6]) -> u64 {
        self.jseq += 1;
        let t_ns = monotonic_ns();
        let js = JointState {
            t_ns,
            seq: self.jseq,
            joints: 6,
            q: vcc_ipc::msgs::joint_array(&q),
            ..JointState::default()
        };
        self.j_pub.update_connections().unwrap();
        self.j_pub.publish(&js).unwrap();
        t_ns
    }

    /// Publishes `frame` as sample `seq`; its publish time, ns.
    fn publish_frame(&mut self, frame: &StereoFeatures, seq: u64) -> u64 {
        let f = stamped(frame, seq);
        let p = self.f_pub.as_ref().expect("a feature publisher");
        p.update_connections().unwrap();
        p.publish(&f).unwrap();
        f.t_publish_ns
    }

    /// One frame period: 33 joint states at `q` about 1 ms apart, then the frame `frame` (if
    /// any) as the next `seq`. The frame's publish time, ns.
    fn period(&mut self, q: [f64; 6], frame: Option<&StereoFeatures>) -> Option<u64> {
        for _ in 0..33 {
            self.joint(q);
            self.drain();
            std::thread::sleep(Duration::from_millis(1));
        }
        frame.copied().map(|f| {
            self.fseq += 1;
            self.publish_frame(&f, self.fseq)
        })
    }

    /// Good frame periods until the loop logs `what` (bounded by [`LONG`]).
    fn until(&mut self, rt: &RtProcess, from: usize, what: &str) -> usize {
        let t0 = Instant::now();
        loop {
            let (q, f) = (self.q, self.frame);
            self.period(q, Some(&f));
            if let Some((i, _)) = rt
                .lines()
                .iter()
                .enumerate()
                .skip(from)
                .find(|(_, l)| l.contains(what))
            {
                return i;
            }
            assert!(t0.elapsed() < LONG, "never `{what}`: {:#?}", rt.lines());
        }
    }

    /// The first collected command of loop cycle `cycle` or later.
    fn command_of_cycle(&self, cycle: u64) -> Option<&JointCommand> {
        self.commands.iter().find(|c| c.cycle >= cycle)
    }
}

fn rt(d: &TestDomain) -> RtProcess {
    RtProcess::spawn(&["--config", DEMO_CONFIG, "--domain", &d.name])
}

/// The `at cycle N` of a log line.
fn cycle_of(line: &str) -> u64 {
    let rest = line.split("at cycle ").nth(1).expect("at cycle");
    rest.split(|c: char| !c.is_ascii_digit())
        .next()
        .unwrap()
        .parse()
        .expect("cycle")
}

/// The reaction to a bad sample published at `t_bad_ns`: the cycle of the log line that
/// reacted, and the time from the publication to that cycle (its command's `t_ns`), ms.
fn reaction(p: &Producers, line: &str, t_bad_ns: u64) -> (u64, f64) {
    let cycle = cycle_of(line);
    let c = p
        .command_of_cycle(cycle)
        .unwrap_or_else(|| panic!("no command of cycle {cycle}"));
    (cycle, (c.t_ns as f64 - t_bad_ns as f64) * 1e-6)
}

/// Stops the loop with SIGTERM: its exit code and lines.
fn stop(mut rtp: RtProcess) -> (Option<i32>, Vec<String>) {
    rtp.signal(libc::SIGTERM);
    let st = rtp.wait_exit(LONG).expect("vcc rt exits on SIGTERM");
    (st.code(), rtp.lines())
}

fn swapped(f: &StereoFeatures) -> StereoFeatures {
    StereoFeatures {
        left: f.right,
        right: f.left,
        ..*f
    }
}

fn duplicated(f: &StereoFeatures) -> StereoFeatures {
    StereoFeatures {
        right: f.left,
        ..*f
    }
}

/// The largest |value| of velocity commands, rad/s.
fn max_velocity(cmds: &[JointCommand]) -> f64 {
    cmds.iter()
        .filter(|c| c.mode == CommandMode::Velocity as u32)
        .flat_map(|c| c.values.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()))
}

/// Issue 12, failure 2, from the start: every frame has left and right swapped (or both
/// images the same). The loop waits and says why, and commands nothing; then (the wiring
/// fixed) it servoes on good frames; then swapped frames again hold it in the cycle that reads
/// the first one, and the commands ramp to zero instead of staying at the velocity limit.
#[test]
fn swapped_or_duplicated_cameras_are_rejected_and_never_servoed_on() {
    for (tag, bad) in [
        ("swap", swapped as fn(&StereoFeatures) -> StereoFeatures),
        ("dup", duplicated),
    ] {
        let d = TestDomain::new(&format!("rt-stereo-{tag}"));
        let mut p = Producers::new(&d);
        let rtp = rt(&d);
        let limit = demo_setting().cfg.limits.velocity[0];
        let bad_frame = bad(&p.frame);

        // 1. Bad frames only, 1.5 s: waiting for the stereo consistency, no motion.
        let (wait_idx, wait_line) =
            {
                let t0 = Instant::now();
                loop {
                    let q = p.q;
                    p.period(q, Some(&bad_frame));
                    let lines = rtp.lines();
                    if let Some(found) = lines.iter().enumerate().find(|(_, l)| {
                        l.contains("waiting at cycle") && l.contains("stereo_mismatch")
                    }) {
                        break (found.0, found.1.clone());
                    }
                    assert!(t0.elapsed() < LONG, "{tag}: no wait reason: {lines:#?}");
                }
            };
        for _ in 0..45 {
            let q = p.q;
            p.period(q, Some(&bad_frame));
        }
        let lines = rtp.lines();
        assert!(
            !lines.iter().any(|l| l.contains("-> servoing")),
            "{tag}: servoed on bad frames: {lines:#?}"
        );
        let waiting_max = max_velocity(&p.commands);
        assert!(!p.commands.is_empty(), "{tag}: no commands");
        assert!(
            waiting_max < 1e-9,
            "{tag}: moved while waiting: {waiting_max}"
        );

        // 2. Good frames: servoing, with non-zero commands (the goal is elsewhere).
        let start = p.commands.len();
        let i = p.until(&rtp, wait_idx + 1, "waiting -> servoing");
        for _ in 0..15 {
            let (q, f) = (p.q, p.frame);
            p.period(q, Some(&f));
        }
        let servo_max = max_velocity(&p.commands[start..]);
        assert!(servo_max > 1e-3, "{tag}: not servoing: {servo_max}");

        // 3. Bad frames again: Holding in the cycle that reads the first; the commands ramp
        // down (2 rad/s^2) from the last servo command to zero and stay there.
        let before = max_velocity(&p.commands[p.commands.len().saturating_sub(20)..]);
        let q = p.q;
        let t_bad = p.period(q, Some(&bad_frame)).unwrap();
        let mark = p.commands.len();
        let t0 = Instant::now();
        let (_, hold) = loop {
            let q = p.q;
            p.period(q, Some(&bad_frame));
            if let Some(found) = rtp
                .lines()
                .iter()
                .enumerate()
                .skip(i + 1)
                .find(|(_, l)| l.contains("servoing -> holding"))
            {
                break (found.0, found.1.clone());
            }
            assert!(
                t0.elapsed() < LONG,
                "{tag}: never holding: {:#?}",
                rtp.lines()
            );
        };
        assert!(hold.contains("(stereo_mismatch)"), "{tag}: {hold}");
        let (cycle, ms) = reaction(&p, &hold, t_bad);
        for _ in 0..45 {
            let q = p.q;
            p.period(q, Some(&bad_frame));
        }
        let after = &p.commands[mark..];
        let tail = &after[after.len().saturating_sub(200)..];
        assert!(max_velocity(tail) < 1e-9, "{tag}: still moving after 1.5 s");
        assert!(
            max_velocity(after) <= before + 1e-9 && before <= limit + 1e-9,
            "{tag}: commands grew after the hold: {} > {before}",
            max_velocity(after)
        );
        let (code, lines) = stop(rtp);
        assert_eq!(code, Some(0), "{tag}: {lines:#?}");
        let rejected = summary_counts(&lines, "rejected by cause:", Some("features"));
        let n_bad = rejected.get("stereo_mismatch").copied().unwrap_or(0);
        assert!(n_bad >= 90, "{tag}: {rejected:?}\n{lines:#?}");
        let reasons = summary_counts(&lines, "reasons:", None);
        assert_eq!(
            reasons.get("stereo_mismatch"),
            Some(&1),
            "{tag}: {reasons:?}"
        );
        eprintln!(
            "{tag}: waiting with `{}`; {n_bad} frames rejected as stereo_mismatch; servoing max \
             |qdot| {servo_max:.3} rad/s; hold at cycle {cycle}, {ms:.2} ms after the first bad \
             frame was published",
            wait_line
                .split("vcc-rt INFO: ")
                .last()
                .unwrap_or(&wait_line),
        );
        assert!(ms < 100.0, "{tag}: reaction {ms} ms");
    }
}

/// Issue 12, failure 4: a 0.5 rad jump of joint 2 held for 0.5 s latches `joint_jump` in the
/// cycle that reads it; q = 6.35 rad on joint 1 (beyond 2 pi) is rejected as `out_of_range`
/// and latches `position_limit`. Both exit 71 (a fault was latched).
#[test]
fn joint_jumps_and_positions_beyond_the_range_fault() {
    for (tag, reason) in [("jump", "joint_jump"), ("range", "position_limit")] {
        let d = TestDomain::new(&format!("rt-joint-{tag}"));
        let mut p = Producers::new(&d);
        let rtp = rt(&d);
        let i = p.until(&rtp, 0, "waiting -> servoing");
        let mut bad_q = p.q;
        match tag {
            "jump" => bad_q[1] += 0.5,
            _ => bad_q[0] = 6.35,
        }
        // The bad state for 0.5 s (15 frame periods, the frames unchanged), then good again.
        let t_bad = p.joint(bad_q);
        let f = p.frame;
        for _ in 0..15 {
            p.period(bad_q, Some(&f));
        }
        for _ in 0..10 {
            let q = p.q;
            p.period(q, Some(&f));
        }
        let lines = rtp.lines();
        let fault = lines
            .iter()
            .skip(i + 1)
            .find(|l| l.contains("-> fault"))
            .unwrap_or_else(|| panic!("{tag}: no fault: {lines:#?}"))
            .clone();
        assert!(
            fault.contains(&format!("servoing -> fault ({reason})")),
            "{tag}: {fault}"
        );
        let (cycle, ms) = reaction(&p, &fault, t_bad);
        // From the fault on, the commands ramp to zero and stay there.
        let tail = &p.commands[p.commands.len().saturating_sub(100)..];
        assert!(max_velocity(tail) < 1e-9, "{tag}: moving after the fault");
        let (code, lines) = stop(rtp);
        assert_eq!(code, Some(71), "{tag}: {lines:#?}");
        assert!(
            lines
                .iter()
                .any(|l| l.starts_with("final state fault") && l.contains(reason)),
            "{tag}: {lines:#?}"
        );
        let rejected = summary_counts(&lines, "rejected by cause:", Some("joint states"));
        if tag == "range" {
            let n = rejected.get("out_of_range").copied().unwrap_or(0);
            assert!(n >= 100, "{tag}: {rejected:?}");
        }
        eprintln!(
            "{tag}: fault {reason} at cycle {cycle}, {ms:.2} ms after the first bad joint state \
             was published; joint-state rejections {rejected:?}"
        );
        assert!(ms < 100.0, "{tag}: reaction {ms} ms");
    }
}

/// Issue 12, failure 5: a producer that restarts its sequence is accepted after the restart,
/// with the same publisher (one frame rejected as `sequence`) or a new one (none rejected), and
/// one duplicated frame is counted as `duplicate` without a hold.
#[test]
fn sequence_restarts_and_a_duplicate_do_not_stop_the_stream() {
    let d = TestDomain::new("rt-seq");
    let mut p = Producers::new(&d);
    let rtp = rt(&d);
    let i = p.until(&rtp, 0, "waiting -> servoing");
    let f = p.frame;
    for _ in 0..10 {
        let q = p.q;
        p.period(q, Some(&f));
    }
    // A duplicate: the last frame again, same seq, 5 ms later (after the loop has read the
    // first copy).
    for _ in 0..5 {
        let q = p.q;
        p.joint(q);
        std::thread::sleep(Duration::from_millis(1));
    }
    let last = p.fseq;
    p.publish_frame(&f, last);
    for _ in 0..10 {
        let q = p.q;
        p.period(q, Some(&f));
    }
    // The same publisher restarts its counter at 1.
    p.fseq = 0;
    for _ in 0..20 {
        let q = p.q;
        p.period(q, Some(&f));
    }
    // A restarted producer: a new publisher, again from 1.
    p.f_pub = None;
    p.f_pub = Some(
        Topic::<StereoFeatures>::open(&p.node, &p.domain)
            .unwrap()
            .publisher()
            .unwrap(),
    );
    p.fseq = 0;
    for _ in 0..20 {
        let q = p.q;
        p.period(q, Some(&f));
    }
    let status_lines = rtp.lines();
    let (code, lines) = stop(rtp);
    assert_eq!(code, Some(0), "{lines:#?}");
    let rejected = summary_counts(&lines, "rejected by cause:", Some("features"));
    assert_eq!(rejected.get("duplicate"), Some(&1), "{rejected:?}");
    assert_eq!(rejected.get("sequence"), Some(&1), "{rejected:?}");
    // The summary explains both restarts.
    assert!(
        lines.iter().any(|l| l.starts_with(
            "features stream: 1 new publisher(s) (restarted producers), 1 sequence restart(s)"
        )),
        "{lines:#?}"
    );
    let reasons = summary_counts(&lines, "reasons:", None);
    // No hold for the duplicate or the restarts (a late frame on a loaded machine may hold as
    // stale, and then recovers).
    assert_eq!(reasons.get("features_invalid"), None, "{reasons:?}");
    assert!(
        !status_lines
            .iter()
            .skip(i + 1)
            .any(|l| l.contains("holding (features_invalid)")),
        "{status_lines:#?}"
    );
    assert!(
        lines.iter().any(|l| l.starts_with("final state servoing")),
        "{lines:#?}"
    );
    let accepted: u64 = lines
        .iter()
        .find(|l| l.starts_with("features accepted "))
        .and_then(|l| l["features accepted ".len()..].split(' ').next())
        .and_then(|n| n.parse().ok())
        .expect("features accepted");
    // Every frame after the restarts but one was accepted.
    assert!(accepted >= p.fseq + 20 + 10 + 10, "{accepted}: {lines:#?}");
    eprintln!("sequence: rejected {rejected:?}, reasons {reasons:?}, accepted {accepted}");
    for l in lines.iter().filter(|l| l.contains("transition")) {
        eprintln!("  {l}");
    }
}

/// `vcc listen` validates with the same rules: swapped frames are rejected for their epipolar
/// geometry and a joint state beyond 2 pi for its range.
#[test]
fn listen_reports_swapped_frames_and_positions_beyond_the_range() {
    let d = TestDomain::new("listen-inputs");
    let mut p = Producers::new(&d);
    let listen = VccProcess::spawn(&[
        "listen",
        "--domain",
        &d.name,
        "--topics",
        "stereo_features,joint_state",
        "--max-rate",
        "0",
    ]);
    listen
        .wait_line(LONG, |l| l.starts_with("listen:"))
        .expect("listening");
    let bad = swapped(&p.frame);
    let mut q = p.q;
    q[0] = 6.35;
    let t0 = Instant::now();
    let (mut frames, mut states) = (None, None);
    while (frames.is_none() || states.is_none()) && t0.elapsed() < LONG {
        p.period(q, Some(&bad));
        let lines = listen.lines();
        frames = frames.or_else(|| {
            lines
                .iter()
                .find(|l| l.starts_with("stereo_features") && l.contains("rejected"))
                .cloned()
        });
        states = states.or_else(|| {
            lines
                .iter()
                .find(|l| l.starts_with("joint_state") && l.contains("rejected"))
                .cloned()
        });
    }
    let frames = frames.unwrap_or_else(|| panic!("{:#?}", listen.lines()));
    let states = states.unwrap_or_else(|| panic!("{:#?}", listen.lines()));
    assert!(frames.contains("rejected: EpipolarMismatch"), "{frames}");
    assert!(
        states.contains("rejected: OutOfRange") && states.contains("q[0] = 6.35"),
        "{states}"
    );
}

/// `configs/parallel.toml` as a user imports it (rig file reader): a swapped frame of the
/// marker facing the cameras is rejected by the depth test (the disparity changes sign), a
/// duplicated one as identical, a consistent one accepted, with vcc-rt's rules for that rig.
#[test]
fn the_parallel_rig_file_rejects_swapped_and_duplicated_frames() {
    use vcc_core::marker::{SquareMarker, StereoObservation};
    use vcc_core::robot::placement::{facing_pose, workspace_centre};
    use vcc_ipc::validate::Validate;
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/parallel.toml");
    let doc = vcc_rig::resolve_rig_document(path).expect("configs/parallel.toml");
    let rules = vcc_rt::config::Config::default().feature_rules(&doc.setup.rig);
    let pose = facing_pose(&doc.setup, &workspace_centre(&doc.name, &doc.setup)).unwrap();
    let obs =
        StereoObservation::project(&doc.setup.rig, &SquareMarker::default(), &pose.t, &pose.r)
            .unwrap();
    let mut frame = StereoFeatures::default();
    frame.set_observation(&obs);
    let frame = stamped(&frame, 1);
    let now = monotonic_ns();
    assert_eq!(frame.check(&rules, now), Ok(()));
    let kind = |f: &StereoFeatures| f.check(&rules, now).map_err(|e| e.kind());
    assert_eq!(kind(&swapped(&frame)), Err("DepthImplausible"));
    assert_eq!(kind(&duplicated(&frame)), Err("IdenticalImages"));
}
