//! `vcc scenario ur5-regulate` and `vcc scenario ur5-track`: the simulated UR5 under the adaptive
//! sliding-mode controller or the kinematic law (docs/method.md §7, §8; issue 4).

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context as _;
use clap::{Args, ValueEnum};
use vcc_core::Vec3;
use vcc_core::control::SignMode;
use vcc_sim::stereo_sim::CameraConfig;
use vcc_sim::ur5::{ARMATURE, VelocityLoop};
use vcc_sim::ur5_scenario::{
    ControllerKind, GoalOffset, PAPER_OFFSET_PX, TargetPath, Task, Ur5Config, Ur5Run, Ur5Scene,
    run_ur5,
};

use super::{Failure, RigArg};

/// The controller selected by `--controller`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ControllerArg {
    /// Adaptive second-order sliding mode, torque output (docs/method.md §7).
    Smc,
    /// The same controller with velocity output qdot_r, through the inner velocity loop.
    SmcVelocity,
    /// The kinematic law qdot = J_s^-1 (dW_sd - K_p e), through the inner velocity loop.
    Kinematic,
    /// The classical 16-feature stereo IBVS law in joint space, qdot = (Ad J)^-1 (-K pinv(L_hat)
    /// (s - s_d)), through the inner velocity loop (docs/method.md §5).
    Classical,
}

impl From<ControllerArg> for ControllerKind {
    fn from(c: ControllerArg) -> Self {
        match c {
            ControllerArg::Smc => ControllerKind::Smc,
            ControllerArg::SmcVelocity => ControllerKind::SmcVelocity,
            ControllerArg::Kinematic => ControllerKind::Kinematic,
            ControllerArg::Classical => ControllerKind::Classical,
        }
    }
}

/// `--adaptation`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AdaptationArg {
    /// Adapt Theta_hat.
    On,
    /// Keep Theta_hat at the nominal model.
    Off,
    /// Run twice (on, then off) and compare; --csv and --plot show the run with adaptation.
    Both,
}

/// `--sign`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SignArg {
    /// tanh(x/eps).
    Tanh,
    /// The exact sign.
    Exact,
}

/// `--velocity-loop`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LoopArg {
    /// A stiff joint-velocity PI (100 rad/s) with nominal gravity feed-forward.
    Pi,
    /// The joints follow the command exactly.
    Ideal,
}

/// Options shared by both UR5 scenarios.
#[derive(Debug, Clone, Args)]
pub struct Ur5Common {
    #[command(flatten)]
    rig: RigArg,
    /// Controller.
    #[arg(long, value_enum, default_value = "smc")]
    controller: ControllerArg,
    /// Duration, s (default 5 for ur5-regulate, 10 for ur5-track).
    #[arg(long, value_parser = positive)]
    duration: Option<f64>,
    /// Seed of the camera noise and frame drops.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Parameter adaptation of the SMC (torque output only).
    #[arg(long, value_enum, default_value = "on")]
    adaptation: AdaptationArg,
    /// sgn_eps of the SMC: tanh (eps = 1 px/s, 0.01 rad/s) or the exact sign.
    #[arg(long, value_enum, default_value = "tanh")]
    sign: SignArg,
    /// Pixel noise on every corner coordinate, px (standard deviation).
    #[arg(long, default_value_t = 0.5, value_parser = non_negative)]
    noise: f64,
    /// Camera latency (exposure to availability), s.
    #[arg(long, default_value_t = 1.0 / 30.0, value_parser = non_negative)]
    latency: f64,
    /// Probability that a camera frame (30 Hz) is dropped.
    #[arg(long, default_value_t = 0.05, value_parser = probability)]
    drop: f64,
    /// Inner joint-velocity loop of the velocity-output controllers.
    #[arg(long, value_enum, default_value = "pi")]
    velocity_loop: LoopArg,
    /// Write every control tick (1 kHz) to this CSV file: joints, torques, features of the end
    /// effector (noise-free and measured), of the reference and of the target, orientations,
    /// errors, estimated link masses.
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// Write a PNG figure: the visual position X_s(o) (px) and orientation (rad) of the end
    /// effector and of the reference over time, the visual errors, the joint torques (N m) and
    /// the parameter estimate (link masses against the nominal model).
    #[arg(long, value_name = "FILE.png")]
    plot: Option<PathBuf>,
}

/// Arguments of `vcc scenario ur5-regulate`.
#[derive(Debug, Clone, Args)]
pub struct Ur5RegulateArgs {
    #[command(flatten)]
    common: Ur5Common,
}

/// Arguments of `vcc scenario ur5-track`.
#[derive(Debug, Clone, Args)]
pub struct Ur5TrackArgs {
    #[command(flatten)]
    common: Ur5Common,
    /// Offset on the visual position X_s(o) = (u_l, v_l, u_rv), px (none on the orientation).
    #[arg(long, value_parser = parse_vec3, default_value = "118,20,-100", allow_hyphen_values = true)]
    offset: Vec3,
}

