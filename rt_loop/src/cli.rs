//! The process entry of the real-time loop: the `vcc-rt` binary and `vcc rt` run [`main`].
//!
//! ```text
//! vcc-rt --config FILE [--check] [--domain NAME] [--duration S] [--summary FILE.json]
//! ```
//!
//! Loads and validates the configuration ([`crate::config`]), resolves the rig (a built-in
//! name, a rig file or a calibration, relative to the configuration file; [`vcc_rig`]) and the
//! robot base (`auto`: [`vcc_core::robot::placement`], the same placement the simulators use),
//! builds the controller and runs [`crate::app::run`].
//! `--check` stops after validation and prints what would run.
//!
//! Exit codes: 0 clean stop (or a valid `--check`), 2 bad arguments, 64 configuration error
//! (the message names the field and its allowed range), 70 real-time set-up required
//! (`loop.realtime = "require"`) but refused, 71 a fault was latched during the run, 1 other
//! failures (IPC set-up).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Parser;
use vcc_core::Vec3;
use vcc_core::control::{ChainOptions, MarkerMount, VisualChain};
use vcc_core::marker::SquareMarker;
use vcc_core::pose::Pose;
use vcc_core::robot::Chain;
use vcc_core::robot::placement::{facing_pose, placement, workspace_centre};
use vcc_core::robot::ur5::tuned_smc;
use vcc_core::so3::{exp, log};
use vcc_core::vcc::VccModel;
use vcc_ipc::validate::TargetRules;
use vcc_rig::resolve_rig_document;

use crate::app::{self, exit};
use crate::config::{BaseMode, Config};
use crate::controller;
use crate::cycle::Cycle;
use crate::target::TargetIntake;

/// The real-time visual-servo loop.
#[derive(Debug, Clone, Parser)]
#[command(name = "vcc-rt", version, about = "The real-time visual-servo loop", long_about = None)]
pub struct Args {
    /// The configuration file (TOML; see configs/rt-demo.toml).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Validate the configuration and exit (0 if valid, 64 if not).
    #[arg(long)]
    pub check: bool,
    /// Override `ipc.domain`.
    #[arg(long, value_name = "NAME")]
    pub domain: Option<String>,
    /// Override `loop.duration_s` (0 = until SIGINT/SIGTERM).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Write the end-of-run summary as JSON.
    #[arg(long, value_name = "FILE")]
    pub summary: Option<PathBuf>,
    /// Log debug messages too.
    #[arg(long)]
    pub verbose: bool,
}

fn config_error(msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("vcc-rt: configuration error: {msg}");
    ExitCode::from(exit::CONFIG)
}

/// Resolves the rig relative to the configuration file's directory (for `ros:LEFT,RIGHT`, each
/// of the two files).
fn rig_path(config: &Path, rig: &str) -> String {
    if let Some((left, right)) = rig.strip_prefix("ros:").and_then(|p| p.split_once(',')) {
        return format!(
            "ros:{},{}",
            rig_path(config, left.trim()),
            rig_path(config, right.trim())
        );
    }
    if vcc_core::rigs::builtin(rig).is_some() || Path::new(rig).is_absolute() {
        return rig.to_owned();
    }
    let candidate = config.parent().unwrap_or(Path::new(".")).join(rig);
    if candidate.exists() {
        candidate.display().to_string()
    } else {
        rig.to_owned()
    }
}

struct Built {
    cycle: Cycle,
    rig_name: String,
    base: Pose,
    goal: Pose,
}

