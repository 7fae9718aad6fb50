//! Helpers of the multi-process IPC tests: unique domains, child processes that are always
//! killed, bounded waits.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The `vcc` binary under test.
pub const VCC: &str = env!("CARGO_BIN_EXE_vcc");

/// A domain of its own for one test: `t-<tag>-<pid>-<n>`. Dropping it removes the files the
/// domain left behind (iceoryx2's per-prefix management segment), after the children are gone.
pub struct TestDomain {
    /// The domain name.
    pub name: String,
}

impl TestDomain {
    /// A fresh domain for the test `tag` (letters, digits, `-`).
    pub fn new(tag: &str) -> Self {
        static N: AtomicU32 = AtomicU32::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let mut name = format!("t-{tag}-{}-{n}", std::process::id());
        name.truncate(48);
        Self { name }
    }

    /// The vcc-ipc domain.
    pub fn domain(&self) -> vcc_ipc::Domain {
        vcc_ipc::Domain::new(&self.name).expect("valid test domain")
    }

    /// The iceoryx2 file prefix of the domain.
    pub fn prefix(&self) -> String {
        format!("vcc_{}_", self.name)
    }

    /// Files in /dev/shm and /tmp/iceoryx2 (recursively) whose name starts with the prefix.
    pub fn files(&self) -> Vec<std::path::PathBuf> {
        let mut out = Vec::new();
        let prefix = self.prefix();
        let mut stack = vec![
            std::path::PathBuf::from("/dev/shm"),
            std::path::PathBuf::from("/tmp/iceoryx2"),
        ];
        while let Some(dir) = stack.pop() {
            let Ok(rd) = std::fs::read_dir(&dir) else {
                continue;
            };
            for e in rd.flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p);
                } else if e.file_name().to_string_lossy().starts_with(&prefix) {
                    out.push(p);
                }
            }
        }
        out
    }
}

impl Drop for TestDomain {
    fn drop(&mut self) {
        // Killed children leave dead nodes: remove them the iceoryx2 way first, then whatever
        // files of the prefix are left (the per-prefix management segment) and the node
        // directories that this emptied.
        if let Ok(d) = vcc_ipc::Domain::new(&self.name) {
            vcc_ipc::node::cleanup_dead_nodes(&d);
        }
        for f in self.files() {
            let _ = std::fs::remove_file(&f);
            if let Some(dir) = f.parent()
                && dir.parent() == Some(std::path::Path::new("/tmp/iceoryx2/nodes"))
            {
                let _ = std::fs::remove_dir(dir);
            }
        }
    }
}

/// A running `vcc` subcommand whose standard output is collected line by line. Killed (SIGKILL)
/// and reaped on drop.
pub struct VccProcess {
    child: Child,
    lines: Arc<Mutex<Vec<String>>>,
    errs: Arc<Mutex<Vec<String>>>,
}

fn collect<R: std::io::Read + Send + 'static>(r: R) -> Arc<Mutex<Vec<String>>> {
    let lines = Arc::new(Mutex::new(Vec::new()));
    let l2 = Arc::clone(&lines);
    std::thread::spawn(move || {
        for line in BufReader::new(r).lines() {
            let Ok(line) = line else { break };
            l2.lock().unwrap().push(line);
        }
    });
    lines
}

impl VccProcess {
    /// Starts `vcc <args>`.
    pub fn spawn(args: &[&str]) -> Self {
        let mut child = Command::new(VCC)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn vcc");
        let lines = collect(child.stdout.take().expect("stdout"));
        let errs = collect(child.stderr.take().expect("stderr"));
        Self { child, lines, errs }
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Standard output so far.
    pub fn lines(&self) -> Vec<String> {
        self.lines.lock().unwrap().clone()
    }

    /// Standard error so far.
    pub fn errors(&self) -> Vec<String> {
        self.errs.lock().unwrap().clone()
    }

    /// Waits (bounded) until a line satisfies `pred`; returns it.
    pub fn wait_line(&self, timeout: Duration, pred: impl Fn(&str) -> bool) -> Option<String> {
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            if let Some(l) = self.lines().into_iter().find(|l| pred(l)) {
                return Some(l);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        None
    }

    /// Sends a signal (`libc::SIGTERM`, `libc::SIGKILL`, ...).
    pub fn signal(&self, sig: i32) {
        let pid = i32::try_from(self.child.id()).expect("pid");
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(pid, sig);
        }
    }

    /// Waits (bounded) for the process to exit; its exit status, or `None` on timeout.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            if let Ok(Some(s)) = self.child.try_wait() {
                // Let the reader threads see the end of the pipes.
                std::thread::sleep(Duration::from_millis(50));
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        None
    }
}