fn positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("expected a positive number, got `{s}`")),
    }
}

fn non_negative(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("expected a number >= 0, got `{s}`")),
    }
}

fn probability(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if (0.0..=1.0).contains(&v) => Ok(v),
        _ => Err(format!("expected a probability in [0, 1], got `{s}`")),
    }
}

fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("expected three comma-separated numbers, got `{s}`: {e}"))?;
    match v.as_slice() {
        [a, b, c] if v.iter().all(|x| x.is_finite()) => Ok(Vec3::new(*a, *b, *c)),
        _ => Err(format!("expected three comma-separated numbers, got `{s}`")),
    }
}

/// Runs `vcc scenario ur5-regulate`.
pub fn regulate(args: &Ur5RegulateArgs, out: &mut dyn Write) -> Result<(), Failure> {
    run(
        &args.common,
        Task::Regulate(GoalOffset::default()),
        5.0,
        out,
    )
}

/// Runs `vcc scenario ur5-track`.
pub fn track(args: &Ur5TrackArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let task = Task::Track {
        path: TargetPath::default(),
        offset_px: args.offset,
    };
    run(&args.common, task, 10.0, out)
}

fn run(c: &Ur5Common, task: Task, default_t: f64, out: &mut dyn Write) -> Result<(), Failure> {
    let doc = c.rig.load()?;
    let key = if vcc_core::rigs::builtin(&c.rig.rig).is_some() {
        c.rig.rig.as_str()
    } else {
        ""
    };
    let scene = Ur5Scene::new(key, doc.setup, doc.setup).map_err(|e| {
        Failure::usage(anyhow::anyhow!(
            "cannot place the UR5 for rig `{}`: {e}",
            doc.name
        ))
    })?;
    let mut cfg = Ur5Config::new(c.controller.into(), c.duration.unwrap_or(default_t));
    cfg.sign = match c.sign {
        SignArg::Tanh => SignMode::Tanh,
        SignArg::Exact => SignMode::Exact,
    };
    cfg.camera = CameraConfig {
        latency: c.latency,
        noise_px: c.noise,
        drop_prob: c.drop,
        seed: c.seed,
        ..CameraConfig::default()
    };
    cfg.velocity_loop = match c.velocity_loop {
        LoopArg::Pi => VelocityLoop::default(),
        LoopArg::Ideal => VelocityLoop::Ideal,
    };
    cfg.adaptation = c.adaptation != AdaptationArg::Off;
    let uses_adaptation = cfg.controller == ControllerKind::Smc;
    let run_one = |cfg: &Ur5Config| {
        run_ur5(&scene, task, cfg).map_err(|e| {
            Failure::usage(anyhow::anyhow!(
                "cannot run {} on rig `{}`: {e}",
                task.name(),
                doc.name
            ))
        })
    };
    let main = run_one(&cfg)?;
    writeln!(out, "{}", header(&main, &doc.name))?;
    write_summary(out, &main)?;
    if c.adaptation == AdaptationArg::Both && uses_adaptation {
        let mut off_cfg = cfg;
        off_cfg.adaptation = false;
        off_cfg.record_every = 0;
        let off = run_one(&off_cfg)?;
        compare(out, &main, &off)?;
    } else if c.adaptation == AdaptationArg::Both {
        writeln!(
            out,
            "note: --adaptation both compares only the torque-output smc (no adaptation in {})",
            cfg.controller.name()
        )?;
    }
    if let Some(path) = &c.csv {
        let f = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))
            .map_err(Failure::other)?;
        vcc_sim::ur5_scenario::write_csv(std::io::BufWriter::new(f), &main)
            .map_err(|e| Failure::other(anyhow::anyhow!("{}: {e}", path.display())))?;
        writeln!(out, "wrote {}", path.display())?;
    }
    if let Some(path) = &c.plot {
        let title = header(&main, &doc.name);
        let m = &main.metrics;
        let sub = format!(
            "final {:.3} px, {:.4} rad ({:.2} mm, {:.2} deg); RMS {:.3} px, {:.4} rad; {}",
            m.final_px,
            m.final_rad,
            m.final_mm,
            m.final_deg,
            m.rms_px,
            m.rms_rad,
            if cfg.adaptation && uses_adaptation {
                "adaptation on"
            } else {
                "no adaptation"
            }
        );
        vcc_sim::ur5_plot::plot_ur5(path, &main, &title, &sub)
            .map_err(|e| Failure::other(anyhow::anyhow!("--plot: {e}")))?;
        writeln!(out, "wrote {}", path.display())?;
        super::note_missing_font(out)?;
    }
    Ok(())
}

fn header(run: &Ur5Run, rig: &str) -> String {
    let c = &run.config;
    let adapt = match (c.controller, c.adaptation) {
        (ControllerKind::Smc, true) => ", adaptation on",
        (ControllerKind::Smc, false) => ", adaptation off",
        _ => "",
    };
    format!(
        "{} on rig `{rig}`: controller {}{adapt}, T = {} s, dt = {} ms",
        run.task.name(),
        c.controller.name(),
        c.duration,
        c.dt * 1e3
    )
}

