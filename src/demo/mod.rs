//! The demonstration's orchestration (`vcc demo`): the UR5 regulation scenario as three processes
//! over iceoryx2, `vcc sim-robot` (the plant), `vcc sim-camera` (30 Hz features) and the real-time
//! loop (`vcc rt` or a `vcc-rt` binary), with the demo itself watching the true marker pose until
//! the visual error has converged.
//!
//! The command line (`src/cli/demo.rs`) only parses its arguments into [`DemoOptions`], calls
//! [`run`] and turns the [`DemoOutcome`] or [`DemoError`] into an exit code.

pub mod seven;
pub mod track;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use vcc_core::Vec3;
use vcc_core::pose::Pose;
use vcc_core::robot::Chain;
use vcc_core::robot::placement::Q_START;
use vcc_core::so3::{angle, log};
use vcc_core::vcc::VccModel;
use vcc_core::{Mat3, Vec6};
use vcc_ipc::msgs::{
    ControllerState, ControllerStatus, JointState, MarkerPose, StereoFeatures, TrueCorners,
};
use vcc_ipc::{IpcError, IpcNode, Topic};
use vcc_rt::config::{Config, RigName};
use vcc_rt::setup;
use vcc_sim::ur5_scenario::{
    ControllerKind, GoalOffset, Task, Ur5Config, Ur5Metrics, Ur5Record, Ur5Run, Ur5Scene,
};

/// The built-in demo configuration (`configs/rt-demo.toml`).
pub const DEMO_CONFIG: &str = include_str!("../../configs/rt-demo.toml");

/// What the demo runs with (the options of `vcc demo`, same names).
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// vcc-rt configuration (`None`: the built-in [`DEMO_CONFIG`]).
    pub config: Option<PathBuf>,
    /// Rig replacing the configuration's `rig`: a built-in (`o`, `a`, `tripod`) or a rig file
    /// (relative to the working directory).
    pub rig: Option<String>,
    /// The controller, replacing the configuration's `controller.kind` (`None`: the
    /// configuration's; the built-in one runs `kinematic`).
    pub controller: Option<ControllerKind>,
    /// Arm model (URDF, or a DH table in TOML) replacing the configuration's `robot.model`
    /// (`None`: the configuration's, by default the built-in UR5); all processes use it.
    pub robot: Option<PathBuf>,
    /// Domain of the three processes (`None`: `demo-<pid>`, its files removed afterwards).
    pub domain: Option<String>,
    /// Give up after this many seconds (s, > 0).
    pub timeout: f64,
    /// The plot (PNG); its CSV goes next to it (same name, `.csv`).
    pub plot: PathBuf,
    /// Do not write the plot and CSV.
    pub no_plot: bool,
    /// Camera frame-drop probability passed to `vcc sim-camera` (0..1).
    pub drop: f64,
    /// Run the loop with this `vcc-rt` binary instead of `vcc rt` of [`DemoOptions::vcc_exe`].
    pub rt_exe: Option<PathBuf>,
    /// The `vcc` executable that runs `sim-robot`, `sim-camera` (and `rt`, without `rt_exe`).
    pub vcc_exe: PathBuf,
    /// Where the features come from (projected corners or ArUco detection in rendered images).
    pub perception: Perception,
    /// Python of the perception process (`None`: [`default_python`]).
    pub python: Option<PathBuf>,
    /// The perception process writes its JSON statistics (detection error, latency split) to
    /// this file at exit ([`Perception::Aruco`] only; `None`: a file in the log directory).
    pub perception_score: Option<PathBuf>,
    /// Track the moving target marker ([`track`]; [`Perception::Aruco`] only) instead of
    /// regulating to the configuration's goal.
    pub track: bool,
    /// The visual offset of the tracking task on `X_s(o)` = `(u_l, v_l, u_rv)`, px (the paper's
    /// `[118, 20, -100]`).
    pub target_offset: Vec3,
    /// Tracking: seconds after the loop first servos to a target before the error is scored (s).
    pub track_settle: f64,
    /// Tracking: seconds of scored tracking, then the demo stops (s, > 0).
    pub track_duration: f64,
    /// The plant `vcc sim-robot` runs (`--backend`; MuJoCo uses [`DemoOptions::python`] too).
    pub plant: Plant,
}

/// Plants of `vcc demo --plant` (`vcc sim-robot --backend`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Plant {
    /// The project's RK4 plant (vcc_sim::ur5).
    #[default]
    Builtin,
    /// MuJoCo on the arm's URDF (ipc_bridge/python/mujoco_plant.py).
    Mujoco,
}

/// Feature sources of `vcc demo --perception`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Perception {
    /// Projected corners from vcc sim-camera (three processes).
    #[default]
    Sim,
    /// Rendered images (vcc sim-camera --render) and the ArUco perception process
    /// ipc_bridge/python/perception.py (four processes).
    Aruco,
}