impl Drop for VccProcess {
    /// SIGTERM (a clean stop removes the process's resources), SIGKILL after 5 s.
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            self.signal(libc::SIGTERM);
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_secs(5) {
                if matches!(self.child.try_wait(), Ok(Some(_))) {
                    return;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Polls `f` every 2 ms until it returns `Some` or `timeout` passes.
pub fn wait_for<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let t0 = Instant::now();
    loop {
        if let Some(v) = f() {
            return Some(v);
        }
        if t0.elapsed() >= timeout {
            return None;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// Generous bound for process start-up and data arrival on a loaded 2-core CI machine.
pub const LONG: Duration = Duration::from_secs(30);

/// The Python side of the bridge in this checkout.
pub const PY_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/ipc_bridge/python");

/// The venv's python, created (idempotently) by `ipc_bridge/python/setup_venv.sh`, which prints
/// its path last.
pub fn venv_python() -> String {
    let out = Command::new("bash")
        .arg(format!("{PY_DIR}/setup_venv.sh"))
        .stderr(Stdio::inherit())
        .output()
        .expect("run setup_venv.sh");
    assert!(
        out.status.success(),
        "setup_venv.sh failed: {:?}",
        out.status
    );
    String::from_utf8(out.stdout)
        .expect("utf-8")
        .lines()
        .last()
        .expect("setup_venv.sh prints the python path")
        .to_owned()
}

/// The number after `key` in `text` (the first one; panics naming the key when there is none).
pub fn number_after_key(text: &str, key: &str) -> f64 {
    let i = text
        .find(key)
        .unwrap_or_else(|| panic!("`{key}` in {text}"))
        + key.len();
    let s: String = text[i..]
        .trim_start()
        .chars()
        .take_while(|c| c.is_ascii_digit() || *c == '.' || *c == '-')
        .collect();
    s.parse()
        .unwrap_or_else(|_| panic!("number after `{key}` in {text}"))
}

/// Runs `vcc demo --no-plot --timeout 60` on a 7-joint arm with `args` (at least `--robot
/// FILE`) in a domain of its own and checks the regulation task: it converged from more than
/// 10 px away to under 2 px and 1 deg, more than 500 joint states inside the model's position
/// and speed limits (0 violations), the loop servoing without a law error. Returns the demo's
/// standard output.
pub fn seven_joint_demo_converges(tag: &str, args: &[&str]) -> String {
    let d = TestDomain::new(tag);
    let out = Command::new(VCC)
        .args(["demo", "--domain", &d.name, "--timeout", "60", "--no-plot"])
        .args(args)
        .output()
        .expect("run vcc demo");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    println!("{text}");
    assert!(
        out.status.success(),
        "vcc demo {args:?} failed: {text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // converged includes vcc-rt's ControllerStatus saying `running` (the 7-joint loop
    // publishes it, as the 6-joint one)
    assert!(text.contains("converged at t ="), "{text}");
    assert!(number_after_key(&text, "vcc-rt status:") > 10.0, "{text}");
    assert!(text.contains("last state running"), "{text}");
    let initial = number_after_key(&text, "initial error: |e_lin| =");
    let final_px = number_after_key(&text, "final error: |e_lin| =");
    let final_deg = number_after_key(&text[text.find("final error").unwrap()..], "orientation");
    assert!(
        initial > 10.0,
        "the goal is away from the start: {initial} px"
    );
    assert!(final_px < 2.0, "{final_px} px");
    assert!(final_deg < 1.0, "{final_deg} deg");
    let states = number_after_key(&text, "joint limits:");
    assert!(states > 500.0, "{states} joint states checked");
    assert!(
        text.contains(" 0 outside the position limits, 0 above the speed limits"),
        "{text}"
    );
    assert!(number_after_key(&text, "closest to a position limit:") > 0.0);
    // the loop servoed (vcc-rt's summary) without a law error
    assert!(number_after_key(&text, "cycles,") > 500.0, "{text}");
    assert!(text.contains(" servoing, 0 law errors"), "{text}");
    text
}