fn write_summary(out: &mut dyn Write, run: &Ur5Run) -> std::io::Result<()> {
    let c = &run.config;
    let m = &run.metrics;
    writeln!(
        out,
        "cameras: {} Hz, latency {:.1} ms, noise {} px, drop {} %, seed {}; plant: masses x{}, \
         payload {} kg, friction Fv {:?} Fc {:?}; armature {:?} kg m^2 in plant and model",
        c.camera.rate_hz,
        c.camera.latency * 1e3,
        c.camera.noise_px,
        c.camera.drop_prob * 100.0,
        c.camera.seed,
        c.plant.mass_scale,
        c.plant.payload.mass,
        c.plant.friction.viscous.as_slice(),
        c.plant.friction.coulomb.as_slice(),
        ARMATURE
    )?;
    if let Task::Track { offset_px, .. } = run.task {
        writeln!(
            out,
            "visual offset on X_s(o): ({}, {}, {}) px (paper: {:?}); none on the orientation",
            offset_px.x, offset_px.y, offset_px.z, PAPER_OFFSET_PX
        )?;
    }
    writeln!(
        out,
        "{:<26} {:>10} {:>10} {:>10}",
        "error (noise-free)", "final", "RMS", "max"
    )?;
    writeln!(
        out,
        "{:<26} {:>10.3} {:>10.3} {:>10.3}",
        "visual position (px)", m.final_px, m.rms_px, m.max_px
    )?;
    writeln!(
        out,
        "{:<26} {:>10.4} {:>10.4} {:>10}",
        "visual orientation (rad)", m.final_rad, m.rms_rad, "-"
    )?;
    writeln!(
        out,
        "{:<26} {:>10.2} {:>10.2} {:>10}",
        "Cartesian position (mm)", m.final_mm, m.rms_mm, "-"
    )?;
    writeln!(
        out,
        "{:<26} {:>10.3} {:>10.3} {:>10}",
        "Cartesian orientation (deg)", m.final_deg, m.rms_deg, "-"
    )?;
    writeln!(
        out,
        "settled (< 2 px and < 1 deg until the end): {}",
        m.settle_time
            .map_or("no".to_owned(), |t| format!("at {t:.3} s"))
    )?;
    writeln!(
        out,
        "saturation: torque clamped in {} ticks, speed scaled in {} ticks; controller errors: {}",
        m.torque_saturated_ticks, m.speed_scaled_ticks, m.controller_errors
    )?;
    if let Some((t, e)) = m.first_error {
        writeln!(out, "first controller error at t = {t:.3} s: {e}")?;
    }
    let mt = m.max_tau;
    writeln!(
        out,
        "torque: max |tau_i| = ({:.2}, {:.2}, {:.2}, {:.2}, {:.2}, {:.2}) N m; RMS |tau| {:.2} N m; \
         RMS |tau_k - tau_k-1| {:.4} N m per tick (chattering)",
        mt.x, mt.y, mt.z, mt.w, mt.a, mt.b, m.tau_rms, m.tau_step_rms
    )?;
    writeln!(
        out,
        "frames: {} captured, {} dropped, {} lost, {} delivered",
        m.camera.captured, m.camera.dropped, m.camera.lost, m.camera.delivered
    )?;
    if c.controller == ControllerKind::Smc {
        let masses = |th: &vcc_core::robot::ThetaFriction| -> Vec<String> {
            (0..6)
                .map(|i| format!("{:.3}", th.get(10 * i).copied().unwrap_or(f64::NAN)))
                .collect()
        };
        writeln!(
            out,
            "link masses (kg): nominal [{}], estimated at the end [{}], true [{}]",
            masses(&run.theta0).join(", "),
            masses(&run.theta_final).join(", "),
            masses(&run.theta_true).join(", ")
        )?;
    }
    Ok(())
}

fn compare(out: &mut dyn Write, on: &Ur5Run, off: &Ur5Run) -> std::io::Result<()> {
    let (a, b) = (&on.metrics, &off.metrics);
    writeln!(out, "adaptation on vs off (same seed):")?;
    writeln!(
        out,
        "{:<26} {:>10} {:>10} {:>10}",
        "", "on", "off", "on/off"
    )?;
    for (name, x, y) in [
        ("final position (px)", a.final_px, b.final_px),
        ("RMS position (px)", a.rms_px, b.rms_px),
        ("final orientation (rad)", a.final_rad, b.final_rad),
        ("RMS orientation (rad)", a.rms_rad, b.rms_rad),
        ("RMS Cartesian (mm)", a.rms_mm, b.rms_mm),
        ("RMS Cartesian (deg)", a.rms_deg, b.rms_deg),
        ("RMS torque step (N m)", a.tau_step_rms, b.tau_step_rms),
    ] {
        writeln!(out, "{name:<26} {x:>10.4} {y:>10.4} {:>10.3}", x / y)?;
    }
    Ok(())
}