/// The perception script of this checkout.
pub const PERCEPTION_SCRIPT: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/ipc_bridge/python/perception.py"
);

/// The default Python of the perception process: `$VCC_PYTHON`, else this checkout's venv
/// (ipc_bridge/python/setup_venv.sh, target/iceoryx2-venv).
pub fn default_python() -> PathBuf {
    std::env::var_os("VCC_PYTHON").map_or_else(
        || {
            PathBuf::from(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/target/iceoryx2-venv/bin/python"
            ))
        },
        PathBuf::from,
    )
}

/// How a demo that ran ended.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoOutcome {
    /// Time of convergence since the start (s): |e_lin| < 2 px and the orientation error < 1 deg
    /// held for 1 s while servoing; `None`: not converged.
    pub converged_at_s: Option<f64>,
    /// Why the watch stopped early (a process exited, interrupted), if it did.
    pub failure: Option<String>,
    /// The tracking window's ground-truth error (`--track`; `None`: no frame was scored).
    pub tracking: Option<track::Tracking>,
    /// Capture -> command latency of the frames vcc-rt used (`None`: no status sampled).
    pub latency: Option<track::Latency>,
    /// The joint-limit statistics of a 7-joint run ([`seven`]; `None` for 6 joints).
    pub joint_limits: Option<seven::JointLimitReport>,
}

/// Why the demo could not be set up or run.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// A bad option or a configuration that cannot be set up (the message names which).
    #[error("{0}")]
    Usage(String),
    /// The goal is not valid for the VCC model on this rig (the demo's error measure needs it).
    #[error("{0}")]
    Goal(String),
    /// A process could not be started.
    #[error("starting {}: {reason}", exe.display())]
    Spawn {
        /// The executable.
        exe: PathBuf,
        /// The operating system's error.
        reason: std::io::Error,
    },
    /// Reading or writing a file (configuration, log, plot, summary) or the output.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// The demo's own iceoryx2 node or subscribers.
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

/// A child process, stopped with SIGTERM (then SIGKILL after 5 s) on drop.
struct Proc {
    name: &'static str,
    child: Child,
}

impl Proc {
    fn spawn(name: &'static str, exe: &Path, args: &[&str], log: &Path) -> Result<Self, DemoError> {
        let f = std::fs::File::create(log)?;
        let child = Command::new(exe)
            .args(args)
            .stdin(Stdio::null())
            .stdout(f.try_clone()?)
            .stderr(f)
            .spawn()
            .map_err(|reason| DemoError::Spawn {
                exe: exe.to_path_buf(),
                reason,
            })?;
        Ok(Self { name, child })
    }

    /// Starts the loop: `rt_exe` (`vcc` with the `rt` subcommand, or `--rt-exe`) with the
    /// demo's configuration, domain and summary path; its output in `log`.
    fn spawn_rt(
        args: &DemoOptions,
        config: &Path,
        domain: &str,
        summary: &Path,
        log: &Path,
    ) -> Result<Self, DemoError> {
        let (exe, prefix): (&Path, &[&str]) = match &args.rt_exe {
            Some(p) => (p, &[]),
            None => (&args.vcc_exe, &["rt"]),
        };
        let config = config.display().to_string();
        let summary = summary.display().to_string();
        let rest = [
            "--config",
            &config,
            "--domain",
            domain,
            "--summary",
            &summary,
        ];
        let argv: Vec<&str> = prefix.iter().copied().chain(rest).collect();
        Self::spawn("vcc-rt", exe, &argv, log)
    }

