//! `vcc record` and `vcc replay FILE.mcap` (issue 14) over the demo chain (`vcc sim-robot`,
//! `vcc sim-camera`, `vcc rt` with the demo configuration: the three processes `vcc demo`
//! starts):
//!
//! * the recording opens in the `mcap` Python reader (pinned in ipc_bridge/python/setup_venv.sh)
//!   with the expected channels and schemas, message counts that match the rates, and decoded
//!   samples with plausible fields;
//! * replayed into a fresh `vcc rt` (its own domain, no robot), it gives the same joint commands
//!   as the recorded ones to 1e-9 for the same inputs.
//!
//! **Why "for the same inputs" and not command for command.** The loop runs at 1 kHz on its own
//! clock: which joint state and which frame a cycle finds depends on the phase of the loop
//! against the publishers, which differs between the run and its replay (and from run to run).
//! The kinematic law is memoryless, so a command is a function of the joint state and the frame
//! it was computed from, except where the command shaper's velocity or acceleration limit acted
//! (then it also depends on the previous command). The test therefore pairs the commands of the
//! two runs by their inputs: the joint state is the command's `state_seq`; the frame is the
//! newest one published before the cycle (from the recorded `t_publish_ns` and the command's
//! `t_ns`, both CLOCK_MONOTONIC; commands within 3 ms of a frame's publication are skipped as
//! ambiguous), and compares every pair in which both commands are the law's (in a servoing cycle,
//! from the transitions vcc rt logs: a loaded machine can make either run hold for a while) and
//! neither was limited (|qdot| < v_max and |qdot - previous| < a_max dt on every joint). It
//! requires at least 100 such pairs.
//!
//! The two tests share one recording of the chain (made once, by whichever runs first).

mod ipc_support;
mod rt_support;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::Duration;

use ipc_support::{LONG, TestDomain, VccProcess, venv_python};
use rt_support::{DEMO_CONFIG, RtProcess, camera, robot};
use serde_json::Value;

/// The seconds of servoing recorded.
const SERVO_S: f64 = 3.0;

/// The shared recording: the MCAP file and the recorded controller's log.
struct Recording {
    path: PathBuf,
    rt_lines: Vec<String>,
    record_lines: Vec<String>,
}

fn dir() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("mcap-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("tmp dir");
    d
}

/// Records the demo chain: the recorder starts first, then the robot, the camera and vcc rt;
/// the recording stops `SERVO_S` after the controller starts servoing.
fn recording() -> &'static Recording {
    static REC: OnceLock<Recording> = OnceLock::new();
    REC.get_or_init(|| {
        let d = TestDomain::new("mcap-rec");
        let path = dir().join("demo.mcap");
        let mut rec = VccProcess::spawn(&[
            "record",
            "--domain",
            &d.name,
            "--out",
            path.to_str().unwrap(),
        ]);
        rec.wait_line(LONG, |l| l.starts_with("record: ") && l.contains("->"))
            .unwrap_or_else(|| panic!("the recorder did not start: {:?}", rec.errors()));
        let _robot = robot(&d);
        let _cam = camera(&d);
        let mut rtp = RtProcess::spawn(&["--config", DEMO_CONFIG, "--domain", &d.name]);
        rtp.wait_line(0, LONG, |l| l.contains("waiting -> servoing"))
            .unwrap_or_else(|| panic!("never servoing: {:#?}", rtp.lines()));
        std::thread::sleep(Duration::from_secs_f64(SERVO_S));
        rec.signal(libc::SIGINT);
        let status = rec.wait_exit(LONG).expect("the recorder did not stop");
        assert!(status.success(), "{status:?} {:?}", rec.errors());
        // Stopped, vcc rt has logged every transition (the log is written off the loop).
        rtp.signal(libc::SIGTERM);
        rtp.wait_exit(LONG).expect("vcc rt did not stop");
        Recording {
            path,
            rt_lines: rtp.lines(),
            record_lines: rec.lines(),
        }
    })
}

