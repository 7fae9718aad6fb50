//! Helpers of the multi-process tests of the real-time loop (`rt_processes.rs`,
//! `rt_overruns.rs`): a `vcc-rt` child whose output is collected and which is always killed, and
//! the simulated robot and camera producers of a test domain.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::ipc_support::{TestDomain, VCC, VccProcess, wait_for};

/// `vcc rt`: the real-time loop process run by the `vcc` executable (the same code as the
/// `vcc-rt` binary of `rt_loop/`, whose own tests are in `rt_loop/tests/binary.rs`).
pub fn vcc_rt() -> Command {
    let mut c = Command::new(VCC);
    c.arg("rt");
    c
}
pub const DEMO_CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/rt-demo.toml");

/// A running `vcc-rt`; standard output and error are collected into one list of lines.
pub struct RtProcess {
    child: Child,
    lines: Arc<Mutex<Vec<String>>>,
}

impl RtProcess {
    pub fn spawn(args: &[&str]) -> Self {
        let mut child = vcc_rt()
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn vcc-rt");
        let lines = Arc::new(Mutex::new(Vec::new()));
        for r in [
            Box::new(child.stdout.take().unwrap()) as Box<dyn std::io::Read + Send>,
            Box::new(child.stderr.take().unwrap()),
        ] {
            let l = Arc::clone(&lines);
            std::thread::spawn(move || {
                for line in BufReader::new(r).lines() {
                    let Ok(line) = line else { break };
                    l.lock().unwrap().push(line);
                }
            });
        }
        Self { child, lines }
    }

    pub fn lines(&self) -> Vec<String> {
        self.lines.lock().unwrap().clone()
    }

    /// Waits (bounded) for a line at index >= `from` satisfying `pred`; its index and text.
    pub fn wait_line(
        &self,
        from: usize,
        timeout: Duration,
        pred: impl Fn(&str) -> bool,
    ) -> Option<(usize, String)> {
        wait_for(timeout, || {
            self.lines()
                .into_iter()
                .enumerate()
                .skip(from)
                .find(|(_, l)| pred(l))
        })
    }

    pub fn signal(&self, sig: i32) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.child.id() as i32, sig);
        }
    }

    pub fn wait_exit(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let s = wait_for(timeout, || self.child.try_wait().ok().flatten());
        std::thread::sleep(Duration::from_millis(100));
        s
    }
}

impl Drop for RtProcess {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            self.signal(libc::SIGTERM);
            if wait_for(Duration::from_secs(10), || {
                self.child.try_wait().ok().flatten()
            })
            .is_some()
            {
                return;
            }
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The demo configuration with each `(from, to)` text replacement applied (each `from` must
/// occur), written to a temporary file named after `tag`; the caller removes it.
pub fn derived_config(tag: &str, replacements: &[(&str, &str)]) -> std::path::PathBuf {
    let mut text = std::fs::read_to_string(DEMO_CONFIG).expect("demo config");
    for (from, to) in replacements {
        assert!(text.contains(from), "`{from}` is not in {DEMO_CONFIG}");
        text = text.replace(from, to);
    }
    let p = std::env::temp_dir().join(format!("vcc-rt-{tag}-{}.toml", std::process::id()));
    std::fs::write(&p, text).expect("write the derived config");
    p
}

pub fn robot(d: &TestDomain) -> VccProcess {
    VccProcess::spawn(&["sim-robot", "--domain", &d.name, "--quiet"])
}

pub fn camera(d: &TestDomain) -> VccProcess {
    VccProcess::spawn(&[
        "sim-camera",
        "--domain",
        &d.name,
        "--source",
        "robot",
        "--drop",
        "0",
        "--quiet",
    ])
}

/// The `name xN` counts of the summary line that starts with `prefix` (e.g. `"reasons:"`),
/// restricted to the part after `section` when given (e.g. `Some("features")` of
/// `rejected by cause: features non_finite x5; joint states stale x1`). Empty if the line is
/// absent (nothing to count).
pub fn summary_counts(
    lines: &[String],
    prefix: &str,
    section: Option<&str>,
) -> std::collections::BTreeMap<String, u64> {
    let mut out = std::collections::BTreeMap::new();
    let Some(line) = lines.iter().find(|l| l.starts_with(prefix)) else {
        return out;
    };
    let body = &line[prefix.len()..];
    let part = match section {
        None => body,
        Some(s) => match body.split(';').find(|p| p.trim_start().starts_with(s)) {
            Some(p) => &p.trim_start()[s.len()..],
            None => return out,
        },
    };
    let words: Vec<&str> = part.split_whitespace().collect();
    for w in words.windows(2) {
        if let Some(n) = w[1].strip_prefix('x').and_then(|n| n.parse().ok()) {
            out.insert(w[0].to_string(), n);
        }
    }
    out
}

/// The demo as vcc-rt builds it: rig O, the simulator's UR5 scene and its visual chain, the demo
/// configuration and its goal pose (frame 0).
pub struct DemoSetting {
    pub rig: vcc_core::rigs::RigSetup,
    pub chain: vcc_core::control::VisualChain,
    pub cfg: vcc_rt::config::Config,
    pub goal: vcc_core::pose::Pose,
}

pub fn demo_setting() -> DemoSetting {
    let rig = vcc_core::rigs::rig_o().expect("rig O");
    let scene = vcc_sim::ur5_scenario::Ur5Scene::new("o", rig, rig).expect("scene");
    let chain = scene.visual_chain().expect("chain");
    let cfg = vcc_rt::config::Config::load(std::path::Path::new(DEMO_CONFIG)).expect("config");
    let goal = vcc_rt::controller::goal(&cfg, &chain).expect("goal").pose;
    DemoSetting {
        rig,
        chain,
        cfg,
        goal,
    }
}

impl DemoSetting {
    /// The four marker corners at `pose` seen through the rig, as a frame (times and `seq` 0).
    pub fn view(&self, pose: &vcc_core::pose::Pose) -> vcc_ipc::msgs::StereoFeatures {
        let obs = vcc_core::marker::StereoObservation::project(
            &self.rig.rig,
            &vcc_core::marker::SquareMarker::default(),
            &pose.t,
            &pose.r,
        )
        .expect("the marker in view");
        let mut frame = vcc_ipc::msgs::StereoFeatures::default();
        frame.set_observation(&obs);
        frame
    }
}

/// `frame` as published sample `seq` (also its frame id): captured 10 ms ago, published now.
pub fn stamped(frame: &vcc_ipc::msgs::StereoFeatures, seq: u64) -> vcc_ipc::msgs::StereoFeatures {
    let now = vcc_ipc::clock::monotonic_ns();
    vcc_ipc::msgs::StereoFeatures {
        seq,
        frame_id: seq,
        t_capture_ns: now.saturating_sub(10_000_000),
        t_publish_ns: now,
        ..*frame
    }
}
