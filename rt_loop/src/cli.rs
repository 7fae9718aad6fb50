//! The process entry of the real-time loop: the `vcc-rt` binary and `vcc rt` run [`main`].
//!
//! ```text
//! vcc-rt --config FILE [--check] [--domain NAME] [--duration S] [--summary FILE.json]
//! ```
//!
//! Loads and validates the configuration ([`crate::config`]), resolves the rig (a built-in
//! name, a rig file or a calibration, relative to the configuration file; [`vcc_rig`]), the
//! robot base and the goal ([`crate::setup::resolve`], the same as the simulators' `--config`),
//! checks the rig over its workspace and at the goal ([`vcc_rig::tune::check_rig`], the report
//! `vcc rig check` prints), builds the controller and runs [`crate::app::run`].
//! `--check` stops after validation and prints the rig report and what would run.
//!
//! The goal is refused (exit code 64, before anything runs) when `J_X` is invalid at the goal
//! marker pose (docs/method.md §2.4) or its condition number exceeds `safety.cond_enter`: the
//! supervisor would hold there, so the loop could never settle. The message names the cause and
//! the remedy (`vcc rig tune`, `virtual_camera = "auto"` in the rig file, another goal).
//!
//! Exit codes: 0 clean stop (or a valid `--check`), 2 bad arguments, 64 configuration error
//! (the message names the field and its allowed range, or the goal's conditioning), 70 real-time
//! set-up required (`loop.realtime = "require"`) but refused, 71 a fault was latched during the
//! run, 73 the robot is held by another controller (its command lease names another session for
//! `ipc.lease_wait_ms`), 1 other failures (IPC set-up: also a service created by another process
//! with other QoS settings, or a broken or foreign iceoryx2 file, each named in the message).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Parser;
use vcc_core::Vec3;
use vcc_core::marker::SquareMarker;
use vcc_core::robot::ur5::tuned_smc;
use vcc_core::so3::log;
use vcc_ipc::validate::TargetRules;
use vcc_rig::tune::{CheckReport, Recommendation, WorkspaceSource, check_rig, workspace_of};

use crate::app::{self, exit};
use crate::config::{Config, ConfigError};
use crate::controller;
use crate::cycle::Cycle;
use crate::setup::{self, Setup};
use crate::target::TargetIntake;

/// The real-time visual-servo loop.
#[derive(Debug, Clone, Parser)]
#[command(name = "vcc-rt", version, about = "The real-time visual-servo loop", long_about = None)]
pub struct Args {
    /// The configuration file (TOML; see configs/rt-demo.toml).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Validate the configuration, print the rig check (J_X over the rig's workspace and at the
    /// goal, recommendation) and exit: 0 if valid, 64 if not (also when J_X is invalid at the
    /// goal or cond(J_X) there exceeds safety.cond_enter).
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
    /// Time every phase of the cycle and print the breakdown in the summary (`loop.profile`).
    #[arg(long)]
    pub profile: bool,
    /// Override `loop.spin_us` (wake this many us early and spin to the deadline).
    #[arg(long, value_name = "US")]
    pub spin_us: Option<u32>,
    /// Override `loop.baseline_cycles` (after the run, this many cycles of the same loop doing
    /// no work, reported beside the real compute time).
    #[arg(long, value_name = "N")]
    pub baseline: Option<u32>,
    /// Log debug messages too.
    #[arg(long)]
    pub verbose: bool,
}

fn config_error(msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("vcc-rt: configuration error: {msg}");
    ExitCode::from(exit::CONFIG)
}

/// The rig check at start-up, for either arm: printed with `--check`, else logged as warnings
/// when it does not recommend the VCC laws; `Err` (exit 64) when the goal's conditioning is
/// refused (`safety.cond_enter`).
fn act_on_report(report: &CheckReport, check: bool) -> Result<(), ExitCode> {
    if check {
        print!("{report}");
    } else if report.recommendation != Recommendation::Vcc {
        for line in report.to_string().lines() {
            log::warn!("rig check: {line}");
        }
    }
    match report.goal_refusal("safety.cond_enter") {
        Some(refusal) => Err(config_error(refusal)),
        None => Ok(()),
    }
}

struct Built {
    cycle: Cycle,
    setup: Setup,
}

