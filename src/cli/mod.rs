//! The `vcc` command line: argument definitions (clap derive), dispatch and exit codes.
//!
//! One module per subcommand. Later subcommands (scenario, montecarlo, map, demo, ...) are added
//! as new [`Command`] variants with their own module; only working commands are listed.

pub mod bench;
pub mod demo;
pub mod ipc_common;
pub mod jacobian;
pub mod listen;
pub mod map;
pub mod monitor;
pub mod montecarlo;
pub mod record;
pub mod replay;
pub mod rig;
pub mod scenario;
pub mod sim_camera;
pub mod sim_robot;
pub mod target;
pub mod ur5;

use std::io::Write;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use vcc_rig::{RigDocument, resolve_rig_document};

const ABOUT: &str = "Stereo visual servoing with the Virtual Composite Camera (VCC) model";

const LONG_ABOUT: &str = "\
Stereo visual servoing with the Virtual Composite Camera (VCC) model.

Units: m for positions, px for pixels and intrinsics, px/m for the linear Jacobian J_X; degrees \
appear only in configuration files (keys ending in _deg), in options ending in -deg and in reports.

Frames: frame 0 is the rig reference (the paper's 0_w); everything is in frame 0 unless a \
subcommand says otherwise. W is the task frame of the rig: p_0 = R_0W p_W + t_0W. Cameras have \
x right, y down, z forward, and p_c = R_c0 (p - c_c).

Rigs: the built-in rigs of docs/method.md §9 are `o` (the default, the paper's), `a` and `tripod`; \
--rig also takes a rig file (TOML, see configs/*.toml), an OpenCV calibration (FILE.yml, \
FILE.yaml, FILE.xml, or opencv:INTRINSICS,EXTRINSICS) or two ROS camera_info files \
(ros:LEFT.yaml,RIGHT.yaml), in metres; a calibration saved in mm is imported through a rig file \
with units = \"mm\". The --help of a subcommand with --rig lists the forms.

Exit codes: 0 success (an invalid point is a result, not a failure), 2 bad arguments or rig \
file, 1 other failures; `vcc rt` has those of vcc-rt (64 configuration error, including a goal \
where J_X is invalid or cond(J_X) exceeds safety.cond_enter).";

/// The `vcc` command line.
#[derive(Debug, Parser)]
#[command(name = "vcc", version, about = ABOUT, long_about = LONG_ABOUT)]
pub struct Cli {
    /// The subcommand to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Controller step timing: worst-case percentiles, 1 kHz jitter, instruction counting.
    #[command(long_about = bench::LONG_ABOUT, subcommand)]
    Bench(bench::BenchCommand),
    /// X_s, the linear Jacobian J_X and its determinant, conditioning and validity at one point.
    #[command(long_about = jacobian::LONG_ABOUT)]
    Jacobian(jacobian::JacobianArgs),
    /// Validity and conditioning map of J_X over a plane slice of frame 0 (PNG, CSV, summary).
    #[command(long_about = map::LONG_ABOUT)]
    Map(map::MapArgs),
    /// The Monte Carlo study of docs/method.md §9: outcome rates per method and condition.
    #[command(long_about = montecarlo::LONG_ABOUT)]
    Montecarlo(montecarlo::MonteCarloArgs),
    /// Choose the virtual camera for a rig (tune) and check a rig over its workspace (check).
    #[command(long_about = rig::LONG_ABOUT, subcommand)]
    Rig(rig::RigCommand),
    /// Closed-loop runs of the servo laws on the built-in simulator (the paper scenario).
    #[command(long_about = scenario::LONG_ABOUT, subcommand)]
    Scenario(scenario::ScenarioCommand),
    /// The simulated UR5 as a process: JointCommand in, JointState and true MarkerPose out.
    #[command(long_about = sim_robot::LONG_ABOUT)]
    SimRobot(sim_robot::SimRobotArgs),
    /// The simulated stereo camera as a process: StereoFeatures of the marker at 30 Hz.
    #[command(long_about = sim_camera::LONG_ABOUT)]
    SimCamera(sim_camera::SimCameraArgs),
    /// Publishes recorded stereo-feature and joint-state streams at their recorded times.
    #[command(long_about = replay::LONG_ABOUT)]
    Replay(replay::ReplayArgs),
    /// Records every service of a domain into an MCAP file (Foxglove, PlotJuggler).
    #[command(long_about = record::LONG_ABOUT)]
    Record(record::RecordArgs),
    /// Subscribes to the vcc services, validates and prints what it gets (latency, recording).
    #[command(long_about = listen::LONG_ABOUT)]
    Listen(listen::ListenArgs),
    /// Live terminal view of a running domain: state, error, command, inputs, latency.
    #[command(long_about = monitor::LONG_ABOUT)]
    Monitor(monitor::MonitorArgs),
    /// The main demo: sim-robot, sim-camera and vcc-rt as three processes, UR5 regulation.
    #[command(long_about = demo::LONG_ABOUT)]
    Demo(demo::DemoArgs),
    /// The real-time control loop (the `vcc-rt` process, run by this executable).
    #[command(long_about = RT_ABOUT)]
    Rt(vcc_rt::cli::Args),
    /// Sets a running controller's servo target: a goal pose, or a snapshot of the camera view.
    #[command(long_about = target::LONG_ABOUT)]
    Target(target::TargetArgs),
}

/// Long help of `vcc rt`.
const RT_ABOUT: &str = "\
The real-time visual-servo loop: the same process as the `vcc-rt` binary (rt_loop/, which links \
no simulator and is what a deployment runs), here run by the `vcc` executable so that `cargo run \
-- rt` and `vcc demo` need nothing else built. Options and exit codes as `vcc-rt --help`: 0 clean \
stop or a valid --check, 2 bad arguments, 64 configuration error (a field out of range, the rig, \
or a goal where J_X is invalid or cond(J_X) exceeds safety.cond_enter: run `vcc rig tune`), 70 \
real-time set-up required but refused, 71 a fault was latched, 1 IPC set-up failed. --check also \
prints the rig check of `vcc rig check --config`.";

/// The `--rig` option shared by the subcommands that work on a rig.
#[derive(Debug, Clone, Args)]
pub struct RigArg {
    /// Rig: a built-in (`o`, `a`, `tripod`), a rig file (TOML), an OpenCV calibration (.yml,
    /// .yaml, .xml; `opencv:INTRINSICS,EXTRINSICS`) or `ros:LEFT.yaml,RIGHT.yaml`; in metres
    /// (mm: `units = "mm"` in a rig file; --help lists the forms)
    // The long help (--help) is the list of the forms, `vcc_rig::FORMS`.
    #[arg(
        long,
        value_name = "o|a|tripod|FILE|opencv:I,E|ros:L,R",
        default_value = "o",
        long_help = vcc_rig::FORMS
    )]
    pub rig: String,
}

