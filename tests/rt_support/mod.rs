//! Helpers of the multi-process tests of the real-time loop (`rt_processes.rs`,
//! `rt_overruns.rs`): a `vcc-rt` child whose output is collected and which is always killed, and
//! the simulated robot and camera producers of a test domain.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::ipc_support::{TestDomain, VccProcess, wait_for};

pub const VCC_RT: &str = env!("CARGO_BIN_EXE_vcc-rt");
pub const DEMO_CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/rt-demo.toml");

/// A running `vcc-rt`; standard output and error are collected into one list of lines.
pub struct RtProcess {
    child: Child,
    lines: Arc<Mutex<Vec<String>>>,
}

impl RtProcess {
    pub fn spawn(args: &[&str]) -> Self {
        let mut child = Command::new(VCC_RT)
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
