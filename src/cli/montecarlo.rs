//! `vcc montecarlo`: the Monte Carlo study of docs/method.md §9 across methods and conditions.
// The clap help texts name TOML tables (`[workspace]`), which rustdoc would read as links.
#![allow(rustdoc::broken_intra_doc_links)]

use std::io::Write;
use std::time::Instant;

use anyhow::Context as _;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use vcc_core::Vec3;
use vcc_core::rigs::WorkspaceBox;
use vcc_core::robot::placement::facing_pose;
use vcc_core::servo::Method;
use vcc_core::so3::zyz_from_rotation;
use vcc_rig::tune::workspace_of;
use vcc_sim::montecarlo::{Condition, PoseBox, StudyConfig, markdown_table, run_study};

use super::{Failure, RigArg};

/// Long help of `vcc montecarlo`.
pub const LONG_ABOUT: &str = "\
The Monte Carlo study of docs/method.md §9: n random start/goal pairs per rig, each run by every \
method under every condition, on the kinematic simulator (dt = 10 ms, T = 6 s, lambda = 5 1/s).

Poses: positions uniform in a frame-0 box, orientations F Rz(psi) exp(S(tau (cos b, sin b, 0))) \
with tau <= 35 deg. The box is --box, else the rig file's [workspace] table, else the built-in \
box of rigs o, a and tripod (also for rig files of those names), else +-0.1 m around the rig's \
workspace centre (as `vcc rig check`). F is --facing, else Ry(-45 deg) for rig o and I for a and \
tripod, else for other rigs the rotation that faces both cameras at the box centre (z_o along \
the bisector of the two viewing directions, y_o along the left camera's y axis). A pose is kept \
only if every corner is inside both images (10 px margin, depth > 0.05 m) with D > 0.10 m and the \
marker faces both cameras within 75 deg.

Conditions: nominal; calib (the controller uses one of 20 rigs with focal lengths off by up to \
5 % and the right camera rotated by 1 deg; the plant and the taught goal use the truth); noise \
(0.5 px Gaussian on every corner coordinate at every step); both; noise1 (1.0 px, nominal rig).

Reported per method and condition: the convergence rate with its 95 % Wilson score interval; \
\"stuck\" split into frozen (diverged) runs, runs where the law refused at the end (zero twist \
applied) and local minima; final errors are those at T. The wall time is printed with the \
machine's load average (/proc/loadavg) before and after.

Results are identical for a seed whatever the number of threads (--threads or RAYON_NUM_THREADS).";

/// Arguments of `vcc montecarlo`.
#[derive(Debug, Clone, Args)]
pub struct MonteCarloArgs {
    #[command(flatten)]
    rig: RigArg,
    /// Number of start/goal pairs.
    #[arg(long, default_value_t = 1000)]
    n: usize,
    /// Master seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Conditions, comma-separated: nominal, calib, noise, both, noise1 (or all).
    #[arg(long, default_value = "all")]
    conditions: String,
    /// Methods, comma-separated (see `vcc scenario paper --help`), or all.
    #[arg(long, default_value = "all")]
    methods: String,
    /// Pose box: cx,cy,cz,hx,hy,hz (centre and half-widths, m, frame 0). Default: the rig's
    /// [workspace], its built-in box, or +-0.1 m around its workspace centre.
    #[arg(long, value_name = "CX,CY,CZ,HX,HY,HZ", allow_hyphen_values = true)]
    r#box: Option<String>,
    /// Facing rotation F of the sampled orientations as ZYZ angles in deg (default: the rig's
    /// built-in value; for other rigs the rotation facing both cameras at the box centre).
    #[arg(long, value_name = "PHI,THETA,PSI", allow_hyphen_values = true)]
    facing: Option<String>,
    /// Control period, s (also the frame period the laws are told: vcc_lsq_hyb's filter).
    #[arg(long, default_value_t = 0.01)]
    dt: f64,
    /// Duration of each run, s.
    #[arg(long, default_value_t = 6.0)]
    duration: f64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Write the full results (settings, statistics, every run) as JSON.
    #[arg(long, value_name = "FILE")]
    json: Option<std::path::PathBuf>,
    /// Write the statistics table as Markdown.
    #[arg(long, value_name = "FILE")]
    table: Option<std::path::PathBuf>,
    /// Do not draw a progress bar.
    #[arg(long)]
    quiet: bool,
}

/// `N` comma-separated finite numbers; a usage error naming `what` otherwise.
pub(crate) fn numbers<const N: usize>(s: &str, what: &str) -> Result<[f64; N], Failure> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| Failure::usage(anyhow::anyhow!("{what}: expected {N} numbers, got `{s}`")))?;
    let arr: [f64; N] = v
        .try_into()
        .map_err(|_| Failure::usage(anyhow::anyhow!("{what}: expected {N} numbers, got `{s}`")))?;
    if arr.iter().any(|x| !x.is_finite()) {
        return Err(Failure::usage(anyhow::anyhow!(
            "{what}: numbers must be finite"
        )));
    }
    Ok(arr)
}