impl RigArg {
    /// Resolves the rig; a failure is a usage error (exit code 2).
    pub fn load(&self) -> Result<RigDocument, Failure> {
        resolve_rig_document(&self.rig).map_err(|e| Failure::usage(anyhow::anyhow!("--rig: {e}")))
    }

    /// Where the rig came from: `built-in` or the file path.
    pub fn source(&self) -> String {
        if vcc_core::rigs::builtin(&self.rig).is_some() {
            "built-in".to_owned()
        } else {
            self.rig.clone()
        }
    }
}

/// The rig and the robot placement of the simulators: `--rig` alone (the vcc-rt defaults for
/// everything else: the automatic base for the default goal), or `--config`, a vcc-rt
/// configuration file whose rig, `[robot]` and `[goal]` are used exactly as vcc-rt uses them
/// ([`vcc_rt::setup::resolve`]), so that the simulators and vcc-rt place the robot identically.
/// The two conflict.
#[derive(Debug, Clone, Args)]
pub struct SetupArg {
    #[command(flatten)]
    rig: RigArg,
    /// vcc-rt configuration file (TOML, see configs/rt-demo.toml): its `rig`, `[robot]` (base
    /// `auto` or `explicit`) and `[goal]`, as vcc-rt reads them. Conflicts with --rig.
    #[arg(long, value_name = "FILE", conflicts_with = "rig")]
    config: Option<std::path::PathBuf>,
    /// The arm model (URDF, or a DH table in TOML; see robots/): overrides the configuration's
    /// `robot.model` (default the built-in UR5).
    #[arg(long, value_name = "FILE")]
    robot: Option<std::path::PathBuf>,
}