/// The rig, the robot and the goal of a configuration, resolved ([`setup::resolve`]).
fn prepare(cfg: &Config, config_path: &Path) -> Result<Setup, ConfigError> {
    setup::resolve(cfg, setup::config_dir(config_path))
}

/// The rig check of a resolved configuration over `workspace` (default: the rig's own box); a
/// rig that does not pass is tuned to tell whether a tuned virtual camera would.
fn report_of(
    p: &Setup,
    cfg: &Config,
    workspace: Option<vcc_core::rigs::WorkspaceBox>,
) -> Result<CheckReport, String> {
    rig_report(&p.rig, &p.rig_spec, &p.goal, cfg, workspace)
}

/// [`report_of`] from its parts (the rig, its spec and the goal pose), for either joint count.
fn rig_report(
    rig: &vcc_rig::RigDocument,
    rig_spec: &str,
    goal: &vcc_core::pose::Pose,
    cfg: &Config,
    workspace: Option<vcc_core::rigs::WorkspaceBox>,
) -> Result<CheckReport, String> {
    let (b, src) = match workspace {
        Some(b) => (b, WorkspaceSource::Given),
        None => workspace_of(rig),
    };
    let rig_source = if vcc_core::rigs::builtin(rig_spec).is_some() {
        "built-in".to_owned()
    } else {
        rig_spec.to_owned()
    };
    check_rig(
        rig,
        &rig_source,
        &b,
        src,
        Some(goal),
        cfg.safety.cond_enter,
        true,
    )
    .map_err(|e| format!("rig: {e}"))
}

/// The rig check of a vcc-rt configuration file (what `vcc-rt --check` prints and `vcc rig
/// check --config` shows): `J_X` over the rig's workspace (or `workspace`, m, frame 0), the
/// configured goal, against `safety.cond_enter`, with a tuned alternative when the rig does not
/// pass. Errors: the configuration error, as text.
pub fn check_report(
    config: &Path,
    workspace: Option<vcc_core::rigs::WorkspaceBox>,
) -> Result<CheckReport, String> {
    let cfg = Config::load(config).map_err(|e| e.to_string())?;
    cfg.validate().map_err(|e| e.to_string())?;
    let p = prepare(&cfg, config).map_err(|e| e.to_string())?;
    report_of(&p, &cfg, workspace)
}

fn build(cfg: &Config, setup: Setup) -> Result<Built, ConfigError> {
    let rig = &setup.rig.setup;
    let mut smc = tuned_smc(setup.chain.chain());
    smc.armature = setup.arm.armature;
    let ctrl = controller::build(cfg, setup.chain, smc, &setup.goal_view).map_err(|e| {
        ConfigError::Setup {
            field: "controller",
            error: format!("{e:?}"),
        }
    })?;
    let cycle = Cycle::new(
        cfg,
        ctrl,
        &setup.goal_view,
        cfg.feature_rules(&rig.rig),
        cfg.joint_state_rules(),
        TargetIntake::new(
            TargetRules::for_rig(&rig.rig),
            rig.world,
            SquareMarker::default(),
        ),
    );
    Ok(Built { cycle, setup })
}