fn list<T: Copy>(
    s: &str,
    all: &[T],
    parse: impl Fn(&str) -> Option<T>,
    what: &str,
) -> Result<Vec<T>, Failure> {
    if s == "all" {
        return Ok(all.to_vec());
    }
    s.split(',')
        .map(|n| {
            parse(n.trim()).ok_or_else(|| Failure::usage(anyhow::anyhow!("{what}: unknown `{n}`")))
        })
        .collect()
}

/// The 1, 5 and 15 min load averages of /proc/loadavg, or `unknown`.
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|| "unknown".to_owned())
}

/// Runs `vcc montecarlo`.
pub fn run(args: &MonteCarloArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let doc = args.rig.load()?;
    let builtin = PoseBox::builtin(&doc.name);
    let workspace = match &args.r#box {
        Some(b) => {
            let [cx, cy, cz, hx, hy, hz] = numbers::<6>(b, "--box")?;
            WorkspaceBox {
                centre: Vec3::new(cx, cy, cz),
                half: Vec3::new(hx, hy, hz),
            }
        }
        None => workspace_of(&doc).0,
    };
    if !workspace.half.iter().all(|h| *h > 0.0) {
        return Err(Failure::usage(anyhow::anyhow!(
            "--box: the half-widths must be > 0 m"
        )));
    }
    let facing_zyz_deg = match &builtin {
        Some(b) => b.facing_zyz_deg,
        None => {
            let f = facing_pose(&doc.setup, &workspace.centre).map_err(|e| {
                Failure::usage(anyhow::anyhow!(
                    "no facing rotation at the box centre of rig `{}` ({e}): give --facing",
                    doc.name
                ))
            })?;
            zyz_from_rotation(&f.r).map(f64::to_degrees).into()
        }
    };
    let mut pose_box = PoseBox::from_workspace(&workspace, facing_zyz_deg);
    if let Some(f) = &args.facing {
        pose_box.facing_zyz_deg = numbers::<3>(f, "--facing")?;
    }
    if !(args.dt > 0.0 && args.duration > 0.0 && args.n > 0) {
        return Err(Failure::usage(anyhow::anyhow!(
            "--n, --dt and --duration must be positive"
        )));
    }
    let methods = list(&args.methods, &Method::ALL, Method::from_name, "--methods")?;
    let conditions = list(
        &args.conditions,
        &Condition::ALL,
        Condition::from_name,
        "--conditions",
    )?;
    let mut cfg = StudyConfig::protocol(args.n, args.seed, pose_box);
    cfg.dt = args.dt;
    cfg.duration = args.duration;
    let total = (args.n * methods.len() * conditions.len()) as u64;
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total)
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {elapsed} elapsed, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
        .map_err(|e| Failure::other(e.into()))?;
    let load_before = load_average();
    let t0 = Instant::now();
    let res = pool
        .install(|| {
            run_study(&doc.name, &doc.setup, &cfg, &methods, &conditions, &|| {
                bar.inc(1)
            })
        })
        .map_err(|e| Failure::usage(anyhow::anyhow!("{e}")))?;
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    let table = markdown_table(&res);
    writeln!(out, "{table}")?;
    writeln!(
        out,
        "{} runs in {secs:.1} s ({} threads; load average {} before, {} after)",
        res.runs.len(),
        pool.current_num_threads(),
        load_before,
        load_average()
    )?;
    if let Some(p) = &args.json {
        let f = std::fs::File::create(p)
            .with_context(|| format!("cannot create {}", p.display()))
            .map_err(Failure::other)?;
        serde_json::to_writer(std::io::BufWriter::new(f), &res)
            .map_err(|e| Failure::other(e.into()))?;
        writeln!(out, "wrote {}", p.display())?;
    }
    if let Some(p) = &args.table {
        std::fs::write(p, &table)
            .with_context(|| format!("cannot write {}", p.display()))
            .map_err(Failure::other)?;
        writeln!(out, "wrote {}", p.display())?;
    }
    Ok(())
}