fn build(cfg: &Config, config_path: &Path) -> Result<Built, String> {
    let doc = resolve_rig_document(&rig_path(config_path, &cfg.rig.0))
        .map_err(|e| format!("rig: {e}"))?;
    let setup = doc.setup;
    let mount = MarkerMount::default();
    let base = match cfg.robot.base {
        BaseMode::Auto => {
            let centre = workspace_centre(&doc.name, &setup);
            facing_pose(&setup, &centre)
                .and_then(|start| placement(&start, &mount))
                .map_err(|e| {
                    format!(
                        "robot.base: no automatic placement for rig `{}`: {e:?}",
                        doc.name
                    )
                })?
        }
        BaseMode::Explicit => {
            let rv = Vec3::from(cfg.robot.base_rotvec_deg).map(f64::to_radians);
            Pose::new(exp(&rv), Vec3::from(cfg.robot.base_position))
                .map_err(|e| format!("robot.base_position: {e:?}"))?
        }
    };
    let model = VccModel::from_setup(&setup).map_err(|e| format!("rig: {e:?}"))?;
    let chain = VisualChain::new(model, Chain::ur5(), base, mount, ChainOptions::default())
        .map_err(|e| format!("robot: {e:?}"))?;
    let goal =
        controller::goal(cfg, &chain).map_err(|e| format!("goal: not reachable in view: {e:?}"))?;
    let ctrl = controller::build(cfg, chain, tuned_smc(chain.chain()), &goal).map_err(|e| {
        if goal.reference.is_none() {
            format!(
                "goal: not valid for the VCC model on rig `{}` ({e:?}): controller.kind = \"{}\" \
                 needs it; use controller.kind = \"classical\" or another virtual camera",
                doc.name,
                cfg.controller.kind.name()
            )
        } else {
            format!("controller: {e:?}")
        }
    })?;
    let cycle = Cycle::new(
        cfg,
        ctrl,
        &goal,
        cfg.feature_rules(&setup.rig),
        cfg.joint_state_rules(),
        TargetIntake::new(
            TargetRules::for_rig(&setup.rig),
            setup.world,
            SquareMarker::default(),
        ),
    );
    Ok(Built {
        cycle,
        rig_name: doc.name,
        base,
        goal: goal.pose,
    })
}

/// Runs the process with the command line of this executable (the `vcc-rt` binary).
pub fn main() -> ExitCode {
    run(Args::parse())
}

/// Runs the process with parsed arguments (`vcc rt` calls this). Returns the documented exit
/// code.
pub fn run(args: Args) -> ExitCode {
    app::init_logging(if args.verbose {
        app::LevelFilter::Debug
    } else {
        app::LevelFilter::Info
    });
    let mut cfg = match Config::load(&args.config) {
        Ok(c) => c,
        Err(e) => return config_error(e),
    };
    if let Some(d) = &args.domain {
        cfg.ipc.domain.clone_from(d);
    }
    if let Some(d) = args.duration {
        cfg.loop_.duration_s = d;
    }
    if let Err(e) = cfg.validate() {
        return config_error(e);
    }
    let built = match build(&cfg, &args.config) {
        Ok(b) => b,
        Err(e) => return config_error(e),
    };
    if args.check {
        let v3 = |v: &Vec3| format!("{:.4},{:.4},{:.4}", v.x, v.y, v.z);
        let rotvec_deg = log(&built.goal.r)
            .map(|w| v3(&w.map(f64::to_degrees)))
            .unwrap_or_else(|e| format!("({e:?})"));
        println!(
            "vcc-rt: configuration OK: {} Hz, controller {}, realtime {:?}, rig `{}`, domain `{}`, \
             base at {:?} m, goal at {:?} m\n\
             goal as `vcc target` takes it (frame 0): --position={} --rotvec-deg={}",
            cfg.loop_.rate_hz,
            cfg.controller.kind.name(),
            cfg.loop_.realtime,
            built.rig_name,
            cfg.ipc.domain,
            built.base.t.as_slice(),
            built.goal.t.as_slice(),
            v3(&built.goal.t),
            rotvec_deg,
        );
        let s = &cfg.safety;
        let l = &cfg.limits;
        let rad = |v: &[f64; 6]| {
            v.iter()
                .map(|x| format!("{x:.4}"))
                .collect::<Vec<_>>()
                .join(",")
        };
        println!(
            "input checks: frames stereo-consistent with the rig (safety.epipolar_px {} px, \
             safety.stereo_max_depth_m {} m); joint positions in [{}] .. [{}] rad \
             (limits.position_min, limits.position_max); faults: joint jump beyond {} x \
             limits.velocity x dt + {} rad (safety.joint_jump_margin), acceleration beyond {} x \
             limits.acceleration, torque beyond {} x limits.torque",
            s.epipolar_px,
            s.stereo_max_depth_m,
            rad(&l.position_min),
            rad(&l.position_max),
            s.overspeed_factor,
            s.joint_jump_margin,
            s.over_acceleration_factor,
            s.over_torque_factor,
        );
        return ExitCode::SUCCESS;
    }
    match app::run(&cfg, built.cycle) {
        Ok(summary) => {
            print!("{}", summary.text());
            if let Some(p) = &args.summary {
                let json = serde_json::to_string_pretty(&summary).unwrap_or_default();
                if let Err(e) = std::fs::write(p, json) {
                    eprintln!("vcc-rt: writing {}: {e}", p.display());
                }
            }
            ExitCode::from(summary.exit_code())
        }
        Err(e) => {
            eprintln!("vcc-rt: {e}");
            ExitCode::from(e.code())
        }
    }
}