/// The 6-joint cycle of a resolved configuration as `vcc-rt` builds it (the controller of
/// `controller.kind` on the set-up's visual chain, the configuration's validation rules and
/// target intake), for [`crate::app::run`]. Errors: the controller cannot be built
/// ([`ConfigError::Setup`] naming `controller`).
pub fn six_joint_cycle(cfg: &Config, setup: Setup) -> Result<Cycle, ConfigError> {
    build(cfg, setup).map(|b| b.cycle)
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
    if args.profile {
        cfg.loop_.profile = true;
    }
    if let Some(s) = args.spin_us {
        cfg.loop_.spin_us = s;
    }
    if let Some(n) = args.baseline {
        cfg.loop_.baseline_cycles = n;
    }
    if let Err(e) = cfg.validate() {
        return config_error(e);
    }
    match crate::redundant::joint_count(&cfg, setup::config_dir(&args.config)) {
        Ok(7) => return run_seven(&cfg, &args),
        Ok(_) => {}
        Err(e) => return config_error(e),
    }
    let prepared = match prepare(&cfg, &args.config) {
        Ok(p) => p,
        Err(e) => return config_error(e),
    };
    let report = match report_of(&prepared, &cfg, None) {
        Ok(r) => r,
        Err(e) => return config_error(e),
    };
    if let Err(code) = act_on_report(&report, args.check) {
        return code;
    }
    let built = match build(&cfg, prepared) {
        Ok(b) => b,
        Err(e) => return config_error(e),
    };
    let s = &built.setup;
    for w in s.warnings(&cfg) {
        log::warn!("{w}");
    }
    if args.check {
        let v3 = |v: &Vec3| format!("{:.4},{:.4},{:.4}", v.x, v.y, v.z);
        let rotvec_deg = log(&s.goal.r)
            .map(|w| v3(&w.map(f64::to_degrees)))
            .unwrap_or_else(|e| format!("({e:?})"));
        println!(
            "vcc-rt: configuration OK: {} Hz, controller {}, realtime {:?}, rig `{}`, domain `{}`, \
             base at {:?} m, goal at {:?} m\n\
             {}\n\
             goal as `vcc target` takes it (frame 0): --position={} --rotvec-deg={}",
            cfg.loop_.rate_hz,
            cfg.controller.kind.name(),
            cfg.loop_.realtime,
            s.rig.name,
            cfg.ipc.domain,
            s.base.t.as_slice(),
            s.goal.t.as_slice(),
            s.base_summary(),
            v3(&s.goal.t),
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
            rad(&l.position_min.six()),
            rad(&l.position_max.six()),
            s.overspeed_factor,
            s.joint_jump_margin,
            s.over_acceleration_factor,
            s.over_torque_factor,
        );
        return ExitCode::SUCCESS;
    }
    log::info!("rig `{}`: {}", s.rig.name, s.base_summary());
    print_outcome(app::run(&cfg, built.cycle), &args)
}

/// [`run`] for a 7-joint arm ([`crate::redundant`]): the redundant kinematic law's loop.
fn run_seven(cfg: &Config, args: &Args) -> ExitCode {
    use crate::redundant::{RedundantCycle, resolve_redundant};
    if cfg.controller.kind != vcc_core::control::ControllerKind::Kinematic {
        return config_error(ConfigError::Setup {
            field: "controller.kind",
            error: format!(
                "\"{}\": a 7-joint arm runs the redundant kinematic law only; use \"kinematic\"",
                cfg.controller.kind.name()
            ),
        });
    }
    let s = match resolve_redundant(cfg, setup::config_dir(&args.config)) {
        Ok(s) => s,
        Err(e) => return config_error(e),
    };
    // the rig check and the goal's conditioning, as for 6 joints
    let report = match rig_report(&s.rig, &s.rig_spec, &s.goal, cfg, None) {
        Ok(r) => r,
        Err(e) => return config_error(e),
    };
    if let Err(code) = act_on_report(&report, args.check) {
        return code;
    }
    let cycle = match RedundantCycle::new(cfg, &s) {
        Ok(c) => c,
        Err(e) => {
            return config_error(ConfigError::Setup {
                field: "controller",
                error: format!("the redundant law: {e:?}"),
            });
        }
    };
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.4}"))
            .collect::<Vec<_>>()
            .join(",")
    };
    let l = &s.limits;
    let text = format!(
        "vcc-rt: configuration OK: {} Hz, 7-joint arm `{}` ({}), the redundant kinematic law \
         (minimum norm + joint centring, saturation in the null space, K_p = controller.k_p), \
         rig `{}`, domain `{}`\n{}\ngoal at {:?} m\n\
         joint limits (the model's, tightened by [limits]): position [{}] .. [{}] rad, speed [{}] \
         rad/s, effort [{}] N m",
        cfg.loop_.rate_hz,
        s.arm.name,
        s.arm_spec,
        s.rig.name,
        cfg.ipc.domain,
        s.base_summary(),
        s.goal.t.as_slice(),
        list(&l.q_min),
        list(&l.q_max),
        list(&l.speed),
        list(&l.effort),
    );
    if args.check {
        println!("{text}");
        return ExitCode::SUCCESS;
    }
    for line in text.lines() {
        log::info!("{line}");
    }
    print_outcome(app::run(cfg, cycle), args)
}

/// Prints the summary of a run (and writes it as JSON with `--summary`): the exit code.
fn print_outcome(r: Result<app::Summary, app::AppError>, args: &Args) -> ExitCode {
    match r {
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