    fn alive(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    /// SIGTERM and a bounded wait; the exit code (None: killed or timed out).
    fn stop(&mut self, wait: Duration) -> Option<i32> {
        if self.alive()
            && let Ok(pid) = i32::try_from(self.child.id())
        {
            // SAFETY: kill(2) on our own child's pid.
            unsafe {
                libc::kill(pid, libc::SIGTERM);
            }
        }
        let t0 = Instant::now();
        while t0.elapsed() < wait {
            if let Ok(Some(s)) = self.child.try_wait() {
                return s.code();
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        None
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if self.alive() {
            self.stop(Duration::from_secs(5));
        }
    }
}

/// Errors of a marker pose against the goal.
#[derive(Debug, Clone, Copy, Default)]
struct Errors {
    e: Vec6,
    px: f64,
    rad: f64,
    mm: f64,
    deg: f64,
}

fn errors(model: &VccModel, goal: &Pose, xs_goal: &Vec3, p: &Vec3, r: &Mat3) -> Option<Errors> {
    let xs = model.features_from_point(p).ok()?;
    let el = xs - xs_goal;
    let ew = log(&(r * goal.r.transpose())).ok()?;
    let rad = angle(&(r * goal.r.transpose()));
    Some(Errors {
        e: Vec6::new(el.x, el.y, el.z, ew.x, ew.y, ew.z),
        px: el.norm(),
        rad,
        mm: (p - goal.t).norm() * 1e3,
        deg: rad.to_degrees(),
    })
}

/// Runs the demo: starts the three processes, watches the true marker pose until convergence or
/// `args.timeout`, stops them and writes the summary (and the plot and CSV) to `out`.
///
/// `Ok` also when the demo did not converge ([`DemoOutcome::converged_at_s`] is `None` then);
/// `Err` when it could not be set up or run.
pub fn run(args: &DemoOptions, out: &mut dyn Write) -> Result<DemoOutcome, DemoError> {
    let pid = std::process::id();
    let domain_name = args.domain.clone().unwrap_or_else(|| format!("demo-{pid}"));
    let domain = vcc_ipc::Domain::new(&domain_name)
        .map_err(|e| DemoError::Usage(format!("--domain: {e}")))?;
    if !(args.timeout > 0.0 && args.timeout.is_finite()) {
        return Err(DemoError::Usage(format!(
            "--timeout: must be > 0, got {}",
            args.timeout
        )));
    }
    let tmp = std::env::temp_dir().join(format!("vcc-demo-{pid}"));
    std::fs::create_dir_all(&tmp)?;
    let usage = |what: &str, e: &dyn std::fmt::Display| DemoError::Usage(format!("{what}: {e}"));
    let (text, mut cfg, dir) = match &args.config {
        Some(p) => (
            std::fs::read_to_string(p).map_err(|e| usage("--config", &e))?,
            Config::load(p).map_err(|e| usage("--config", &e))?,
            setup::config_dir(p).to_path_buf(),
        ),
        None => (
            DEMO_CONFIG.to_owned(),
            Config::from_toml(DEMO_CONFIG).map_err(|e| usage("built-in configuration", &e))?,
            PathBuf::from("."),
        ),
    };
    if let Some(rig) = &args.rig {
        cfg.rig = RigName(setup::rig_spec(Path::new("."), rig));
    }
    if let Some(r) = &args.robot {
        let abs = std::fs::canonicalize(r).unwrap_or_else(|_| r.clone());
        cfg.robot.model = Some(abs.display().to_string());
    }
    let kind = args.controller;
    if let Some(k) = kind {
        cfg.controller.kind = k;
    }
    match vcc_rt::redundant::joint_count(&cfg, &dir) {
        Ok(7) => return seven::run(args, out, &text, &cfg, &dir, &tmp, &domain),
        Ok(_) => {}
        Err(e) => return Err(usage("configuration", &e)),
    }
    let first = setup::resolve(&cfg, &dir).map_err(|e| usage("configuration", &e))?;
    // The one configuration of the three processes; the demo measures with what they read.
    let config_path = tmp.join("rt.toml");
    let mut effective =
        setup::effective_toml(&text, &first).map_err(|e| usage("configuration", &e))?;
    if let Some(k) = kind {
        effective = with_controller_kind(&effective, k.name());
    }
    std::fs::write(
        &config_path,
        format!(
            "# The effective configuration of this vcc demo (from {}): the rig as an absolute \
             path and the robot base resolved,\n# {}\n{effective}",
            args.config
                .as_ref()
                .map_or("the built-in configs/rt-demo.toml".to_owned(), |p| p
                    .display()
                    .to_string()),
            first.base_summary()
        ),
    )?;
    let cfg = Config::load(&config_path).map_err(|e| usage("effective configuration", &e))?;
    if let Some(k) = kind
        && cfg.controller.kind != k
    {
        return Err(DemoError::Usage(format!(
            "--controller {}: the effective configuration {} says {}",
            k.name(),
            config_path.display(),
            cfg.controller.kind.name()
        )));
    }
    let setup = setup::resolve(&cfg, &tmp).map_err(|e| usage("effective configuration", &e))?;
    let chain = setup.chain;
    let goal = setup.goal;
    // The demo measures its visual error with the VCC features (also for the classical law).
    let reference = setup.reference.ok_or_else(|| {
        DemoError::Goal(format!(
            "goal: not valid for the VCC model on this rig ({:?}); the demo measures its visual \
             error with the VCC features",
            setup.goal_view.vcc_error
        ))
    })?;
    let scene = Ur5Scene {
        truth: setup.rig.setup,
        estimated: setup.rig.setup,
        mount: setup.mount,
        start: setup.start,
        base: setup.base,
        q0: Vec6::from(Q_START),
    };

    let aruco = args.perception == Perception::Aruco;
    let plan = if args.track {
        if !aruco {
            return Err(DemoError::Usage(
                "--track: needs --perception aruco (the target marker is seen in rendered images)"
                    .to_owned(),
            ));
        }
        if !(args.track_duration > 0.0
            && args.track_settle >= 0.0
            && (args.track_duration + args.track_settle).is_finite())
        {
            return Err(DemoError::Usage(format!(
                "--track-duration must be > 0 and --track-settle >= 0, got {} and {}",
                args.track_duration, args.track_settle
            )));
        }
        let model = VccModel::from_setup(&setup.rig.setup)
            .map_err(|e| usage("--track: the rig's VCC model", &e))?;
        Some(
            track::TrackPlan::new(&model, &setup.start, args.target_offset)
                .map_err(|e| usage("--target-offset: no target start on this rig", &e))?,
        )
    } else {
        None
    };
    let vcc = args.vcc_exe.clone();
    // The loop runs as `vcc rt` (this executable) unless --rt-exe names a vcc-rt binary, so that
    // `cargo run -- demo` on a fresh clone needs nothing else built.
    let summary_path = tmp.join("summary.json");
    let _ = std::fs::remove_file(&summary_path);
    let drop_p = args.drop.to_string();
    let config_str = config_path.display().to_string();
    writeln!(
        out,
        "demo: domain `{domain_name}`, rig `{}` ({}), controller {}, {} Hz; logs in {}\n\
         demo: {}\n\
         demo: configuration of sim-robot, sim-camera and vcc rt: {config_str}",
        setup.rig.name,
        setup.rig_spec,
        cfg.controller.kind.name(),
        cfg.loop_.rate_hz,
        tmp.display(),
        first.base_summary(),
    )?;
    for w in first.warnings(&cfg) {
        writeln!(out, "demo: warning: {w}")?;
    }
    out.flush()?;
    let python_str = args
        .python
        .clone()
        .unwrap_or_else(default_python)
        .display()
        .to_string();
    let mut robot_args = vec![
        "sim-robot",
        "--domain",
        &domain_name,
        "--config",
        &config_str,
        "--quiet",
    ];
    if args.plant == Plant::Mujoco {
        robot_args.extend(["--backend", "mujoco", "--python", python_str.as_str()]);
    }
    let mut robot = Proc::spawn("sim-robot", &vcc, &robot_args, &tmp.join("sim-robot.log"))?;
    let flange_id = first.aruco_id.to_string();
    let mut camera_args = vec![
        "sim-camera",
        "--domain",
        &domain_name,
        "--config",
        &config_str,
        "--source",
        "robot",
        "--quiet",
    ];
    let camera_offset = plan.map(|p| p.camera_arg());
    if aruco {
        camera_args.push("--render");
        if let Some(o) = &camera_offset {
            camera_args.extend(["--target-marker", "moving", "--target-xs-offset", o]);
        }
    } else {
        camera_args.extend(["--drop", drop_p.as_str()]);
    }
    let mut camera = Proc::spawn(
        "sim-camera",
        &vcc,
        &camera_args,
        &tmp.join("sim-camera.log"),
    )?;
    let score_path = args
        .perception_score
        .clone()
        .unwrap_or_else(|| tmp.join("perception-score.json"));
    let _ = std::fs::remove_file(&score_path);
    let score_str = Some(score_path.display().to_string());
    let perception_offset = plan.map(|p| p.perception_arg());
    let mut perception = if aruco {
        let python = args.python.clone().unwrap_or_else(default_python);
        // the flange marker's id of `[marker] aruco_id`
        let mut pargs = vec![
            PERCEPTION_SCRIPT,
            "--domain",
            &domain_name,
            "--quiet",
            "--flange-id",
            &flange_id,
        ];
        if let Some(s) = &score_str {
            pargs.extend(["--score", s.as_str()]);
        }
        if let Some(o) = &perception_offset {
            pargs.extend(["--track", "--target-offset", o]);
        }
        Some(Proc::spawn(
            "perception",
            &python,
            &pargs,
            &tmp.join("perception.log"),
        )?)
    } else {
        None
    };
    let mut rt = Proc::spawn_rt(
        args,
        &config_path,
        &domain_name,
        &summary_path,
        &tmp.join("vcc-rt.log"),
    )?;

    let node = start_node(&domain, "vcc-demo")?;
    let pose_sub = Topic::<MarkerPose>::open(&node, &domain)?.subscriber(None)?;
    let joint_sub = Topic::<JointState>::open(&node, &domain)?.subscriber(None)?;
    let status_sub = Topic::<ControllerStatus>::open(&node, &domain)?.subscriber(None)?;
    let features_sub = Topic::<StereoFeatures>::open(&node, &domain)?.subscriber(None)?;
    let truth_sub = if plan.is_some() {
        Some(Topic::<TrueCorners>::open(&node, &domain)?.subscriber(None)?)
    } else {
        None
    };
    let mut latency = track::LatencyMeter::default();
    let mut tracker = track::TrackMeter::default();
    let mut track_start: Option<Instant> = None;
    let mut track_last: Option<track::TrackError> = None;
    let settle = Duration::from_secs_f64(args.track_settle);
    let window = Duration::from_secs_f64(args.track_duration);
    let mut track_done = false;

    let t0 = Instant::now();
    let timeout = Duration::from_secs_f64(args.timeout);
    let mut records: Vec<Ur5Record> = Vec::new();
    let mut samples: Vec<(f64, Errors)> = Vec::new();
    let mut last: Option<Errors> = None;
    let mut good_since: Option<Instant> = None;
    let mut converged_at: Option<f64> = None;
    let mut status: Option<ControllerStatus> = None;
    let mut joint: Option<JointState> = None;
    let mut r_s0: Option<Mat3> = None;
    let ysign = chain.options().ysign;
    let frame = |r: &Mat3| r * Mat3::from_diagonal(&Vec3::new(1.0, ysign, ysign));
    let mut next_print = Duration::from_secs(2);
    let theta = chain.chain().theta_friction();
    let mut failure: Option<String> = None;
    while t0.elapsed() < timeout {
        if !vcc_ipc_sleep(&node, Duration::from_millis(10))? {
            failure = Some("interrupted".to_owned());
            break;
        }
        for p in [&mut robot, &mut camera, &mut rt]
            .into_iter()
            .chain(perception.as_mut())
        {
            if !p.alive() {
                failure = Some(format!("{} exited", p.name));
            }
        }
        if failure.is_some() {
            break;
        }
        while let Ok(Some(s)) = status_sub.receive() {
            latency.status(&s.msg);
            status = Some(s.msg);
        }
        while let Ok(Some(f)) = features_sub.receive() {
            latency.feature(&f.msg);
        }
        let servoing_now = status
            .and_then(|s| s.controller_state())
            .is_some_and(|s| s == ControllerState::Running);
        if let (Some(plan), Some(sub)) = (&plan, &truth_sub) {
            if track_start.is_none() && servoing_now && status.is_some_and(|s| s.target_seq > 0) {
                track_start = Some(Instant::now());
                writeln!(
                    out,
                    "demo: t = {:5.1} s  servoing to the target (Target seq {}); scoring from \
                     t + {} s for {} s",
                    t0.elapsed().as_secs_f64(),
                    status.map_or(0, |s| s.target_seq),
                    args.track_settle,
                    args.track_duration
                )?;
            }
            while let Ok(Some(tc)) = sub.receive() {
                let Some(e) = track::track_error(&chain, plan, &tc.msg) else {
                    continue;
                };
                track_last = Some(e);
                tracker.seen(&e);
                if let Some(ts) = track_start
                    && ts.elapsed() >= settle
                {
                    tracker.add(e, servoing_now);
                    if ts.elapsed() >= settle + window {
                        track_done = true;
                    }
                }
            }
            if track_done {
                break;
            }
        }
        while let Ok(Some((j, _))) = joint_sub.receive_latest() {
            joint = Some(j.msg);
        }
        let Ok(Some((mp, _))) = pose_sub.receive_latest() else {
            continue;
        };
        let p = Vec3::from(mp.msg.position);
        let r = vcc_ipc::msgs::rotation_matrix(&mp.msg.rotation);
        let Some(e) = errors(chain.model(), &goal, &reference.xs, &p, &r) else {
            continue;
        };
        let t = t0.elapsed().as_secs_f64();
        let r0 = *r_s0.get_or_insert_with(|| frame(&r));
        let xs = chain
            .model()
            .features_from_point(&p)
            .unwrap_or(reference.xs);
        let j = joint.unwrap_or_default();
        records.push(Ur5Record {
            t,
            q: Vec6::from(vcc_ipc::msgs::first6(&j.q)),
            qdot: Vec6::from(vcc_ipc::msgs::first6(&j.qdot)),
            tau: Vec6::from(vcc_ipc::msgs::first6(&j.tau)),
            qdot_cmd: Vec6::zeros(),
            xs,
            xs_meas: xs,
            xs_des: reference.xs,
            xs_target: reference.xs,
            rot: log(&(frame(&r) * r0.transpose())).unwrap_or_default(),
            rot_des: log(&(reference.r_s * r0.transpose())).unwrap_or_default(),
            e: e.e,
            pos_err_mm: e.mm,
            ang_err_deg: e.deg,
            // The adaptive controller's estimate as vcc-rt publishes it (the nominal masses
            // and no deviation for the other kinds, which estimate nothing).
            masses: Vec6::from_fn(|i, _| {
                status
                    .filter(|s| s.theta_count > 0)
                    .and_then(|s| s.theta_masses.get(i).copied())
                    .filter(|m| m.is_finite())
                    .unwrap_or_else(|| theta.get(10 * i).copied().unwrap_or(1.0))
            }),
            theta_dev: status
                .filter(|s| s.theta_count > 0 && s.theta_rel_dev.is_finite())
                .map_or(0.0, |s| s.theta_rel_dev),
            torque_saturated: false,
            speed_scale: 1.0,
            error: None,
        });
        samples.push((t, e));
        last = Some(e);
        let servoing = status
            .and_then(|s| s.controller_state())
            .is_some_and(|s| s == ControllerState::Running);
        if plan.is_none() && e.px < 2.0 && e.deg < 1.0 && servoing {
            let since = *good_since.get_or_insert_with(Instant::now);
            if since.elapsed() >= Duration::from_secs(1) {
                converged_at = Some(t);
                break;
            }
        } else {
            good_since = None;
        }
        if t0.elapsed() >= next_print {
            next_print += Duration::from_secs(2);
            if plan.is_some() {
                let te = track_last.unwrap_or(track::TrackError {
                    px: f64::NAN,
                    deg: f64::NAN,
                    offset_drift_px: f64::NAN,
                    xs: Vec3::repeat(f64::NAN),
                    xs_d: Vec3::repeat(f64::NAN),
                });
                writeln!(
                    out,
                    "demo: t = {t:5.1} s  tracking |e_lin| = {:7.2} px  |e_w| = {:6.2} deg  \
                     state {}",
                    te.px,
                    te.deg,
                    status
                        .and_then(|s| s.controller_state())
                        .map_or("-", ControllerState::name)
                )?;
                out.flush()?;
                continue;
            }
            writeln!(
                out,
                "demo: t = {t:5.1} s  |e_lin| = {:7.2} px  |e_w| = {:6.2} deg  state {}",
                e.px,
                e.deg,
                status
                    .and_then(|s| s.controller_state())
                    .map_or("-", ControllerState::name)
            )?;
            out.flush()?;
        }
    }
    if plan.is_some() && !track_done && failure.is_none() {
        failure = Some(format!(
            "the tracking window did not complete within --timeout {} s",
            args.timeout
        ));
    }
    drop(pose_sub);
    drop(joint_sub);
    drop(status_sub);
    drop(features_sub);
    drop(truth_sub);
    let rt_code = rt.stop(Duration::from_secs(30));
    if let Some(p) = perception.as_mut() {
        p.stop(Duration::from_secs(5));
    }
    camera.stop(Duration::from_secs(5));
    robot.stop(Duration::from_secs(5));
    drop(node);
    if args.domain.is_none() {
        remove_domain_files(&domain);
    }

    let summary: Option<serde_json::Value> = std::fs::read_to_string(&summary_path)
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok());
    let e = last.unwrap_or_default();
    writeln!(out, "--- vcc demo summary ---")?;
    let tracking = tracker.result();
    match (&plan, converged_at) {
        (Some(plan), _) => {
            writeln!(
                out,
                "tracking: offset on X_s {:?} px as image shifts left ({:.1}, {:.1}) px, right \
                 ({:.1}, {:.1}) px; {}",
                plan.xs_offset.as_slice(),
                plan.left_shift.x,
                plan.left_shift.y,
                plan.right_shift.x,
                plan.right_shift.y,
                if track_done {
                    "window complete".to_owned()
                } else {
                    format!(
                        "window NOT complete ({})",
                        failure.as_deref().unwrap_or("timeout")
                    )
                }
            )?;
            match &tracking {
                Some(tr) => writeln!(
                    out,
                    "tracking error after {} s of settling, {} frames over {} s: |e_lin| RMS \
                     {:.2} px (p50 {:.2}, p99 {:.2}, max {:.2}), |e_w| RMS {:.3} deg (max {:.3}); \
                     frames not servoing {}; offset drift of the constant shifts RMS {:.2} px; \
                     an arm left at its start: RMS {:.2} px",
                    args.track_settle,
                    tr.frames,
                    args.track_duration,
                    tr.rms_px,
                    tr.px[0],
                    tr.px[1],
                    tr.px[2],
                    tr.rms_deg,
                    tr.max_deg,
                    tr.not_servoing,
                    tr.offset_drift_rms_px,
                    tr.still_rms_px
                )?,
                None => writeln!(out, "tracking error: no frame scored")?,
            }
        }
        (None, Some(t)) => writeln!(out, "converged: yes, after {t:.1} s (held 1 s)")?,
        (None, None) => writeln!(
            out,
            "converged: NO{}",
            failure
                .as_deref()
                .map(|f| format!(" ({f})"))
                .unwrap_or_else(|| format!(" within {} s", args.timeout))
        )?,
    }
    if plan.is_none() {
        writeln!(
            out,
            "final visual error: |e_lin| = {:.3} px, |e_w| = {:.4} rad; Cartesian error: {:.2} mm, {:.3} deg",
            e.px, e.rad, e.mm, e.deg
        )?;
    }
    let latency = latency.result();
    if let Some(l) = &latency {
        writeln!(
            out,
            "latency (ms, p50/p99/max, {} frames sampled by vcc-rt's status): capture -> first \
             command that used the frame {:.1} / {:.1} / {:.1}; features published -> accepted by \
             vcc-rt {:.2} / {:.2} / {:.2}",
            l.frames,
            l.capture_to_command[0],
            l.capture_to_command[1],
            l.capture_to_command[2],
            l.perception_to_controller[0],
            l.perception_to_controller[1],
            l.perception_to_controller[2],
        )?;
    }
    if let Some(s) = &summary {
        let g = |a: &str, b: &str| s[a][b].as_u64().unwrap_or(0) as f64 / 1e3;
        writeln!(
            out,
            "vcc-rt: {} cycles at {} Hz, {} overruns (longest run {}), exit code {}",
            s["cycles"],
            s["rate_hz"],
            s["overruns"],
            s["max_consecutive_overruns"],
            rt_code.map_or("killed".to_owned(), |c| c.to_string())
        )?;
        writeln!(
            out,
            "wake-up latency: p50 {:.1} us, p99 {:.1} us, max {:.1} us; compute: p50 {:.1} us, p99 {:.1} us, max {:.1} us",
            g("lateness_ns", "p50"),
            g("lateness_ns", "p99"),
            g("lateness_ns", "max"),
            g("compute_ns", "p50"),
            g("compute_ns", "p99"),
            g("compute_ns", "max"),
        )?;
        let tr: Vec<String> = s["transitions"]
            .as_array()
            .map(|a| {
                a.iter()
                    .map(|t| {
                        format!(
                            "{}->{} x{}",
                            t["from"].as_str().unwrap_or("?"),
                            t["to"].as_str().unwrap_or("?"),
                            t["count"]
                        )
                    })
                    .collect()
            })
            .unwrap_or_default();
        // `[[name, count], ...]` lists of the summary as `name xN`.
        let counts = |key: &str| -> Vec<String> {
            s[key]
                .as_array()
                .map(|a| {
                    a.iter()
                        .map(|r| format!("{} x{}", r[0].as_str().unwrap_or("?"), r[1]))
                        .collect()
                })
                .unwrap_or_default()
        };
        let reasons = counts("reasons");
        writeln!(
            out,
            "state transitions: {} ({})",
            tr.join(", "),
            reasons.join(", ")
        )?;
        for (what, key) in [
            ("features", "feature_rejects"),
            ("joint states", "joint_state_rejects"),
        ] {
            let causes = counts(key);
            if !causes.is_empty() {
                writeln!(out, "rejected {what}: {}", causes.join(", "))?;
            }
        }
        let warnings = s["rt"]["warnings"].as_array().cloned().unwrap_or_default();
        if warnings.is_empty() {
            writeln!(
                out,
                "real time: memory locked {}, policy {}, priority {}; kernel PREEMPT_RT: {}",
                s["rt"]["memory_locked"],
                s["rt"]["policy"].as_str().unwrap_or("?"),
                s["rt"]["fifo_priority"],
                s["preempt_rt"]
            )?;
        } else {
            writeln!(
                out,
                "real time: NOT available on this machine, ran with normal scheduling ({}); timing is best effort",
                warnings
                    .iter()
                    .map(|w| w.as_str().unwrap_or("?"))
                    .collect::<Vec<_>>()
                    .join("; ")
            )?;
        }
    } else {
        writeln!(
            out,
            "vcc-rt: no summary (see {})",
            tmp.join("vcc-rt.log").display()
        )?;
    }
    if aruco {
        writeln!(
            out,
            "features: ArUco perception on rendered images (4 processes; log {})",
            tmp.join("perception.log").display()
        )?;
        if let Some(s) = std::fs::read_to_string(&score_path)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        {
            let f =
                |v: &serde_json::Value| v.as_f64().map_or("-".to_owned(), |x| format!("{x:.3}"));
            let ms = |k: &str| {
                ["p50", "p99", "max"]
                    .map(|q| {
                        s[k][q]
                            .as_f64()
                            .map_or("-".to_owned(), |x| format!("{:.1}", x / 1e3))
                    })
                    .join(" / ")
            };
            writeln!(
                out,
                "perception: {} frames ({} skipped for a newer one), detected fraction {}, corner \
                 error RMS {} px, p99 {} px (statistics: {})",
                s["frames"],
                s["skipped_frames"],
                f(&s["detected_fraction"]),
                f(&s["corner_error_rms_px"]),
                f(&s["corner_error_p99_px"]),
                score_path.display()
            )?;
            writeln!(
                out,
                "perception latency (ms, p50/p99/max): capture -> image published (render) {}; \
                 image published -> perception {}; detection (both images) {}; detection -> \
                 features published {}; capture -> features published {}",
                ms("capture_to_image_published_us"),
                ms("publish_to_perception_us"),
                ms("detection_us"),
                ms("perception_publish_us"),
                ms("capture_to_features_published_us"),
            )?;
        }
    }
    if plan.is_some() && !args.no_plot {
        writeln!(
            out,
            "plot: not written for --track (the plot shows the regulation task)"
        )?;
    } else if !args.no_plot && !records.is_empty() {
        write_outputs(args, cfg.controller.kind, &scene, &records, &samples, out)?;
    }
    Ok(DemoOutcome {
        converged_at_s: converged_at,
        failure,
        tracking,
        latency,
        joint_limits: None,
    })
}

/// Removes what a finished demo domain leaves in /dev/shm (the dead-node clean-up first, then
/// iceoryx2's per-prefix management segment), so repeated demos do not accumulate files.
fn remove_domain_files(domain: &vcc_ipc::Domain) {
    vcc_ipc::node::cleanup_dead_nodes(domain);
    let Some(prefix) = vcc_ipc::Domain::file_prefix_of(domain.name()) else {
        return;
    };
    if let Ok(rd) = std::fs::read_dir("/dev/shm") {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// Sleeps `d`; `Ok(false)` if SIGINT/SIGTERM arrived.
fn vcc_ipc_sleep(node: &IpcNode, d: Duration) -> Result<bool, DemoError> {
    match vcc_ipc::node::wait(node, d) {
        Ok(()) => Ok(true),
        Err(IpcError::TerminationRequested(_)) => Ok(false),
        Err(e) => Err(e.into()),
    }
}

/// Creates the demo's node after removing the stale resources of dead nodes of the domain;
/// reports both on standard error (as the other processes of the chain do).
fn start_node(domain: &vcc_ipc::Domain, name: &str) -> Result<IpcNode, DemoError> {
    let (node, report) = vcc_ipc::create_node(domain, name)?;
    eprintln!(
        "{name}: domain `{}`; removed the resources of {} dead node(s){}",
        domain.name(),
        report.removed,
        if report.failed > 0 {
            format!(" ({} could not be removed)", report.failed)
        } else {
            String::new()
        }
    );
    Ok(node)
}

/// The TOML text `text` (as `toml` writes it) with `controller.kind` set to `kind`.
fn with_controller_kind(text: &str, kind: &str) -> String {
    let mut out = String::with_capacity(text.len() + 32);
    let mut in_controller = false;
    let mut done = false;
    for line in text.lines() {
        let header = line.trim_start().starts_with('[');
        if header && in_controller && !done {
            out.push_str(&format!("kind = \"{kind}\"\n"));
            done = true;
        }
        if header {
            in_controller = line.trim() == "[controller]";
        }
        if in_controller && !done && line.trim_start().starts_with("kind ") {
            out.push_str(&format!("kind = \"{kind}\"\n"));
            done = true;
            continue;
        }
        out.push_str(line);
        out.push('\n');
    }
    if !done {
        if !in_controller {
            out.push_str("\n[controller]\n");
        }
        out.push_str(&format!("kind = \"{kind}\"\n"));
    }
    out
}

fn write_outputs(
    args: &DemoOptions,
    kind: ControllerKind,
    scene: &Ur5Scene,
    records: &[Ur5Record],
    samples: &[(f64, Errors)],
    out: &mut dyn Write,
) -> Result<(), DemoError> {
    let csv = args.plot.with_extension("csv");
    let mut w = std::io::BufWriter::new(std::fs::File::create(&csv)?);
    writeln!(
        w,
        "t_s,e_lin_px,e_w_rad,pos_err_mm,ang_err_deg,theta_rel_dev,m_hat_1_kg"
    )?;
    for ((t, e), r) in samples.iter().zip(records) {
        writeln!(
            w,
            "{t:.4},{:.4},{:.6},{:.3},{:.4},{:.6e},{:.6}",
            e.px, e.rad, e.mm, e.deg, r.theta_dev, r.masses[0]
        )?;
    }
    w.flush()?;
    let nominal = Chain::ur5();
    let theta = nominal.theta_friction();
    let duration = records.last().map_or(0.0, |r| r.t);
    let run = Ur5Run {
        task: Task::Regulate(GoalOffset::default()),
        config: Ur5Config::new(kind, duration),
        scene: *scene,
        records: records.to_vec(),
        metrics: Ur5Metrics::default(),
        theta0: theta,
        theta_final: theta,
        theta_true: theta,
    };
    match vcc_sim::ur5_plot::plot_ur5(
        &args.plot,
        &run,
        &format!(
            "vcc demo: UR5 regulation over iceoryx2 (sim-robot + sim-camera + vcc-rt), \
             controller {}",
            kind.name()
        ),
        if kind == ControllerKind::Smc || kind == ControllerKind::SmcVelocity {
            "errors from the true marker pose published by vcc sim-robot; the parameter \
             estimate as vcc-rt publishes it in ControllerStatus"
        } else {
            "measured from the true marker pose published by vcc sim-robot (this controller \
             estimates no parameters: the estimate panel stays at the nominal values)"
        },
    ) {
        Ok(()) => writeln!(
            out,
            "plot: {} (samples: {})",
            args.plot.display(),
            csv.display()
        )?,
        Err(e) => writeln!(out, "plot: not written ({e}); samples: {}", csv.display())?,
    }
    Ok(())
}
