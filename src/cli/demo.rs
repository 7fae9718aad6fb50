//! `vcc demo`: the UR5 regulation scenario as three processes over iceoryx2: `vcc sim-robot`
//! (the plant), `vcc sim-camera` (30 Hz features) and `vcc-rt` (the real-time loop), with the
//! demo itself watching the true marker pose until the visual error has converged.
//!
//! This module is the command line only: the options and their conversion to
//! [`vcc_servo::demo::DemoOptions`]; the orchestration is [`vcc_servo::demo::run`].

use std::io::Write;
use std::path::PathBuf;

use clap::Args;
use vcc_core::control::ControllerKind;
use vcc_servo::demo::{self, DemoError, DemoOptions, Perception, Plant};

use super::Failure;

/// Long help of `vcc demo`.
pub const LONG_ABOUT: &str = "\
The main demonstration: the UR5 regulation scenario (docs/method.md §9, `vcc scenario ur5-regulate`) \
as three processes talking over iceoryx2 shared memory.

Starts `vcc sim-robot` (the simulated UR5 at 1 kHz), `vcc sim-camera` (30 Hz stereo features \
with noise, latency and drops) and the real-time control loop (`vcc rt`, the code of the `vcc-rt` \
binary, run by this executable; --rt-exe runs a separate vcc-rt binary instead) with the configuration --config (default: configs/rt-demo.toml, built in), in a \
domain of their own.

One configuration for all three: the demo resolves the rig (--rig, if given, replaces the \
configuration's `rig`; relative to the working directory), the robot base (`robot.base = \
\"auto\"`: the automatic placement for the rig and the goal; `\"explicit\"`: base_position and \
base_rotvec_deg, honoured as given) and the goal, writes the effective configuration (the rig \
as an absolute path, the base explicit) to its log directory and passes that one file as \
--config to vcc sim-robot, vcc sim-camera and vcc rt, so all three place the robot identically.

The demo subscribes to the true marker pose and computes the visual error \
(px, rad) and the Cartesian error (mm, deg) against the goal; once |e_lin| < 2 px and the \
orientation error < 1 deg have held for 1 s (converged), or after --timeout, it stops vcc-rt \
(SIGTERM: ramp down, hold, exit), then the simulators, and prints a summary: final errors, \
cycles, overruns, wake-up latency and compute time p50/p99/max, state transitions. It writes a \
plot (PNG) and the sampled errors (CSV).

--perception aruco runs four processes: vcc sim-camera --render publishes images and \
ipc_bridge/python/perception.py detects the ArUco marker in them. With --track the task is the \
paper's tracking one: vcc sim-camera also draws the target marker (ArUco id 1) moving along the \
path of `vcc scenario ur5-track`, started where its composite features are X_s(flange) - \
--target-offset; the perception process publishes a Target (its detected corners shifted in each \
image so that the offset is exact at the start) and vcc-rt follows it. The demo scores the \
tracking error |X_s - X_sd| (px) and the orientation error from the true corners after \
--track-settle s for --track-duration s, and prints their RMS. Every run with --perception \
aruco also prints the latency from capture to the first joint command that used the frame \
(p50/p99/max) and its split.

Works without real-time privileges: vcc-rt then warns and runs with normal scheduling, and the \
summary says so. Exit codes: 0 converged, 1 not converged or a process failed, 2 bad arguments \
or a configuration that cannot be set up (e.g. no automatic placement of the robot for the rig).";

/// Arguments of `vcc demo`.
#[derive(Debug, Clone, Args)]
pub struct DemoArgs {
    /// vcc-rt configuration (default: the built-in configs/rt-demo.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Rig, replacing the configuration's `rig`: a built-in (`o`, `a`, `tripod`) or a rig file
    /// (relative to the working directory), e.g. configs/parallel-tuned.toml.
    #[arg(long, value_name = "o|a|tripod|FILE")]
    rig: Option<String>,
    /// Arm model (URDF, or a DH table in TOML; e.g. robots/ur10e.urdf), replacing the
    /// configuration's `robot.model` (default the built-in UR5); all three processes use it.
    #[arg(long, value_name = "FILE")]
    robot: Option<PathBuf>,
    /// Domain of the three processes (default: `demo-<pid>`).
    #[arg(long, value_name = "NAME")]
    domain: Option<String>,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 60.0, value_name = "S")]
    timeout: f64,
    /// The plot (PNG); its CSV goes next to it.
    #[arg(long, default_value = "demo.png", value_name = "FILE")]
    plot: PathBuf,
    /// Do not write the plot and CSV.
    #[arg(long)]
    no_plot: bool,
    /// Camera frame-drop probability passed to vcc sim-camera.
    #[arg(long, default_value_t = 0.05, value_name = "P")]
    drop: f64,
    /// Run the loop with this `vcc-rt` binary (e.g. target/release/vcc-rt, built by
    /// `cargo build --release -p vcc-rt`) instead of `vcc rt` in this executable (the same code).
    #[arg(long, value_name = "FILE")]
    rt_exe: Option<PathBuf>,
    /// The controller, replacing the configuration's `controller.kind`: `kinematic` (the
    /// built-in configuration's), `classical`, `smc` (the adaptive second-order sliding-mode
    /// controller of docs/method.md §7, joint torques, its parameter estimate plotted) or
    /// `smc-velocity`.
    #[arg(long, value_name = "KIND", value_parser = parse_kind)]
    controller: Option<ControllerKind>,
    /// Where the features come from: `sim` (vcc sim-camera publishes projected corners, three
    /// processes) or `aruco` (vcc sim-camera --render publishes images, the ArUco perception
    /// process ipc_bridge/python/perception.py detects the marker in them: four processes).
    #[arg(long, value_enum, default_value_t = Perception::Sim)]
    perception: Perception,
    /// Python of the perception process and of the MuJoCo plant (default: $VCC_PYTHON, else the venv of
    /// ipc_bridge/python/setup_venv.sh in this checkout's target/iceoryx2-venv).
    #[arg(long, value_name = "FILE")]
    python: Option<PathBuf>,
    /// Score the detections against the true corners: the perception process writes its JSON
    /// statistics (detection error, latency split) to this file at exit (--perception aruco).
    #[arg(long, value_name = "FILE")]
    perception_score: Option<PathBuf>,
    /// The plant of vcc sim-robot: `builtin` (the project's RK4 plant) or `mujoco` (MuJoCo on
    /// the arm's URDF, ipc_bridge/python/mujoco_plant.py with --python).
    #[arg(long, value_enum, default_value_t = Plant::Builtin)]
    plant: Plant,
    /// Track the moving target marker (ArUco id 1, moved by vcc sim-camera along the path of
    /// `vcc scenario ur5-track`) with the visual offset --target-offset instead of regulating
    /// (--perception aruco): the perception process publishes the Target, vcc-rt follows it, the
    /// demo scores the tracking error from the true corners after --track-settle s for
    /// --track-duration s and reports its RMS. Exit 0 when the window completed.
    #[arg(long)]
    track: bool,
    /// The visual offset of --track on X_s(o) = (u_l, v_l, u_rv), px (the paper's).
    #[arg(long, value_name = "DU,DV,DW", allow_hyphen_values = true, default_value = "118,20,-100",
          value_parser = |s: &str| super::jacobian::parse_vec3(s, "px"))]
    target_offset: vcc_core::Vec3,
    /// --track: seconds from the first servoing to the target until the error is scored.
    #[arg(long, default_value_t = 5.0, value_name = "S")]
    track_settle: f64,
    /// --track: seconds of scored tracking.
    #[arg(long, default_value_t = 20.0, value_name = "S")]
    track_duration: f64,
}

