//! `vcc scenario`: closed-loop runs of the kinematic laws on the built-in simulator
//! (docs/method.md §9, Sec IV-A).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use clap::{Args, Subcommand};
use vcc_core::servo::Method;
use vcc_sim::scenario::{Run, RunConfig, paper_poses, run};

use super::{Failure, RigArg};

/// Long help of `vcc scenario`.
pub const LONG_ABOUT: &str = "\
Closed-loop runs of the kinematic servo laws on the built-in kinematic simulator (docs/method.md §9).

The marker (a 0.15 m square) is the plant: p <- p + v dt, R <- exp(S(w) dt) R, with the object \
twist [v; w] (m/s, rad/s, frame 0) that the law computes from the stereo pixels at each step. \
The goal is taught as the noise-free projection of the goal pose. A law error (for example a \
point beyond the virtual focal plane) commands a zero twist for that step and is counted.

Converged means: the centre stays within 1 mm and the orientation within 0.5 deg of the goal \
from some time until the end. The other outcome flags are those of docs/method.md §9.";

/// `vcc scenario` subcommands.
#[derive(Debug, Clone, Subcommand)]
pub enum ScenarioCommand {
    /// The paper scenario (Sec IV-A): start (0.2, 0.5, 1.0) m, ZYZ (0,0,0); goal (0.6, 0.7, 1.5) m,
    /// ZYZ (-140, -30, -20) deg, both in the rig's task frame W.
    Paper(PaperArgs),
    /// A simulated UR5 (torque plant with mismatched masses, payload and friction; 30 Hz
    /// cameras with latency, noise and drops) drives the flange marker to a visual goal pose.
    #[command(name = "ur5-regulate")]
    Ur5Regulate(super::ur5::Ur5RegulateArgs),
    /// The simulated UR5 follows a target marker moving on a smooth path, with a visual offset
    /// on X_s(o) (the paper's [118, 20, -100] px) and none on the orientation.
    #[command(name = "ur5-track")]
    Ur5Track(super::ur5::Ur5TrackArgs),
}

/// Arguments of `vcc scenario paper`.
#[derive(Debug, Clone, Args)]
pub struct PaperArgs {
    #[command(flatten)]
    rig: RigArg,
    /// Method: one of classical, classical_current, classical_desired, vcc_paper_printed,
    /// vcc_paper_T, vcc_log, vcc_undist_log, vcc_tri_eulerT, vcc_tri_log, or `all`.
    #[arg(long, default_value = "vcc_tri_log", value_parser = parse_methods)]
    method: MethodList,
    /// Control period and integration step, s (also the frame period the laws are told:
    /// vcc_lsq_hyb's filter).
    #[arg(long, default_value_t = 1e-3, value_parser = positive)]
    dt: f64,
    /// Duration, s.
    #[arg(long, default_value_t = 4.0, value_parser = positive)]
    duration: f64,
    /// Gain lambda for position and orientation, 1/s.
    #[arg(long, default_value_t = 5.0, value_parser = positive)]
    lambda: f64,
    /// Write every step of every method to this CSV file (time in s, poses in frame 0 and W,
    /// X_s(o) in px, visual errors, twist, errors).
    #[arg(long, value_name = "FILE")]
    csv: Option<std::path::PathBuf>,
    /// Write PNG plots (at most about 200 KB each). With one method, FILE.png is that run's
    /// figure, like the paper's figs 3 and 4: (a) the visual error X_s(o) - X_sd(o) in px and
    /// log(R_s R_sd^T) in rad, (b) the control input v in m/s and w in rad/s (frame 0), (c) the
    /// Cartesian errors in W: position in mm, orientation in deg. With several methods (or
    /// `all`), FILE.png is the comparison of all methods (position error in mm and orientation
    /// error in deg against time, log scale) and each run's figure is written next to it as
    /// `FILE-<method>.png` (e.g. `--plot out/paper.png` gives out/paper-vcc_tri_log.png).
    #[arg(long, value_name = "FILE.png")]
    plot: Option<std::path::PathBuf>,
}

/// `FILE-<method>.png` next to `FILE.png` (the extension is kept; `.png` if there is none).
pub fn sibling_plot_path(path: &Path, method: &str) -> PathBuf {
    let stem = path
        .file_stem()
        .map_or_else(|| "plot".into(), |s| s.to_string_lossy().into_owned());
    let ext = path
        .extension()
        .map_or_else(|| "png".into(), |e| e.to_string_lossy().into_owned());
    path.with_file_name(format!("{stem}-{method}.{ext}"))
}

/// The methods selected by `--method`.
#[derive(Debug, Clone)]
pub struct MethodList(Vec<Method>);

fn parse_methods(s: &str) -> Result<MethodList, String> {
    if s == "all" {
        return Ok(MethodList(Method::ALL.to_vec()));
    }
    s.split(',')
        .map(|n| {
            Method::from_name(n.trim()).ok_or_else(|| {
                let names: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
                format!(
                    "unknown method `{n}`; expected `all` or one of {}",
                    names.join(", ")
                )
            })
        })
        .collect::<Result<Vec<_>, _>>()
        .map(MethodList)
}

fn positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("expected a positive number, got `{s}`")),
    }
}