const PY_READER: &str = r#"
import json, sys
from mcap.reader import make_reader
out = {"channels": {}, "samples": {}, "metadata": {}}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    counts = summary.statistics.channel_message_counts
    for cid, ch in summary.channels.items():
        s = summary.schemas[ch.schema_id]
        out["channels"][ch.topic] = {
            "schema": s.name, "schema_encoding": s.encoding,
            "message_encoding": ch.message_encoding, "count": counts.get(cid, 0),
            "schema_json": json.loads(s.data),
        }
    for m in reader.iter_metadata():
        out["metadata"][m.name] = dict(m.metadata)
    n = 0
    states = set()
    for schema, channel, message in reader.iter_messages():
        n += 1
        if schema.name == "vcc.ControllerStatus.v2":
            states.add(json.loads(message.data)["state_name"])
        if channel.topic not in out["samples"] or channel.topic.endswith("status"):
            d = json.loads(message.data)
            out["samples"][channel.topic] = {"log_time": message.log_time,
                "publish_time": message.publish_time, "data": d}
    out["iterated"] = n
    out["status_states"] = sorted(states)
print(json.dumps(out))
"#;

#[test]
fn a_demo_recording_opens_in_the_python_mcap_reader_with_its_channels_and_samples() {
    let r = recording();
    let py = venv_python();
    let out = Command::new(&py)
        .args(["-c", PY_READER, r.path.to_str().unwrap()])
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).expect("reader JSON");
    let ch = &v["channels"];
    let topic = |suffix: &str| -> String {
        ch.as_object()
            .unwrap()
            .keys()
            .find(|k| k.ends_with(suffix))
            .unwrap_or_else(|| panic!("no channel `*{suffix}` in {ch:#}"))
            .clone()
    };
    let expected = [
        ("camera/stereo_features", "vcc.StereoFeatures.v1"),
        ("robot/joint_state", "vcc.JointState.v3"),
        ("robot/joint_command", "vcc.JointCommand.v3"),
        ("controller/status", "vcc.ControllerStatus.v2"),
        ("controller/target", "vcc.Target.v1"),
        ("sim/marker_pose", "vcc.MarkerPose.v1"),
        ("sim/true_corners", "vcc.TrueCorners.v1"),
    ];
    assert_eq!(
        ch.as_object().unwrap().len(),
        expected.len(),
        "{:?}",
        ch.as_object().unwrap().keys().collect::<Vec<_>>()
    );
    let mut total = 0;
    for (suffix, schema) in expected {
        let c = &ch[topic(suffix)];
        assert_eq!(c["schema"], schema, "{suffix}");
        assert_eq!(c["schema_encoding"], "jsonschema", "{suffix}");
        assert_eq!(c["message_encoding"], "json", "{suffix}");
        assert_eq!(c["schema_json"]["type"], "object", "{suffix}");
        total += c["count"].as_u64().unwrap();
    }
    assert_eq!(v["iterated"].as_u64(), Some(total));
    let count = |s: &str| ch[topic(s)]["count"].as_u64().unwrap();
    // SERVO_S s of servoing and the start-up before it: 1 kHz joint states and commands (a
    // recorder on a loaded machine may lose a few), 30 Hz frames, 10 Hz status.
    let secs = SERVO_S;
    // Half the rate at least (a loaded 2-core machine slows the debug-build producers), a
    // quarter for the commands (their 4-sample buffers overflow when the recorder is
    // descheduled for 4 ms).
    assert!(count("robot/joint_state") as f64 > 0.5 * 1000.0 * secs);
    assert!(count("robot/joint_command") as f64 > 0.25 * 1000.0 * secs);
    assert!(count("camera/stereo_features") as f64 > 0.5 * 30.0 * secs);
    assert!(count("controller/status") as f64 > 0.5 * 10.0 * secs);
    assert!(count("sim/marker_pose") > 0);
    // Nothing sets a target and nothing renders in this chain.
    assert_eq!(count("controller/target"), 0);
    assert_eq!(count("sim/true_corners"), 0);
    // The summary the recorder printed agrees with the file.
    let summary = r.record_lines.join("\n");
    assert!(
        summary.contains(&format!(
            "joint_state: {} messages",
            count("robot/joint_state")
        )),
        "{summary}"
    );
    assert!(
        r.record_lines
            .iter()
            .any(|l| l.trim_start().starts_with("stereo_features: ") && l.contains(", 0 lost")),
        "{summary}"
    );

    // Decoded samples with plausible fields, the schema describing each with its unit.
    let sample = |s: &str| &v["samples"][topic(s)];
    let f = sample("camera/stereo_features");
    let fd = &f["data"];
    assert_eq!(fd["n_points"], 4, "{f}");
    assert_eq!(f["publish_time"], fd["t_publish_ns"], "{f}");
    assert!(
        fd["t_capture_ns"].as_u64() <= fd["t_publish_ns"].as_u64(),
        "{f}"
    );
    // Received after it was published, within a second.
    let (lt, pt) = (
        f["log_time"].as_u64().unwrap(),
        f["publish_time"].as_u64().unwrap(),
    );
    assert!(lt >= pt && lt - pt < 1_000_000_000, "{f}");
    for p in fd["left"].as_array().unwrap().iter().take(4) {
        let (u, vv) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        assert!(
            (0.0..1280.0).contains(&u) && (0.0..720.0).contains(&vv),
            "{f}"
        );
    }
    let fs = &ch[topic("camera/stereo_features")]["schema_json"]["properties"];
    assert!(
        fs["left"]["description"].as_str().unwrap().contains("px"),
        "{fs}"
    );
    let j = &sample("robot/joint_state")["data"];
    let q = j["q"].as_array().unwrap();
    assert_eq!(q.len(), 6);
    assert!(
        q.iter()
            .all(|x| x.as_f64().unwrap().abs() < 2.0 * std::f64::consts::PI),
        "{j}"
    );
    let c = &sample("robot/joint_command")["data"];
    assert_eq!(c["mode_name"], "hold", "the first command is a hold: {c}");
    let st = &sample("controller/status")["data"];
    let states = v["status_states"].as_array().unwrap();
    assert!(states.iter().any(|s| s == "running"), "{states:?}");
    assert!(
        states
            .iter()
            .all(|s| ["starting", "waiting", "running", "holding"].contains(&s.as_str().unwrap())),
        "{states:?}"
    );
    assert_eq!(st["controller_name"], "kinematic", "{st}");
    assert!(st["cycles"].as_u64().unwrap() > 1000, "{st}");
    let e = st["e_lin_px"].as_f64().unwrap();
    assert!(e.is_finite() && e >= 0.0, "{st}");
    assert!(
        st["command"]
            .as_array()
            .unwrap()
            .iter()
            .all(|x| x.as_f64().unwrap().abs() <= 1.0),
        "{st}"
    );
    let ss = &ch[topic("controller/status")]["schema_json"]["properties"];
    assert!(
        ss["e_lin_px"]["description"]
            .as_str()
            .unwrap()
            .contains("px")
    );
    let md = &v["metadata"]["vcc"];
    assert_eq!(md["clock"], "CLOCK_MONOTONIC", "{md}");
    assert!(
        md["start_monotonic_ns"]
            .as_str()
            .unwrap()
            .parse::<u64>()
            .is_ok()
    );
}