impl SetupArg {
    /// The configuration (with `--robot` applied), the directory its relative paths are relative
    /// to, and the option it came from.
    fn config_of(
        &self,
    ) -> Result<(vcc_rt::config::Config, std::path::PathBuf, &'static str), Failure> {
        let (mut cfg, dir, what) = match &self.config {
            Some(p) => (
                vcc_rt::config::Config::load(p)
                    .map_err(|e| Failure::usage(anyhow::anyhow!("--config: {e}")))?,
                vcc_rt::setup::config_dir(p).to_path_buf(),
                "--config",
            ),
            None => (
                vcc_rt::config::Config {
                    rig: vcc_rt::config::RigName(self.rig.rig.clone()),
                    ..Default::default()
                },
                std::path::PathBuf::from("."),
                "--rig",
            ),
        };
        if let Some(r) = &self.robot {
            cfg.robot.model = Some(absolute(r).display().to_string());
        }
        Ok((cfg, dir, what))
    }

    /// The configuration (`--config`, or the defaults with `rig = --rig`) and its resolved set-up
    /// for an arm of 6 or 7 joints ([`vcc_rt::redundant::resolve_any`]); a failure is a usage
    /// error (exit code 2) naming the option.
    pub fn resolve_any(
        &self,
    ) -> Result<(vcc_rt::config::Config, vcc_rt::redundant::AnySetup), Failure> {
        let (cfg, dir, what) = self.config_of()?;
        let setup = vcc_rt::redundant::resolve_any(&cfg, &dir)
            .map_err(|e| Failure::usage(anyhow::anyhow!("{what}: {e}")))?;
        Ok((cfg, setup))
    }
}

/// `p` made absolute against the working directory (unchanged if that fails).
pub fn absolute(p: &std::path::Path) -> std::path::PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf())
}

/// A failed command: the error to print and the process exit code.
#[derive(Debug)]
pub struct Failure {
    code: u8,
    error: anyhow::Error,
}

impl Failure {
    /// Exit code of bad arguments and unreadable or invalid input files (as clap's own).
    pub const USAGE: u8 = 2;
    /// Exit code of other failures.
    pub const OTHER: u8 = 1;

    /// A usage error (bad argument, unreadable or invalid rig file): exit code 2.
    pub fn usage(error: anyhow::Error) -> Self {
        Self {
            code: Self::USAGE,
            error,
        }
    }

    /// Any other failure: exit code 1.
    pub fn other(error: anyhow::Error) -> Self {
        Self {
            code: Self::OTHER,
            error,
        }
    }

    /// Prints the error to standard error and returns the exit code. A closed standard output
    /// (`vcc ... | head`) ends the program quietly with code 0.
    pub fn report(self) -> ExitCode {
        if let Some(io) = self.error.downcast_ref::<std::io::Error>()
            && io.kind() == std::io::ErrorKind::BrokenPipe
        {
            return ExitCode::SUCCESS;
        }
        eprintln!("error: {:#}", self.error);
        ExitCode::from(self.code)
    }
}

impl From<std::io::Error> for Failure {
    fn from(e: std::io::Error) -> Self {
        Self::other(e.into())
    }
}

/// Tells the user when no font was found for the plots just written (they are drawn without text).
pub fn note_missing_font(out: &mut dyn Write) -> std::io::Result<()> {
    if vcc_sim::plot::font_path().is_none() {
        writeln!(
            out,
            "note: no font found (set {} to a .ttf file): the plots have no text",
            vcc_sim::plot::FONT_ENV
        )?;
    }
    Ok(())
}

/// Runs a parsed command line, writing its output to `out`.
pub fn run(cli: Cli, out: &mut dyn Write) -> Result<(), Failure> {
    match cli.command {
        Command::Bench(cmd) => bench::run_command(&cmd, out),
        Command::Jacobian(args) => jacobian::run(&args, out),
        Command::Map(args) => map::run(&args, out),
        Command::Scenario(cmd) => scenario::run_command(&cmd, out),
        Command::Montecarlo(args) => montecarlo::run(&args, out),
        Command::Rig(cmd) => rig::run_command(&cmd, out),
        Command::SimRobot(args) => sim_robot::run(&args, out),
        Command::SimCamera(args) => sim_camera::run(&args, out),
        Command::Replay(args) => replay::run(&args, out),
        Command::Record(args) => record::run(&args, out),
        Command::Listen(args) => listen::run(&args, out),
        Command::Monitor(args) => monitor::run(&args, out),
        Command::Demo(args) => demo::run(&args, out),
        Command::Target(args) => target::run(&args, out),
        Command::Rt(_) => Err(Failure::other(anyhow::anyhow!(
            "`vcc rt` is run by main() with its own exit codes"
        ))),
    }
}
