//! `vcc rig tune` and `vcc rig check`: the virtual camera chosen for the rig, and the rig checked
//! over its workspace before it servoes (docs/method.md §2.1, §2.4; [`vcc_rig::tune`]).
// The clap help texts name TOML tables (`[workspace]`), which rustdoc would read as links.
#![allow(rustdoc::broken_intra_doc_links)]

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use clap::{Args, Subcommand};
use vcc_core::Vec3;
use vcc_core::rigs::WorkspaceBox;
use vcc_rig::file::{rig_to_toml, with_virtual_camera};
use vcc_rig::import::is_calibration_path;
use vcc_rig::tune::{
    DEFAULT_COND_ENTER, DEFAULT_MARGIN, SAMPLES_PER_AXIS, WorkspaceSource, check_rig, cond_text,
    conditioning_line, tune, workspace_of,
};

use super::montecarlo::numbers;
use super::{Failure, RigArg};

/// Long help of `vcc rig`.
pub const LONG_ABOUT: &str = "\
The virtual camera chosen for the rig (`vcc rig tune`) and the rig checked over its workspace \
before it servoes (`vcc rig check`); docs/method.md §2.1 and §2.4.

The VCC model's virtual rotation R_vl (the virtual camera at the right centre, turned by R_vl \
from the left camera) is a free design parameter. The default, the paper's Ry(90 deg), suits \
strongly converging rigs (rig O) and is poor on parallel or weakly converging ones: there J_X is \
ill-conditioned and much of the scene lies behind the virtual focal plane.

The workspace box (frame 0, m) is, in order: --box; the rig file's [workspace] table; for the \
built-in rigs (and rig files named o, a or tripod) their Monte Carlo box of docs/method.md §9; \
else +-0.1 m on every axis around the rig's workspace centre (the midpoint of the common \
perpendicular of the two optical axes, or 1.5 m in front of the left camera if they are \
parallel). It is sampled on a 7x7x7 grid, corners included.

At each sample J_X gets the checks of docs/method.md §2.4: depth >= 0.05 m in both cameras, \
virtual depth D >= 0.02 m, cond(J_X) <= 1e6 (the 2-norm condition number of the px/m Jacobian, \
the number vcc-rt's supervisor compares with safety.cond_enter).";

/// Long help of `vcc rig tune`.
pub const TUNE_ABOUT: &str = "\
Chooses the virtual rotation R_vl for the rig: the rotation that minimises the worst cond(J_X) \
over the workspace box (7x7x7 samples, see `vcc rig --help`) while every sample stays at least \
--margin in front of the virtual camera (D >= margin) with a valid J_X. R_vl = Rz(phi) Ry(theta) \
Rz(psi): a coarse grid (15 deg in theta, 30 deg in phi and psi) on a 3x3x3 sub-grid, then \
Nelder-Mead on a rotation vector from the four best grid rotations and the rig's current R_vl \
(on a 4x4x4 sub-grid, then on the full grid from the best). Deterministic, about 0.2 s in a \
release build (much longer in a debug build); the angles are rounded to 0.001 deg and the figures printed are those \
of the rounded rotation. The rig's current R_vl is kept if nothing feasible does better.

Prints the box, the figures before and after (valid fraction, cond(J_X) p50/p95/max, smallest D) \
and the [virtual_camera] table (zyz_deg = [phi, theta, psi], deg). Without --write or --out \
nothing is written. --write rewrites the given TOML rig file in place, replacing only its \
virtual_camera entry (and [workspace] when --box is given); every other key and comment is \
kept. --out FILE writes the tuned rig to FILE instead: the input file's text with the same \
changes, or for a built-in rig or an imported calibration the full rig (rig_to_toml) with the \
tuned [virtual_camera] and the [workspace] tuned over. A rig file may instead say \
virtual_camera = \"auto\": it is then tuned like this (default margin) each time it is loaded.

Exit codes: 0 tuned (or the current R_vl kept); 2 bad arguments, an unreadable or invalid rig \
file, --write on a built-in rig or a calibration; 1 the box cannot be made valid (a sample less \
than 0.05 m in front of a real camera, or no rotation keeps it in front of the virtual camera) \
or the file cannot be written.";

/// Long help of `vcc rig check`.
pub const CHECK_ABOUT: &str = "\
Checks a rig before it servoes: the fraction of the workspace box (frame 0, m; see `vcc rig \
--help`) where J_X is valid, cond(J_X) p50/p95/max over the valid samples, with --config the \
goal of that vcc-rt configuration (marker pose at robot.q_ref plus goal.offset_m / \
goal.rotvec_deg, with the configuration's robot base) and its cond(J_X), and a recommendation \
against the conditioning limit (safety.cond_enter of the configuration, else --cond-enter):

* VCC: J_X valid at every sample with cond(J_X) <= the limit, and at the goal;
* tune the virtual camera (`vcc rig tune`): the tuned R_vl passes (its figures are printed);
* classical IBVS: even the tuned R_vl does not.

`vcc-rt --check` prints the same report and refuses (exit code 64) a goal where J_X is invalid \
or cond(J_X) exceeds safety.cond_enter.

Exit codes: 0 the report was printed, whatever it recommends; 2 bad arguments, an unreadable \
or invalid rig file or configuration.";

/// `vcc rig` subcommands.
#[derive(Debug, Subcommand)]
pub enum RigCommand {
    /// Choose the virtual rotation R_vl that minimises the worst cond(J_X) over the workspace.
    #[command(long_about = TUNE_ABOUT)]
    Tune(TuneArgs),
    /// Report J_X validity and conditioning over the workspace and at the goal; recommend.
    #[command(long_about = CHECK_ABOUT)]
    Check(CheckArgs),
}

/// The workspace-box option shared by `tune` and `check`.
#[derive(Debug, Clone, Args)]
pub struct BoxArg {
    /// Workspace box: centre and half-widths, cx,cy,cz,hx,hy,hz (m, frame 0; the format of
    /// `vcc montecarlo --box`). Default: the rig's [workspace], its built-in box or +-0.1 m around
    /// its workspace centre.
    #[arg(long, value_name = "CX,CY,CZ,HX,HY,HZ", allow_hyphen_values = true)]
    r#box: Option<String>,
}

impl BoxArg {
    fn parse(&self) -> Result<Option<WorkspaceBox>, Failure> {
        let Some(s) = &self.r#box else {
            return Ok(None);
        };
        let [cx, cy, cz, hx, hy, hz] = numbers::<6>(s, "--box")?;
        if !(hx > 0.0 && hy > 0.0 && hz > 0.0) {
            return Err(Failure::usage(anyhow::anyhow!(
                "--box: the half-widths must be > 0 m, got {hx},{hy},{hz}"
            )));
        }
        Ok(Some(WorkspaceBox {
            centre: Vec3::new(cx, cy, cz),
            half: Vec3::new(hx, hy, hz),
        }))
    }
}

