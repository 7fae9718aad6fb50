//! The chain across two iceoryx2 domains of this machine, bridged by two `vcc-tunnel` ends over
//! Zenoh on loopback: `vcc sim-camera` in the camera domain; `vcc rt` and `vcc sim-robot` in the
//! controller domain. The domains have names (and shared memory) of their own; the services
//! travel under the names of a third, the tunnel's `wire_domain`.
//!
//! The demo must converge through the tunnel (the controller's own |e_lin| < 2 px and angle
//! error < 1.5 deg while servoing or briefly holding on stale features, for 1 s, from its
//! ControllerStatus); killing both tunnel ends
//! must bring the controller to Holding; restarting them, back to servoing. `JointCommand` never
//! appears in the camera domain; the status comes back to it.
//!
//! The three processes are the root workspace's `vcc` binary (this workspace must not link
//! vcc-rt: it would bring iceoryx2's `log` logger beside the backend's `console` one). It is
//! `$VCC_EXE` if set, else `vcc` in this test's target directory (the root's `cargo test` or
//! `cargo build --bin vcc` with the same CARGO_TARGET_DIR puts it there), else
//! `../target/debug/vcc`; if none exists, it is built with `cargo build --bin vcc` in the root.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use vcc_ipc::msgs::{ControllerState, ControllerStatus};
use vcc_ipc::{Domain, ServiceKind, Topic};

struct Proc {
    name: String,
    child: Child,
}

