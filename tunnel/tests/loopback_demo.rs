//! The chain across two iceoryx2 domains of this machine, bridged by two `vcc-tunnel` ends over
//! Zenoh on loopback: `vcc sim-camera` in the camera domain; `vcc rt` and `vcc sim-robot` in the
//! controller domain. Both domains carry the same service names (`vcc/...`) in separate shared
//! memory (iceoryx2 prefixes from `config/iceoryx2.toml` in each side's working directory).
//!
//! The demo must converge through the tunnel (|e_lin| < 2 px, < 1 deg, servoing for 1 s);
//! killing both tunnel ends must bring the controller to Holding; restarting them, back to
//! servoing. `JointCommand` never appears in the camera domain.
//!
//! Needs the `vcc` binary next to this test's target directory (`cargo test --workspace`
//! builds it; alone: `cargo build -p vcc-servo --bin vcc` first).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use vcc_ipc::msgs::{ControllerState, ControllerStatus, MarkerPose};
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

fn vcc_exe() -> PathBuf {
    // target/<profile>/deps/loopback_demo-HASH -> target/<profile>/vcc
    let me = std::env::current_exe().unwrap();
    let dir = me.parent().and_then(Path::parent).unwrap();
    let vcc = dir.join("vcc");
    assert!(
        vcc.exists(),
        "{} is missing: build it first (`cargo build -p vcc-servo --bin vcc`; `cargo test \
         --workspace` does)",
        vcc.display()
    );
    vcc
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
    let (dir_a, dir_b) = (tmp.join("camera"), tmp.join("controller"));
    let (prefix_a, prefix_b) = (format!("vcctA{pid}_"), format!("vcctB{pid}_"));
    for (d, p) in [(&dir_a, &prefix_a), (&dir_b, &prefix_b)] {
        std::fs::create_dir_all(d.join("config")).unwrap();
        // iceoryx2 reads ./config/iceoryx2.toml first: the processes started in `d` use the
        // default domain `vcc` with this prefix.
        std::fs::write(
            d.join("config/iceoryx2.toml"),
            format!("[global]\nprefix = \"{p}\"\n"),
        )
        .unwrap();
    }
    let port = free_port();
    let tunnel_cfg = tmp.join("tunnel.toml");
    std::fs::write(
        &tunnel_cfg,
        format!(
            "clock = \"shared\"\n\
             [services]\n\
             stereo_features = \"camera\"\n\
             target = \"camera\"\n\
             marker_pose = \"controller\"\n\
             controller_status = \"controller\"\n\
             [ends.camera]\n\
             iceoryx2_prefix = \"{prefix_a}\"\n\
             listen = [\"tcp/127.0.0.1:{port}\"]\n\
             [ends.controller]\n\
             iceoryx2_prefix = \"{prefix_b}\"\n\
             connect = [\"tcp/127.0.0.1:{port}\"]\n"
        ),
    )
    .unwrap();

    // The demo's configuration, resolved once (robot base) as `vcc demo` does.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join("configs/rt-demo.toml")).unwrap();
    let cfg = vcc_rt::config::Config::from_toml(&text).unwrap();
    let first = vcc_rt::setup::resolve(&cfg, &root.join("configs")).unwrap();
    let effective = vcc_rt::setup::effective_toml(&text, &first).unwrap();
    let rt_cfg = tmp.join("rt.toml");
    std::fs::write(&rt_cfg, effective).unwrap();
    let cfg = vcc_rt::config::Config::load(&rt_cfg).unwrap();
    let setup = vcc_rt::setup::resolve(&cfg, &tmp).unwrap();
    let reference = setup.reference.expect("goal valid for the VCC model");
    let rt_cfg_s = rt_cfg.display().to_string();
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
                "vcc",
                "--config",
                &rt_cfg_s,
                "--quiet",
            ],
            &dir_b,
            &tmp.join("sim-robot.log"),
        ),
        Proc::spawn(
            "vcc-rt",
            &vcc,
            &["rt", "--domain", "vcc", "--config", &rt_cfg_s],
            &dir_b,
            &tmp.join("vcc-rt.log"),
        ),
        Proc::spawn(
            "sim-camera",
            &vcc,
            &[
                "sim-camera",
                "--domain",
                "vcc",
                "--config",
                &rt_cfg_s,
                "--source",
                "robot",
                "--drop",
                "0.05",
                "--quiet",
            ],
            &dir_a,
            &tmp.join("sim-camera.log"),
        ),
    ];

    // The observer watches the controller domain directly (this process has no ./config).
    let dom_b = Domain::with_prefix("vcc", &prefix_b).unwrap();
    let dom_a = Domain::with_prefix("vcc", &prefix_a).unwrap();
    let (node, _) = vcc_ipc::create_node(&dom_b, "tunnel-test-observer").unwrap();
    let status = Topic::<ControllerStatus>::open(&node, &dom_b)
        .unwrap()
        .subscriber(None)
        .unwrap();
    let pose = Topic::<MarkerPose>::open(&node, &dom_b)
        .unwrap()
        .subscriber(None)
        .unwrap();
    let model = setup.chain.model();
    let mut last_state: Option<ControllerState> = None;
    // Waits until `pred(state, px, deg)` holds for `hold`, within `timeout`.
    let mut wait_for = |what: &str,
                        timeout: Duration,
                        hold: Duration,
                        procs: &mut Vec<Proc>,
                        ends: &mut Vec<Proc>,
                        pred: &dyn Fn(Option<ControllerState>, f64, f64) -> bool|
     -> f64 {
        let t0 = Instant::now();
        let mut since: Option<Instant> = None;
        let (mut px, mut deg) = (f64::INFINITY, f64::INFINITY);
        while t0.elapsed() < timeout {
            std::thread::sleep(Duration::from_millis(10));
            check_alive(procs, ends, &tmp);
            while let Ok(Some((s, _))) = status.receive_latest() {
                last_state = s.msg.controller_state();
            }
            if let Ok(Some((m, _))) = pose.receive_latest() {
                let p = vcc_core::Vec3::from(m.msg.position);
                let r = vcc_ipc::msgs::rotation_matrix(&m.msg.rotation);
                if let Ok(xs) = model.features_from_point(&p) {
                    px = (xs - reference.xs).norm();
                    deg = vcc_core::so3::angle(&(r * setup.goal.r.transpose())).to_degrees();
                }
            }
            if pred(last_state, px, deg) {
                let s = *since.get_or_insert_with(Instant::now);
                if s.elapsed() >= hold {
                    return t0.elapsed().as_secs_f64();
                }
            } else {
                since = None;
            }
        }
        panic!(
            "{what}: not within {timeout:?} (state {last_state:?}, |e_lin| {px:.2} px, {deg:.2} deg)\n{}",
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
        &|s, px, deg| servoing(s) && px < 2.0 && deg < 1.0,
    );
    eprintln!("converged through the tunnel after {t:.1} s");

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
    drop(pose);
    for p in procs.iter_mut().rev() {
        p.term();
    }
    for e in &mut ends {
        e.term();
    }
    drop(node);
    let _ = std::fs::remove_dir_all(&tmp);
}
