//! ControllerStatus v2 over the process chain (issue 14): `vcc listen` attached mid-stream to a
//! healthy chain (sim-robot, sim-camera, vcc rt) rejects nothing and shows the status with
//! names (state, controller, causes), the visual error shrinking, finite conditioning and timing
//! percentiles; without --rig it says which image size it assumed; vcc-rt no longer prints
//! iceoryx2's "No config file was loaded"; `vcc demo --controller smc` publishes the adaptive
//! controller's estimate and plots it.
//!
//! Each test has its own domain and bounded waits; children are killed on drop.

mod ipc_support;
mod rt_support;

use std::process::Command;
use std::time::Duration;

use ipc_support::{LONG, TestDomain, VCC, VccProcess};
use rt_support::{DEMO_CONFIG, RtProcess, camera, robot};
use serde_json::Value;

fn json_lines(p: &VccProcess) -> Vec<Value> {
    p.lines()
        .iter()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .collect()
}

#[test]
fn listen_attached_mid_stream_rejects_nothing_and_shows_the_v2_status() {
    let d = TestDomain::new("st-listen");
    let _robot = robot(&d);
    let _cam = camera(&d);
    let rtp = RtProcess::spawn(&["--config", DEMO_CONFIG, "--domain", &d.name]);
    rtp.wait_line(0, LONG, |l| l.contains("waiting -> servoing"))
        .unwrap_or_else(|| panic!("never servoing: {:#?}", rtp.lines()));
    // Mid-stream: every service has been publishing for a while.
    std::thread::sleep(Duration::from_millis(300));
    let mut l = VccProcess::spawn(&[
        "listen",
        "--domain",
        &d.name,
        "--json",
        "--max-rate",
        "0",
        "--duration",
        "3",
    ]);
    let status = l.wait_exit(LONG).expect("listen did not stop");
    assert!(status.success(), "{status:?} {:?}", l.errors());
    let lines = json_lines(&l);
    let rejected: Vec<&Value> = lines.iter().filter(|j| j["accepted"] == false).collect();
    assert!(rejected.is_empty(), "rejections: {rejected:#?}");
    let count = |topic: &str| lines.iter().filter(|j| j["topic"] == topic).count();
    // 3 s of a healthy chain: 1 kHz joint states and commands, 30 Hz frames, 10 Hz status.
    assert!(count("joint_state") > 1000, "{}", count("joint_state"));
    assert!(count("joint_command") > 1000, "{}", count("joint_command"));
    assert!(
        count("stereo_features") > 30,
        "{}",
        count("stereo_features")
    );
    let st: Vec<&Value> = lines
        .iter()
        .filter(|j| j["topic"] == "controller_status")
        .collect();
    assert!(st.len() >= 15, "{} status samples", st.len());
    let summary = l.errors().join("\n");
    assert!(summary.contains(" 0 rejected"), "{summary}");

    for s in &st {
        assert_eq!(s["state"], "running", "{s}");
        assert_eq!(s["state_code"], 2, "{s}");
        assert_eq!(s["controller"], "kinematic", "{s}");
        assert_eq!(s["wait_cause"], "none", "{s}");
        assert_eq!(s["last_transition"]["cause"], "inputs_ready", "{s}");
        assert_eq!(s["last_transition"]["from"], "waiting", "{s}");
        assert_eq!(s["last_transition"]["to"], "running", "{s}");
        assert_eq!(s["command"]["mode"], "velocity", "{s}");
        for key in ["cond_j", "cond_jx"] {
            let c = s[key].as_f64().unwrap_or_else(|| panic!("{key}: {s}"));
            assert!((1.0..500.0).contains(&c), "{key} {c}");
        }
        assert!(s["compute_ns"]["p50"].as_u64().unwrap() > 0, "{s}");
        assert!(
            s["compute_ns"]["p99"].as_u64() >= s["compute_ns"]["p50"].as_u64(),
            "{s}"
        );
        assert!(s["reference"]["xs_px"][0].as_f64().is_some(), "{s}");
        assert_eq!(s["theta"]["count"], 0, "{s}");
        assert!(s["e"].as_array().unwrap().iter().all(|x| x.is_f64()), "{s}");
    }
    let cycles: Vec<u64> = st.iter().map(|s| s["cycles"].as_u64().unwrap()).collect();
    assert!(cycles.windows(2).all(|w| w[1] > w[0]), "{cycles:?}");
    assert!(cycles[0] > 0);
    let e: Vec<f64> = st.iter().map(|s| s["e_lin_px"].as_f64().unwrap()).collect();
    let (first, last) = (e[0], e[e.len() - 1]);
    assert!(last < 0.5 * first, "the error does not shrink: {e:?}");

    let rt_lines = rtp.lines();
    assert!(
        !rt_lines
            .iter()
            .any(|l| l.contains("No config file was loaded")),
        "{rt_lines:#?}"
    );
}

#[test]
fn listen_without_a_rig_says_which_image_size_it_assumes() {
    let d = TestDomain::new("st-rig");
    let mut l = VccProcess::spawn(&[
        "listen",
        "--domain",
        &d.name,
        "--topics",
        "stereo_features",
        "--duration",
        "0.2",
    ]);
    let status = l.wait_exit(LONG).expect("listen did not stop");
    assert!(status.success(), "{status:?} {:?}", l.errors());
    let text = l.lines().join("\n");
    assert!(
        text.contains("no --rig given, 640x480 px images assumed"),
        "{text}"
    );
    let mut l = VccProcess::spawn(&[
        "listen",
        "--domain",
        &d.name,
        "--rig",
        "a",
        "--topics",
        "stereo_features",
        "--duration",
        "0.2",
    ]);
    l.wait_exit(LONG).expect("listen did not stop");
    assert!(!l.lines().join("\n").contains("no --rig given"));
}