impl Proc {
    fn spawn(name: &str, exe: &Path, args: &[&str], cwd: &Path, log: &Path) -> Proc {
        let f = std::fs::File::create(log).unwrap();
        let child = Command::new(exe)
            .args(args)
            .current_dir(cwd)
            .stdin(Stdio::null())
            .stdout(f.try_clone().unwrap())
            .stderr(f)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {}: {e}", exe.display()));
        Proc {
            name: name.to_owned(),
            child,
        }
    }
    fn alive(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }
    fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
    fn term(&mut self) {
        if self.alive() {
            // SAFETY: kill(2) on our own child.
            unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_secs(5) {
                if !self.alive() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        self.kill9();
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.term();
    }
}

fn vcc_candidates() -> Vec<PathBuf> {
    let mut v = Vec::new();
    if let Some(p) = std::env::var_os("VCC_EXE") {
        return vec![PathBuf::from(p)];
    }
    // target/<profile>/deps/loopback_demo-HASH -> target/<profile>/vcc
    if let Some(dir) = std::env::current_exe()
        .ok()
        .as_deref()
        .and_then(Path::parent)
        .and_then(Path::parent)
    {
        v.push(dir.join("vcc"));
    }
    v.push(root().join("target/debug/vcc"));
    v
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn vcc_exe() -> PathBuf {
    if let Some(p) = vcc_candidates().into_iter().find(|p| p.is_file()) {
        return p;
    }
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    eprintln!("no vcc binary in {:?}: building it", vcc_candidates());
    let st = Command::new(cargo)
        .args(["build", "--bin", "vcc", "--manifest-path"])
        .arg(root().join("Cargo.toml"))
        .status()
        .expect("running cargo build --bin vcc");
    assert!(st.success(), "cargo build --bin vcc failed");
    vcc_candidates()
        .into_iter()
        .find(|p| p.is_file())
        .unwrap_or_else(|| panic!("no vcc binary in {:?} after building it", vcc_candidates()))
}

fn check_alive(procs: &mut [Proc], ends: &mut [Proc], tmp: &Path) {
    for p in procs.iter_mut().chain(ends.iter_mut()) {
        assert!(p.alive(), "{} exited\n{}", p.name, logs(tmp));
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn logs(dir: &Path) -> String {
    let mut s = String::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "log") {
            let t = std::fs::read_to_string(&p).unwrap_or_default();
            let tail: Vec<&str> = t.lines().rev().take(15).collect();
            s += &format!("--- {} (tail)\n", p.display());
            for l in tail.iter().rev() {
                s += l;
                s.push('\n');
            }
        }
    }
    s
}

#[test]
fn demo_converges_through_the_tunnel_holds_without_it_and_recovers() {
    let vcc = vcc_exe();
    let tunnel = PathBuf::from(env!("CARGO_BIN_EXE_vcc-tunnel"));
    let pid = std::process::id();
    let tmp = std::env::temp_dir().join(format!("vcc-tunnel-test-{pid}"));
    std::fs::create_dir_all(&tmp).unwrap();
    let (cam, ctl, wire) = (
        format!("tcam-{pid}"),
        format!("tctl-{pid}"),
        format!("twire-{pid}"),
    );
    let port = free_port();
    let tunnel_cfg = tmp.join("tunnel.toml");
    std::fs::write(
        &tunnel_cfg,
        format!(
            "clock = \"shared\"\n\
             wire_domain = \"{wire}\"\n\
             [services]\n\
             stereo_features = \"camera\"\n\
             target = \"camera\"\n\
             marker_pose = \"controller\"\n\
             controller_status = \"controller\"\n\
             [ends.camera]\n\
             domain = \"{cam}\"\n\
             listen = [\"tcp/127.0.0.1:{port}\"]\n\
             [ends.controller]\n\
             domain = \"{ctl}\"\n\
             connect = [\"tcp/127.0.0.1:{port}\"]\n"
        ),
    )
    .unwrap();
    // The demo's configuration as it is (robot base "auto": every process places the robot the
    // same way from the same file).
    let rt_cfg_s = root().join("configs/rt-demo.toml").display().to_string();
    let tunnel_cfg_s = tunnel_cfg.display().to_string();

    let start_end = |end: &str| {
        Proc::spawn(
            &format!("tunnel-{end}"),
            &tunnel,
            &[
                "run",
                "--config",
                &tunnel_cfg_s,
                "--end",
                end,
                "--report",
                "2",
            ],
            &tmp,
            &tmp.join(format!("tunnel-{end}.log")),
        )
    };
    let mut ends = vec![start_end("camera"), start_end("controller")];
    let mut procs = vec![
        Proc::spawn(
            "sim-robot",
            &vcc,
            &[
                "sim-robot",
                "--domain",
                &ctl,
                "--config",
                &rt_cfg_s,
                "--quiet",
            ],
            &tmp,
            &tmp.join("sim-robot.log"),
        ),
        Proc::spawn(
            "vcc-rt",
            &vcc,
            &["rt", "--domain", &ctl, "--config", &rt_cfg_s],
            &tmp,
            &tmp.join("vcc-rt.log"),
        ),
        Proc::spawn(
            "sim-camera",
            &vcc,
            &[
                "sim-camera",
                "--domain",
                &cam,
                "--config",
                &rt_cfg_s,
                "--source",
                "robot",
                "--drop",
                "0.05",
                "--quiet",
            ],
            &tmp,
            &tmp.join("sim-camera.log"),
        ),
    ];

    let dom_b = Domain::new(&ctl).unwrap();
    let dom_a = Domain::new(&cam).unwrap();
    let (node_b, _) = vcc_ipc::create_node(&dom_b, "tunnel-test-observer").unwrap();
    let (node_a, _) = vcc_ipc::create_node(&dom_a, "tunnel-test-observer").unwrap();
    let status = Topic::<ControllerStatus>::open(&node_b, &dom_b)
        .unwrap()
        .subscriber(None)
        .unwrap();
    let status_at_camera = Topic::<ControllerStatus>::open(&node_a, &dom_a)
        .unwrap()
        .subscriber(None)
        .unwrap();
    let mut last: Option<ControllerStatus> = None;
    // Waits until `pred(state, |e_lin| px, angle deg)` holds for `hold`, within `timeout`.
    let mut wait_for = |what: &str,
                        timeout: Duration,
                        hold: Duration,
                        procs: &mut Vec<Proc>,
                        ends: &mut Vec<Proc>,
                        pred: &dyn Fn(Option<ControllerState>, f64, f64) -> bool|
     -> f64 {
        let t0 = Instant::now();
        let mut since: Option<Instant> = None;
        while t0.elapsed() < timeout {
            std::thread::sleep(Duration::from_millis(10));
            check_alive(procs, ends, &tmp);
            while let Ok(Some((s, _))) = status.receive_latest() {
                last = Some(s.msg);
            }
            let (state, px, deg) = last.map_or((None, f64::INFINITY, f64::INFINITY), |s| {
                (s.controller_state(), s.e_lin_px, s.e_ang_rad.to_degrees())
            });
            if pred(state, px, deg) {
                let s = *since.get_or_insert_with(Instant::now);
                if s.elapsed() >= hold {
                    return t0.elapsed().as_secs_f64();
                }
            } else {
                since = None;
            }
        }
        let l = last.map(|s| (s.state_name(), s.e_lin_px, s.e_ang_rad.to_degrees()));
        panic!(
            "{what}: not within {timeout:?} (last status: state, |e_lin| px, deg {l:?})\n{}",
            logs(&tmp)
        );
    };
    let servoing = |s: Option<ControllerState>| s == Some(ControllerState::Running);
    let t = wait_for(
        "converged through the tunnel",
        Duration::from_secs(90),
        Duration::from_secs(1),
        &mut procs,
        &mut ends,
        // A brief `features_stale` hold (the tunnel's loss and scheduling jitter on a loaded
        // 2-core machine, beside `--drop 0.05`) does not undo convergence: the error must stay
        // below the bounds through it, but the window is not restarted by it.
        &|s, px, deg| (servoing(s) || s == Some(ControllerState::Holding)) && px < 2.0 && deg < 1.5,
    );
    eprintln!("converged through the tunnel after {t:.1} s");

    // The status crossed back to the camera domain.
    let t0 = Instant::now();
    let mut back = None;
    while back.is_none() && t0.elapsed() < Duration::from_secs(5) {
        back = status_at_camera.receive_latest().ok().flatten();
        std::thread::sleep(Duration::from_millis(10));
    }
    let (back, _) = back.expect("no ControllerStatus in the camera domain");
    assert!(back.msg.cycles > 0, "{:?}", back.msg.state_name());

    // Joint commands never crossed: the camera domain has no such service.
    let jc = dom_a.service_name(ServiceKind::JointCommand).unwrap();
    assert!(
        !<iceoryx2::prelude::ipc::Service as iceoryx2::service::Service>::does_exist(
            &jc,
            dom_a.config(),
            iceoryx2::prelude::MessagingPattern::PublishSubscribe
        )
        .unwrap(),
        "JointCommand exists in the camera domain"
    );

    // Kill both ends: no features reach the controller -> Holding.
    for e in &mut ends {
        e.kill9();
    }
    let t = wait_for(
        "holding without the tunnel",
        Duration::from_secs(10),
        Duration::from_millis(200),
        &mut procs,
        &mut Vec::new(),
        &|s, _, _| s == Some(ControllerState::Holding),
    );
    eprintln!("holding {t:.2} s after the tunnel was killed");

    // Restart: features flow again -> servoing.
    let mut ends = vec![start_end("camera"), start_end("controller")];
    let t = wait_for(
        "servoing after the tunnel restarted",
        Duration::from_secs(30),
        Duration::from_millis(500),
        &mut procs,
        &mut ends,
        &|s, _, _| servoing(s),
    );
    eprintln!("servoing {t:.2} s after the tunnel restarted");
    drop(status);
    drop(status_at_camera);
    for p in procs.iter_mut().rev() {
        p.term();
    }
    for e in &mut ends {
        e.term();
    }
    drop((node_a, node_b));
    let _ = std::fs::remove_dir_all(&tmp);
}