/// Arguments of `vcc rig tune`.
#[derive(Debug, Clone, Args)]
pub struct TuneArgs {
    #[command(flatten)]
    rig: RigArg,
    #[command(flatten)]
    r#box: BoxArg,
    /// Smallest virtual depth D kept at every sample of the box, m.
    #[arg(long, value_name = "M", default_value_t = DEFAULT_MARGIN)]
    margin: f64,
    /// Rewrite the given TOML rig file in place (only its virtual_camera entry, and [workspace]
    /// with --box).
    #[arg(long, conflicts_with = "out")]
    write: bool,
    /// Write the tuned rig to this file (any --rig, built-ins included).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

/// Arguments of `vcc rig check`.
#[derive(Debug, Clone, Args)]
pub struct CheckArgs {
    #[command(flatten)]
    rig: RigArg,
    #[command(flatten)]
    r#box: BoxArg,
    /// A vcc-rt configuration (TOML): check its rig (instead of --rig), its goal and its
    /// safety.cond_enter.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["rig", "cond_enter"])]
    config: Option<PathBuf>,
    /// Conditioning limit of the recommendation without --config (vcc-rt's default
    /// safety.cond_enter).
    #[arg(long, value_name = "C", default_value_t = DEFAULT_COND_ENTER)]
    cond_enter: f64,
}

/// Runs a `vcc rig` subcommand.
pub fn run_command(cmd: &RigCommand, out: &mut dyn Write) -> Result<(), Failure> {
    match cmd {
        RigCommand::Tune(a) => run_tune(a, out),
        RigCommand::Check(a) => run_check(a, out),
    }
}

/// True if `--rig` names a TOML rig file (not a built-in, an OpenCV calibration file or an
/// `opencv:` / `ros:` pair).
fn is_toml_file(rig: &RigArg) -> bool {
    vcc_core::rigs::builtin(&rig.rig).is_none()
        && !rig.rig.starts_with("ros:")
        && !rig.rig.starts_with("opencv:")
        && !is_calibration_path(Path::new(&rig.rig))
}

fn run_tune(args: &TuneArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let doc = args.rig.load()?;
    let given = args.r#box.parse()?;
    if !(args.margin.is_finite() && args.margin > 0.0) {
        return Err(Failure::usage(anyhow::anyhow!(
            "--margin must be a positive number of metres, got {}",
            args.margin
        )));
    }
    if args.write && !is_toml_file(&args.rig) {
        return Err(Failure::usage(anyhow::anyhow!(
            "--write rewrites a TOML rig file; `{}` is a built-in rig or a calibration: use --out FILE",
            args.rig.rig
        )));
    }
    let (b, src) = match given {
        Some(b) => (b, WorkspaceSource::Given),
        None => workspace_of(&doc),
    };
    let t0 = Instant::now();
    let t = tune(&doc.setup.rig, &doc.setup.r_vl, &b, args.margin)
        .map_err(|e| Failure::other(anyhow::anyhow!("cannot tune rig `{}`: {e}", doc.name)))?;
    let secs = t0.elapsed().as_secs_f64();
    let before = vcc_core::so3::zyz_from_rotation(&doc.setup.r_vl).map(f64::to_degrees);
    let n = SAMPLES_PER_AXIS;
    writeln!(out, "rig `{}` ({})", doc.name, args.rig.source())?;
    writeln!(
        out,
        "workspace (frame 0): centre ({:.3}, {:.3}, {:.3}) m, half-widths ({:.3}, {:.3}, {:.3}) m \
         ({}); {n}x{n}x{n} samples; margin D >= {} m",
        b.centre.x,
        b.centre.y,
        b.centre.z,
        b.half.x,
        b.half.y,
        b.half.z,
        src.describe(),
        args.margin
    )?;
    writeln!(
        out,
        "before: R_vl ZYZ ({:.3}, {:.3}, {:.3}) deg: {}\n        {}",
        before.x,
        before.y,
        before.z,
        doc.virtual_camera.describe(),
        conditioning_line(&t.before)
    )?;
    writeln!(
        out,
        "after:  R_vl ZYZ ({:.3}, {:.3}, {:.3}) deg: tuned\n        {}",
        t.zyz_deg[0],
        t.zyz_deg[1],
        t.zyz_deg[2],
        conditioning_line(&t.after)
    )?;
    let ratio = t.before.cond_max / t.after.cond_max;
    writeln!(
        out,
        "worst cond(J_X) over the box: {} -> {} (over the valid samples: {} -> {}, {:.1}x lower)",
        cond_text(t.before.worst()),
        cond_text(t.after.worst()),
        cond_text(t.before.cond_max),
        cond_text(t.after.cond_max),
        ratio
    )?;
    if t.kept_current {
        writeln!(
            out,
            "the current R_vl is kept: no feasible rotation does better"
        )?;
    }
    writeln!(
        out,
        "search: {} cost evaluations in {secs:.2} s",
        t.evaluations
    )?;
    let comment = vec![
        format!(
            "Tuned by `vcc rig tune` (margin D >= {} m): worst cond(J_X) over the workspace box {} -> {}.",
            args.margin,
            cond_text(t.before.worst()),
            cond_text(t.after.worst())
        ),
        "R_vl = Rz(phi) Ry(theta) Rz(psi), zyz_deg = [phi, theta, psi] (docs/method.md §2.1)."
            .to_owned(),
    ];
    let target: Option<PathBuf> = if args.write {
        Some(PathBuf::from(&args.rig.rig))
    } else {
        args.out.clone()
    };
    let Some(path) = target else {
        writeln!(
            out,
            "\n[virtual_camera]   # for the rig file (or run with --write / --out FILE)\nzyz_deg = [{:?}, {:?}, {:?}]",
            t.zyz_deg[0], t.zyz_deg[1], t.zyz_deg[2]
        )?;
        return Ok(());
    };
    // The source text: the TOML rig file itself, or the whole rig written out (built-ins and
    // imported calibrations, which also get the box they were tuned over).
    let (text, workspace) = if is_toml_file(&args.rig) {
        let text = std::fs::read_to_string(&args.rig.rig)
            .with_context(|| format!("cannot read {}", args.rig.rig))
            .map_err(Failure::other)?;
        (text, given)
    } else {
        (rig_to_toml(&doc.setup, &doc.name), Some(b))
    };
    let new_text = with_virtual_camera(&text, t.zyz_deg, workspace.as_ref(), &comment)
        .map_err(|e| Failure::other(anyhow::anyhow!("cannot rewrite the rig: {e}")))?;
    std::fs::write(&path, new_text)
        .with_context(|| format!("cannot write {}", path.display()))
        .map_err(Failure::other)?;
    writeln!(out, "wrote {}", path.display())?;
    Ok(())
}

fn run_check(args: &CheckArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let given = args.r#box.parse()?;
    let report = if let Some(cfg) = &args.config {
        vcc_rt::cli::check_report(cfg, given)
            .map_err(|e| Failure::usage(anyhow::anyhow!("--config {}: {e}", cfg.display())))?
    } else {
        if !(args.cond_enter > 1.0) {
            return Err(Failure::usage(anyhow::anyhow!(
                "--cond-enter must be > 1, got {}",
                args.cond_enter
            )));
        }
        let doc = args.rig.load()?;
        let (b, src) = match given {
            Some(b) => (b, WorkspaceSource::Given),
            None => workspace_of(&doc),
        };
        check_rig(
            &doc,
            &args.rig.source(),
            &b,
            src,
            None,
            args.cond_enter,
            true,
        )
        .map_err(|e| Failure::usage(anyhow::anyhow!("--rig {}: {e}", args.rig.rig)))?
    };
    write!(out, "{report}")?;
    Ok(())
}