#[test]
fn demo_with_the_smc_controller_publishes_and_plots_its_estimate() {
    let d = TestDomain::new("st-smc");
    let dir = std::env::temp_dir().join(format!("vcc-st-smc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plot = dir.join("demo.png");
    let out = Command::new(VCC)
        .args([
            "demo",
            "--domain",
            &d.name,
            "--timeout",
            "120",
            "--controller",
            "smc",
            "--plot",
            plot.to_str().unwrap(),
        ])
        .output()
        .expect("run vcc demo");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("controller smc"), "{text}");
    assert!(text.contains("converged: yes"), "{text}");
    assert!(plot.exists());
    let csv = std::fs::read_to_string(plot.with_extension("csv")).unwrap();
    let mut rows = csv.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "theta_rel_dev").unwrap();
    let dev: Vec<f64> = rows
        .map(|r| r.split(',').nth(col).unwrap().parse().unwrap())
        .collect();
    // The estimate leaves its start (adaptation on) and the samples show it moving.
    let max = dev.iter().copied().fold(0.0, f64::max);
    assert!(max > 1e-6, "theta_rel_dev stays at {max}");
    let distinct = {
        let mut v: Vec<u64> = dev.iter().map(|x| x.to_bits()).collect();
        v.sort_unstable();
        v.dedup();
        v.len()
    };
    assert!(distinct > 5, "{distinct} distinct estimates");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A tmux command on this test's own server (socket `-L`).
fn tmux(sock: &str, args: &[&str]) -> std::process::Output {
    Command::new("tmux")
        .arg("-L")
        .arg(sock)
        .args(args)
        .output()
        .expect("tmux not found: .ci/run installs it (apt-get install tmux)")
}

#[test]
fn monitor_once_json_and_the_terminal_ui_against_a_running_chain() {
    let d = TestDomain::new("st-monitor");
    let _robot = robot(&d);
    let _cam = camera(&d);
    let rtp = RtProcess::spawn(&["--config", DEMO_CONFIG, "--domain", &d.name]);
    rtp.wait_line(0, LONG, |l| l.contains("waiting -> servoing"))
        .unwrap_or_else(|| panic!("never servoing: {:#?}", rtp.lines()));

    // --once --json: one object, the error shrinking over the window.
    let mut m = VccProcess::spawn(&[
        "monitor", "--domain", &d.name, "--once", "--json", "--window", "2",
    ]);
    let status = m.wait_exit(LONG).expect("monitor --once did not exit");
    assert!(status.success(), "{status:?} {:?}", m.errors());
    let j: Value = serde_json::from_str(&m.lines().join("\n")).expect("one JSON object");
    assert_eq!(j["status"]["state"], "running", "{j}");
    assert!(j["status"]["cycles"].as_u64().unwrap() > 0, "{j}");
    let first = j["error"]["e_lin_px_first"].as_f64().expect("first error");
    let last = j["error"]["e_lin_px_last"].as_f64().expect("last error");
    assert!(last < 0.8 * first, "not shrinking: {first} -> {last}");
    assert!(j["error"]["samples"].as_u64().unwrap() >= 10, "{j}");
    let rate = |k: &str| j["inputs"][k]["rate_hz"].as_f64().unwrap();
    assert!(rate("joint_state") > 500.0, "{j}");
    assert!(rate("stereo_features") > 15.0, "{j}");
    assert!(rate("controller_status") > 5.0, "{j}");
    assert!(j["inputs"]["joint_state"]["age_ms"].as_f64().unwrap() < 100.0);

    // The terminal UI in a detached tmux session: the screen shows the state, the panels and
    // the latency; q quits.
    let sock = format!("vcc-st-{}", std::process::id());
    let cmd = format!("{VCC} monitor --domain {} --duration 60", d.name);
    let o = tmux(
        &sock,
        &[
            "new-session",
            "-d",
            "-s",
            "mon",
            "-x",
            "160",
            "-y",
            "48",
            &cmd,
        ],
    );
    assert!(o.status.success(), "{o:?}");
    let screen = ipc_support::wait_for(LONG, || {
        let o = tmux(&sock, &["capture-pane", "-p", "-t", "mon"]);
        let text = String::from_utf8_lossy(&o.stdout).into_owned();
        (text.contains("state running") && text.contains("compute us p50")).then_some(text)
    });
    let Some(screen) = screen else {
        let o = tmux(&sock, &["capture-pane", "-p", "-t", "mon"]);
        let _ = tmux(&sock, &["kill-server"]);
        panic!("screen: {}", String::from_utf8_lossy(&o.stdout));
    };
    for want in [
        "vcc monitor: domain",
        "controller kinematic",
        "visual error",
        "joint command (rad/s)",
        "latency (us)",
        "transitions",
        "input joint_state",
        "rejected: none",
    ] {
        assert!(screen.contains(want), "`{want}` missing:\n{screen}");
    }
    let o = tmux(&sock, &["send-keys", "-t", "mon", "q"]);
    assert!(o.status.success(), "{o:?}");
    let gone = ipc_support::wait_for(Duration::from_secs(10), || {
        (!tmux(&sock, &["has-session", "-t", "mon"]).status.success()).then_some(())
    });
    let _ = tmux(&sock, &["kill-server"]);
    assert!(gone.is_some(), "q did not quit the monitor");
}