impl DemoArgs {
    /// The library's options; `vcc_exe` runs the simulators (and `vcc rt`).
    pub fn options(&self, vcc_exe: PathBuf) -> DemoOptions {
        DemoOptions {
            config: self.config.clone(),
            rig: self.rig.clone(),
            controller: self.controller,
            robot: self.robot.clone(),
            domain: self.domain.clone(),
            timeout: self.timeout,
            plot: self.plot.clone(),
            no_plot: self.no_plot,
            drop: self.drop,
            rt_exe: self.rt_exe.clone(),
            vcc_exe,
            perception: self.perception,
            python: self.python.clone(),
            perception_score: self.perception_score.clone(),
            plant: self.plant,
            track: self.track,
            target_offset: self.target_offset,
            track_settle: self.track_settle,
            track_duration: self.track_duration,
        }
    }
}

/// A controller name of `--controller`.
fn parse_kind(s: &str) -> Result<ControllerKind, String> {
    ControllerKind::from_name(s).ok_or_else(|| {
        format!(
            "unknown `{s}` (expected {})",
            ControllerKind::ALL.map(ControllerKind::name).join(", ")
        )
    })
}

/// The exit code of a demo error: 2 for a bad option or configuration, 1 otherwise.
fn failure(e: DemoError) -> Failure {
    match e {
        DemoError::Usage(_) => Failure::usage(anyhow::Error::new(e)),
        DemoError::Io(io) => Failure::from(io),
        e => Failure::other(anyhow::Error::new(e)),
    }
}

/// Runs `vcc demo`: exit code 0 converged, 1 not converged or a process failed, 2 bad arguments.
pub fn run(args: &DemoArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let outcome = demo::run(&args.options(std::env::current_exe()?), out).map_err(failure)?;
    if args.track {
        return match (&outcome.failure, &outcome.tracking) {
            (None, Some(_)) => Ok(()),
            (Some(f), _) => Err(Failure::other(anyhow::anyhow!("tracking stopped: {f}"))),
            (None, None) => Err(Failure::other(anyhow::anyhow!("no tracking frame scored"))),
        };
    }
    if outcome.converged_at_s.is_some() {
        Ok(())
    } else {
        Err(Failure::other(anyhow::anyhow!("the demo did not converge")))
    }
}