/// Prints the orientation-stability diagnostic of docs/method.md §4.2 at the goal: per frame
/// construction, the eigenvalues of `G J_w^-1` (the goal attracts only if all real parts are > 0).
fn write_goal_diagnostic(
    out: &mut dyn Write,
    setup: &vcc_core::rigs::RigSetup,
    goal: &vcc_sim::scenario::ObjectPose,
) -> Result<(), Failure> {
    match vcc_sim::diagnostic::goal_diagnostics(setup, goal) {
        Ok(d) => {
            if let Some(first) = d.first() {
                writeln!(
                    out,
                    "goal diagnostic (docs/method.md §4.2): visual x-y axis angle {:.1} deg, cond(J_X) {:.1}",
                    first.axis_angle_deg, first.cond_jx
                )?;
            }
            for f in &d {
                let eig: Vec<String> = f
                    .eigenvalues
                    .iter()
                    .map(|(re, im)| {
                        if im.abs() > 5e-4 {
                            format!("{re:.3}{im:+.3}i")
                        } else {
                            format!("{re:.3}")
                        }
                    })
                    .collect();
                writeln!(
                    out,
                    "  {:<7} eig(G J_w^-1) = [{}]: {}",
                    f.frame,
                    eig.join(", "),
                    if f.stable {
                        "stable"
                    } else {
                        "UNSTABLE: the goal repels a law using this frame"
                    }
                )?;
            }
        }
        Err(e) => writeln!(out, "goal diagnostic unavailable: {e}")?,
    }
    Ok(())
}

/// Runs `vcc scenario ...`.
pub fn run_command(cmd: &ScenarioCommand, out: &mut dyn Write) -> Result<(), Failure> {
    match cmd {
        ScenarioCommand::Paper(args) => paper(args, out),
        ScenarioCommand::Ur5Regulate(args) => super::ur5::regulate(args, out),
        ScenarioCommand::Ur5Track(args) => super::ur5::track(args, out),
    }
}

fn paper(args: &PaperArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let doc = args.rig.load()?;
    let setup = doc.setup;
    let (start, goal) = paper_poses(&setup);
    let cfg = RunConfig {
        dt: args.dt,
        duration: args.duration,
        lambda: args.lambda,
        record_samples: args.csv.is_some() || args.plot.is_some(),
        ..RunConfig::default()
    };
    let mut runs: Vec<Run> = Vec::new();
    writeln!(
        out,
        "paper scenario on rig `{}`: dt = {} s, T = {} s, lambda = {} 1/s",
        doc.name, args.dt, args.duration, args.lambda
    )?;
    write_goal_diagnostic(out, &setup, &goal)?;
    writeln!(
        out,
        "{:<20} {:>9} {:>8} {:>11} {:>11} {:>9} {:>6}  flags",
        "method", "converged", "time_s", "final_mm", "final_deg", "max_cond", "errors"
    )?;
    for &m in &args.method.0 {
        let r = run(&setup, &setup, m, start, goal, &cfg).map_err(|e| {
            Failure::usage(anyhow::anyhow!(
                "cannot run {} on rig `{}`: {e}",
                m.name(),
                doc.name
            ))
        })?;
        let o = &r.outcome;
        let mut flags = Vec::new();
        for (on, name) in [
            (o.stuck, "stuck"),
            (o.left_fov, "left-fov"),
            (o.crossed_virtual_plane, "crossed-virtual-plane"),
            (o.near_singular, "near-singular"),
            (o.diverged, "diverged"),
        ] {
            if on {
                flags.push(name);
            }
        }
        if r.first_error.is_some() {
            flags.push("law-error");
        }
        writeln!(
            out,
            "{:<20} {:>9} {:>8} {:>11.4} {:>11.4} {:>9.1} {:>6}  {}",
            m.name(),
            if o.converged { "yes" } else { "no" },
            o.convergence_time
                .map_or("-".to_owned(), |t| format!("{t:.3}")),
            o.final_pos_err * 1e3,
            o.final_ang_err_deg,
            o.max_cond,
            r.law_errors,
            flags.join(",")
        )?;
        if let Some((t, e)) = r.first_error {
            writeln!(out, "{:<20} first law error at t = {t:.3} s: {e}", "")?;
        }
        runs.push(r);
    }
    if let Some(path) = &args.csv {
        let f = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))
            .map_err(Failure::other)?;
        vcc_sim::csv_out::write_runs(std::io::BufWriter::new(f), &setup, &runs)
            .map_err(|e| Failure::other(anyhow::anyhow!("{}: {e}", path.display())))?;
        writeln!(out, "wrote {}", path.display())?;
    }
    if let Some(path) = &args.plot {
        let title = format!(
            "Paper scenario (Sec IV-A) on rig `{}`: dt = {} s, lambda = {} 1/s",
            doc.name, args.dt, args.lambda
        );
        let fail = |e: vcc_sim::Error| Failure::other(anyhow::anyhow!("--plot: {e}"));
        if let [r] = runs.as_slice() {
            vcc_sim::plot::plot_run(path, r, &setup, &title).map_err(fail)?;
            writeln!(out, "wrote {}", path.display())?;
        } else {
            for r in &runs {
                let p = sibling_plot_path(path, r.method.name());
                vcc_sim::plot::plot_run(&p, r, &setup, &title).map_err(fail)?;
                writeln!(out, "wrote {}", p.display())?;
            }
            vcc_sim::plot::plot_comparison(path, &runs, &title).map_err(fail)?;
            writeln!(out, "wrote {}", path.display())?;
        }
        super::note_missing_font(out)?;
    }
    Ok(())
}