/// A recorded joint command.
#[derive(Debug, Clone)]
struct Cmd {
    t_ns: u64,
    cycle: u64,
    seq: u64,
    state_seq: u64,
    mode: String,
    values: [f64; 6],
}

/// The joint commands and the (t_publish_ns, seq) of the frames of an MCAP file.
fn commands_and_frames(path: &Path) -> (Vec<Cmd>, Vec<(u64, u64)>) {
    let buf = std::fs::read(path).expect("read the recording");
    let mut cmds = Vec::new();
    let mut frames = Vec::new();
    for m in mcap::MessageStream::new(&buf).expect("mcap") {
        let m = m.expect("message");
        let schema = m.channel.schema.as_ref().map(|s| s.name.clone());
        let v: Value = serde_json::from_slice(&m.data).expect("json");
        match schema.as_deref() {
            Some("vcc.JointCommand.v3") => {
                let vals: Vec<f64> = v["values"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect();
                cmds.push(Cmd {
                    t_ns: v["t_ns"].as_u64().unwrap(),
                    cycle: v["cycle"].as_u64().unwrap(),
                    seq: v["seq"].as_u64().unwrap(),
                    state_seq: v["state_seq"].as_u64().unwrap(),
                    mode: v["mode_name"].as_str().unwrap().to_owned(),
                    values: vals.try_into().unwrap(),
                })
            }
            Some("vcc.StereoFeatures.v1") => frames.push((
                v["t_publish_ns"].as_u64().unwrap(),
                v["seq"].as_u64().unwrap(),
            )),
            _ => {}
        }
    }
    cmds.sort_by_key(|c| c.seq);
    frames.sort();
    (cmds, frames)
}

/// The demo configuration's limits: velocity 1 rad/s, acceleration 4 rad/s^2 at 1 kHz.
const V_MAX: f64 = 1.0;
const A_DT: f64 = 4.0 * 1e-3;
/// Commands this close to a frame's publication are not paired (which frame the cycle saw is
/// ambiguous), ns.
const AMBIGUOUS_NS: u64 = 3_000_000;

/// The cycle ranges `[from, to)` in which vcc rt was servoing, from the transitions it logged
/// (`transition A -> B (cause) at cycle N`: the law's request of cycle N was made in state A,
/// and the command of cycle N is the law's only if both A and B are servoing).
fn servoing_cycles(lines: &[String]) -> Vec<(u64, u64)> {
    let mut out = Vec::new();
    let mut since = None;
    for l in lines {
        let Some(rest) = l.split("transition ").nth(1) else {
            continue;
        };
        let Some(cycle) = rest
            .split(" at cycle ")
            .nth(1)
            .and_then(|c| c.split(';').next())
            .and_then(|c| c.trim().parse::<u64>().ok())
        else {
            continue;
        };
        if rest.contains("-> servoing") {
            // The command of the transition's cycle was requested in the state before.
            since = Some(cycle + 1);
        } else if rest.starts_with("servoing ->")
            && let Some(s) = since.take()
        {
            out.push((s, cycle));
        }
    }
    if let Some(s) = since {
        out.push((s, u64::MAX));
    }
    out
}

/// The unlimited velocity commands of the servoing cycles keyed by their inputs (joint-state
/// seq, frame seq).
fn by_inputs(
    cmds: &[Cmd],
    frames: &[(u64, u64)],
    servoing: &[(u64, u64)],
) -> BTreeMap<(u64, u64), Vec<[f64; 6]>> {
    let servo = |c: &Cmd| servoing.iter().any(|(a, b)| (*a..*b).contains(&c.cycle));
    let mut out: BTreeMap<(u64, u64), Vec<[f64; 6]>> = BTreeMap::new();
    for w in cmds.windows(2) {
        let (prev, c) = (&w[0], &w[1]);
        // The law's output, shaped against the previous command of the same state.
        let law = |c: &Cmd| c.mode == "velocity" && servo(c);
        if !(law(c) && law(prev)) || prev.seq + 1 != c.seq || c.state_seq == 0 {
            continue;
        }
        let limited = c
            .values
            .iter()
            .zip(prev.values)
            .any(|(v, p)| v.abs() >= 0.999 * V_MAX || (v - p).abs() >= 0.999 * A_DT);
        if limited {
            continue;
        }
        let ambiguous = frames
            .iter()
            .any(|(t, _)| t.abs_diff(c.t_ns) < AMBIGUOUS_NS);
        let held = frames.iter().rev().find(|(t, _)| *t < c.t_ns);
        if ambiguous {
            continue;
        }
        if let Some((_, fseq)) = held {
            out.entry((c.state_seq, *fseq)).or_default().push(c.values);
        }
    }
    out
}

#[test]
fn replaying_the_recording_into_a_fresh_controller_gives_the_same_commands() {
    let r = recording();
    let d = TestDomain::new("mcap-replay");
    let out2 = dir().join("replayed.mcap");
    let mut rtp = RtProcess::spawn(&["--config", DEMO_CONFIG, "--domain", &d.name]);
    rtp.wait_line(0, LONG, |l| l.contains("armed:"))
        .unwrap_or_else(|| panic!("vcc rt did not start: {:#?}", rtp.lines()));
    let mut rec = VccProcess::spawn(&[
        "record",
        "--domain",
        &d.name,
        "--topics",
        "stereo_features,joint_state,joint_command",
        "--out",
        out2.to_str().unwrap(),
    ]);
    rec.wait_line(LONG, |l| l.starts_with("record: ") && l.contains("->"))
        .unwrap_or_else(|| panic!("the recorder did not start: {:?}", rec.errors()));
    let mut rp = VccProcess::spawn(&["replay", r.path.to_str().unwrap(), "--domain", &d.name]);
    let status = rp.wait_exit(LONG).expect("replay did not finish");
    assert!(status.success(), "{status:?} {:?}", rp.errors());
    let said = rp.lines().join("\n");
    assert!(
        said.contains("not replayed: vcc.ControllerStatus.v2"),
        "{said}"
    );
    std::thread::sleep(Duration::from_millis(200));
    rec.signal(libc::SIGINT);
    assert!(rec.wait_exit(LONG).expect("recorder").success());
    rtp.signal(libc::SIGTERM);
    rtp.wait_exit(LONG).expect("vcc rt did not stop");
    let rt_lines = rtp.lines();
    assert!(
        rt_lines.iter().any(|l| l.contains("waiting -> servoing")),
        "the fresh controller never servoed: {rt_lines:#?}"
    );

    let (c1, f1) = commands_and_frames(&r.path);
    let (c2, f2) = commands_and_frames(&out2);
    // The replay published every recorded frame, and both recorders saw them all.
    assert_eq!(f1.len(), f2.len());
    for f in [&f1, &f2] {
        assert!(f.windows(2).all(|w| w[1].1 == w[0].1 + 1), "lost frames");
    }
    let (s1, s2) = (servoing_cycles(&r.rt_lines), servoing_cycles(&rt_lines));
    eprintln!("servoing cycles: recorded {s1:?}, replayed {s2:?}");
    let a = by_inputs(&c1, &f1, &s1);
    let b = by_inputs(&c2, &f2, &s2);
    let mut pairs = 0usize;
    let mut worst = 0.0f64;
    for (key, va) in &a {
        let Some(vb) = b.get(key) else { continue };
        for x in va {
            for y in vb {
                for (p, q) in x.iter().zip(y) {
                    worst = worst.max((p - q).abs());
                    assert!(
                        (p - q).abs() <= 1e-9,
                        "inputs {key:?}: recorded {x:?}, replayed {y:?}"
                    );
                }
                pairs += 1;
            }
        }
    }
    eprintln!(
        "{} + {} commands, {} + {} unlimited unambiguous, {pairs} pairs with the same inputs, \
         worst difference {worst:e}",
        c1.len(),
        c2.len(),
        a.len(),
        b.len()
    );
    assert!(
        pairs >= 100,
        "only {pairs} pairs (recorded {} keys, replayed {} keys)",
        a.len(),
        b.len()
    );
}
