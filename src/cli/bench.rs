//! `vcc bench`: the worst-case timing harness, the 1 kHz wake-up jitter loop (beside
//! `cyclictest`) and an untimed step loop for instruction counting under callgrind (issue 7).
//! The measuring machinery is [`vcc_rt::bench`] and [`vcc_rt::os`]; this module builds the
//! controllers and their inputs and writes the reports.

use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use clap::{Args, Subcommand};
use serde_json::{Value, json};
use vcc_core::control::{
    ControlInputs, Controller as ArmController, ControllerGains, ControllerKind,
};
use vcc_core::servo::{Law, Method, VccLaw};
use vcc_core::vcc::VccModel;
use vcc_rt::bench::{self as harness, Evictor, Rest, StepCounts, Summary};
use vcc_rt::os::{self, RtRequest, RtStatus};

use super::Failure;

mod ipc_floor;
pub use ipc_floor::IpcFloorArgs;

use vcc_sim::bench_inputs as inputs;

/// Long help of `vcc bench`.
pub const LONG_ABOUT: &str = "\
Timing of the controller steps (issue 7).

worst-case: the full step of each controller over randomized valid inputs, each step timed \
alone, reported as min/p50/p90/p99/p99.9/p99.99/max in ns (hdrhistogram, 3 significant digits). \
Controllers: the kinematic laws (classical*, vcc_*: marker pixels -> object twist) and the \
adaptive sliding-mode controller with torque output, regressor included (smc: composite \
features and joint state -> torque; smc_pixels: the same from the marker pixels, i.e. with the \
feature extraction). Inputs are generated before timing and cycled through: for the kinematic \
laws, marker observations of random poses in rig O's Monte Carlo box (docs/method.md §9: both images, \
10 px margin, D > 0.10 m, facing both cameras), every law stepping towards the paper goal with \
lambda = 5 1/s; for the sliding-mode controller, a UR5 carrying the marker in rig O at random \
valid joint states near its home configuration, docs/method.md §7 starting gains, dt = 1 ms. --cold \
evicts the caches before every step (outside the timed region) by reading a buffer \
(--evict-mib).

jitter: a loop with no work that sleeps to absolute 1 kHz deadlines \
(clock_nanosleep TIMER_ABSTIME) and histograms the wake-up lateness; if cyclictest (rt-tests) is \
on PATH it is run afterwards with the same period, duration, CPU and priority and both are \
printed side by side.

count: N untimed steps of one law, for `valgrind --tool=callgrind` (docs/callgrind.md).

ipc-floor: the iceoryx2 calls one vcc-rt cycle makes (receive until empty on the joint-state and \
feature subscribers, one target receive, the command publish), each timed, with a producer thread \
publishing joint states at 1 kHz and features at 30 Hz: after a sleep to a 1 ms deadline (the \
cycle's conditions) and back to back (warm).

Wall-clock numbers depend on the machine and its load: every report names the machine, the \
kernel and the real-time settings that were in force. Nothing here is asserted by tests.";

/// Distinct inputs generated before timing and cycled through (a power of two). The pool is the
/// same whatever `--steps` is, so the set-up cost is too (docs/callgrind.md subtracts it).
pub const POOL: usize = 1024;

/// `vcc bench` subcommands.
#[derive(Debug, Clone, Subcommand)]
pub enum BenchCommand {
    /// Per-step latency percentiles of each controller over randomized valid inputs.
    WorstCase(WorstCaseArgs),
    /// Wake-up lateness of a 1 kHz loop with no work, beside cyclictest when installed.
    Jitter(JitterArgs),
    /// N untimed steps of one law (instruction counting under callgrind).
    Count(CountArgs),
    /// The iceoryx2 calls of one vcc-rt cycle, timed call by call, after 1 ms sleeps and warm.
    IpcFloor(IpcFloorArgs),
    /// The names of the controllers the harness knows, one per line.
    List,
}

/// Real-time set-up options shared by the timed subcommands.
#[derive(Debug, Clone, Args)]
pub struct RtArgs {
    /// Pin the measuring thread to this CPU.
    #[arg(long, value_name = "K")]
    cpu: Option<usize>,
    /// Run the measuring thread under SCHED_FIFO at this priority (1..=98; a refusal is a
    /// warning and the run continues under the current policy).
    #[arg(long, value_name = "PRIO", value_parser = clap::value_parser!(i32).range(1..=98))]
    fifo: Option<i32>,
}

impl RtArgs {
    fn apply(&self, err: &mut dyn Write) -> RtStatus {
        let st = RtRequest {
            lock_memory: true,
            cpu: self.cpu,
            fifo: self.fifo,
            prefault_stack: 256 * 1024,
        }
        .apply();
        for w in &st.warnings {
            let _ = writeln!(err, "warning: {w}; continuing");
        }
        st
    }
}

/// Arguments of `vcc bench worst-case`.
#[derive(Debug, Clone, Args)]
pub struct WorstCaseArgs {
    /// Timed steps per controller.
    #[arg(long, value_name = "N", default_value_t = 100_000, value_parser = clap::value_parser!(u64).range(1..))]
    steps: u64,
    /// Controller: any name `vcc bench list` prints (every classical and VCC law of the
    /// registry, e.g. classical, vcc_tri_log, vcc_lsq_hyb, and the arm controllers smc and
    /// smc_pixels), a comma-separated list of them, or `all`.
    #[arg(long, value_name = "NAME|all", default_value = "all", value_parser = parse_laws)]
    law: LawList,
    /// Untimed steps before each timed block.
    #[arg(long, value_name = "N", default_value_t = 200)]
    warmup: u64,
    /// The steps of each controller are split into this many blocks, run round-robin across the
    /// controllers, so slow drifts of a shared machine hit all of them alike.
    #[arg(long, value_name = "R", default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..))]
    rounds: u64,
    #[command(flatten)]
    rt: RtArgs,
    /// Evict the caches before every step (outside the timed region).
    #[arg(long)]
    cold: bool,
    /// Size of the eviction buffer of --cold, MiB.
    #[arg(long, value_name = "MIB", default_value_t = 32, value_parser = clap::value_parser!(u64).range(1..=4096))]
    evict_mib: u64,
    /// Seed of the random poses.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// VCC laws: compute the exact cond(J_X) only when its Frobenius bound reaches this (vcc-rt's
    /// lowest supervisor threshold, safety.cond_exit, default 300); 0 = always exact.
    #[arg(long, value_name = "COND", default_value_t = 300.0, value_parser = parse_cond)]
    cond_exact_above: f64,
    /// Write the report as JSON (numbers in ns).
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write the report as Markdown.
    #[arg(long, value_name = "FILE")]
    markdown: Option<PathBuf>,
}

/// Arguments of `vcc bench jitter`.
#[derive(Debug, Clone, Args)]
pub struct JitterArgs {
    /// Duration of each run (ours, then cyclictest's), s.
    #[arg(long, value_name = "S", default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=86_400))]
    seconds: u64,
    /// Loop period, us.
    #[arg(long, value_name = "US", default_value_t = 1000, value_parser = clap::value_parser!(u64).range(10..=1_000_000))]
    period_us: u64,
    #[command(flatten)]
    rt: RtArgs,
    /// Do not run cyclictest even if it is installed.
    #[arg(long)]
    no_cyclictest: bool,
    /// Write the report as JSON (our loop in ns, cyclictest in us as it reports).
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write the report as Markdown.
    #[arg(long, value_name = "FILE")]
    markdown: Option<PathBuf>,
}

/// Arguments of `vcc bench count`.
#[derive(Debug, Clone, Args)]
pub struct CountArgs {
    /// The controller (one name; see `worst-case --law`).
    #[arg(long, value_name = "NAME", value_parser = parse_law)]
    law: Controller,
    /// Untimed steps.
    #[arg(long, value_name = "N", default_value_t = 10_000)]
    steps: u64,
    /// Seed of the random poses.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// As `worst-case --cond-exact-above`.
    #[arg(long, value_name = "COND", default_value_t = 300.0, value_parser = parse_cond)]
    cond_exact_above: f64,
}

/// The inputs of the selected controllers, generated before any timing.
struct Context {
    kin: inputs::KinematicInputs,
    smc: Option<inputs::SmcInputs>,
}

impl Context {
    fn new(controllers: &[Controller], seed: u64) -> Result<Self, Failure> {
        let fail = |e: String| Failure::other(anyhow::anyhow!("bench inputs: {e}"));
        let kin = inputs::kinematic(POOL, seed).map_err(fail)?;
        let smc = if controllers
            .iter()
            .any(|c| matches!(c, Controller::Arm { .. }))
        {
            Some(inputs::smc(POOL, seed).map_err(fail)?)
        } else {
            None
        };
        Ok(Self { kin, smc })
    }
}

/// What the harness times, named by the two registries of vcc-core (no list of its own): a
/// kinematic law of [`Method::ALL`] (marker pixels -> object twist), or an arm controller of
/// [`ControllerKind`] built and stepped by the one registry
/// ([`vcc_core::control::Controller::build`] / `step`, as vcc-rt does): the adaptive sliding-mode
/// controller (torque output, regressor included) from composite features and joint state (`smc`)
/// or from the marker pixels and joint state (`smc_pixels`, i.e. with the feature extraction).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Controller {
    /// A kinematic law.
    Kinematic(Method),
    /// An arm controller of the registry.
    Arm {
        /// Its kind (the harness times [`ControllerKind::Smc`]).
        kind: ControllerKind,
        /// Start from the marker pixels (adds `marker_features`).
        from_pixels: bool,
    },
}

impl Controller {
    /// Every controller, in report order.
    pub fn all() -> Vec<Controller> {
        let mut v: Vec<Controller> = Method::ALL.into_iter().map(Controller::Kinematic).collect();
        for from_pixels in [false, true] {
            v.push(Controller::Arm {
                kind: ControllerKind::Smc,
                from_pixels,
            });
        }
        v
    }

    /// The name on the command line and in reports: the law's, or the registry kind's
    /// (`_pixels` appended when starting from the marker pixels).
    pub fn name(self) -> &'static str {
        match self {
            Controller::Kinematic(m) => m.name(),
            Controller::Arm {
                kind: ControllerKind::Smc,
                from_pixels: false,
            } => "smc",
            Controller::Arm {
                kind: ControllerKind::Smc,
                from_pixels: true,
            } => "smc_pixels",
            Controller::Arm { kind, .. } => kind.name(),
        }
    }

    fn from_name(s: &str) -> Option<Self> {
        Self::all().into_iter().find(|c| c.name() == s)
    }
}

/// The controllers selected by `--law`.
#[derive(Debug, Clone)]
pub struct LawList(Vec<Controller>);

fn law_names() -> String {
    let names: Vec<&str> = Controller::all().iter().map(|c| c.name()).collect();
    names.join(", ")
}

fn parse_law(s: &str) -> Result<Controller, String> {
    Controller::from_name(s.trim())
        .ok_or_else(|| format!("unknown law `{s}`; expected one of {}", law_names()))
}

fn parse_cond(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(c) if c >= 0.0 => Ok(c),
        _ => Err(format!("expected a number >= 0, got `{s}`")),
    }
}

fn parse_laws(s: &str) -> Result<LawList, String> {
    if s == "all" {
        return Ok(LawList(Controller::all()));
    }
    s.split(',')
        .map(parse_law)
        .collect::<Result<Vec<_>, _>>()
        .map(LawList)
        .map_err(|e| format!("{e}, or `all`"))
}

/// Runs `vcc bench ...`.
pub fn run_command(cmd: &BenchCommand, out: &mut dyn Write) -> Result<(), Failure> {
    match cmd {
        BenchCommand::WorstCase(a) => worst_case(a, out),
        BenchCommand::Jitter(a) => jitter(a, out),
        BenchCommand::Count(a) => count(a, out),
        BenchCommand::IpcFloor(a) => ipc_floor::ipc_floor(a, out),
        BenchCommand::List => {
            for c in Controller::all() {
                writeln!(out, "{}", c.name())?;
            }
            Ok(())
        }
    }
}

/// A built controller with its mutable state.
// Built once per run and kept in a `Vec`: the size difference costs nothing, boxing would add an
// indirection to the timed step.
#[allow(clippy::large_enum_variant)]
enum Subject {
    Kinematic {
        method: Method,
        law: Law,
    },
    Arm {
        kind: ControllerKind,
        from_pixels: bool,
        ctrl: ArmController,
        /// Ticks so far: the controller's time is `tick * DT`, monotone across blocks.
        tick: u64,
    },
}

/// The kinematic law of `method` on the bench rig; a VCC law's model computes the exact
/// `cond(J_X)` only when its Frobenius bound reaches `cond_exact_above` (as in vcc-rt, whose
/// lowest supervisor threshold is `safety.cond_exit`; 0: always exact, the step as before).
fn build_law(method: Method, ctx: &Context, cond_exact_above: f64) -> vcc_core::Result<Law> {
    match method {
        Method::Vcc(preset) => {
            let model =
                VccModel::from_setup(&ctx.kin.setup)?.with_cond_exact_above(cond_exact_above)?;
            Ok(Law::Vcc(VccLaw::new(
                model,
                preset.config(inputs::LAMBDA),
                &ctx.kin.desired,
            )?))
        }
        Method::Classical(_) | Method::Lsq(_) => {
            method.build(&ctx.kin.setup, inputs::LAMBDA, &ctx.kin.desired)
        }
    }
}

impl Subject {
    fn new(c: Controller, ctx: &Context, cond_exact_above: f64) -> Result<Self, Failure> {
        let fail =
            |e: vcc_core::Error| Failure::other(anyhow::anyhow!("cannot build {}: {e}", c.name()));
        match c {
            Controller::Kinematic(method) => Ok(Subject::Kinematic {
                method,
                law: build_law(method, ctx, cond_exact_above).map_err(fail)?,
            }),
            Controller::Arm { kind, from_pixels } => {
                let smc = ctx
                    .smc
                    .as_ref()
                    .ok_or_else(|| fail(vcc_core::Error::InvalidParameter))?;
                let base = smc.controller;
                let cfg = *base.config();
                let gains = ControllerGains {
                    k_p: cfg.k_p,
                    speed_limit: cfg.speed_limit,
                    torque_limit: cfg.torque_limit,
                    kappa: Some(cfg.kappa),
                    adaptation: cfg.adaptation,
                };
                let chain = *base.chain();
                let desired = smc
                    .samples
                    .first()
                    .map(|s| s.obs)
                    .ok_or_else(|| fail(vcc_core::Error::InvalidParameter))?;
                Ok(Subject::Arm {
                    kind,
                    from_pixels,
                    ctrl: ArmController::build(kind, chain, cfg, &gains, &desired).map_err(fail)?,
                    tick: 0,
                })
            }
        }
    }

    fn controller(&self) -> Controller {
        match self {
            Subject::Kinematic { method, .. } => Controller::Kinematic(*method),
            Subject::Arm {
                kind, from_pixels, ..
            } => Controller::Arm {
                kind: *kind,
                from_pixels: *from_pixels,
            },
        }
    }

    fn kind(&self) -> &'static str {
        match self {
            Subject::Kinematic { .. } => "kinematic",
            Subject::Arm { .. } => "sliding-mode (torque)",
        }
    }

    /// The slow side of the speed-up ratios (classical) or the fast side (VCC); `None` for the
    /// sliding-mode controller, which is not a kinematic law.
    fn classical(&self) -> Option<bool> {
        match self {
            Subject::Kinematic { method, .. } => Some(matches!(method, Method::Classical(_))),
            Subject::Arm { .. } => None,
        }
    }

    /// Times `steps` steps (see [`harness::measure_with_rest`]) or, with `hist = None`, runs
    /// them untimed.
    fn run(
        &mut self,
        ctx: &Context,
        steps: usize,
        warmup: usize,
        rest: Rest,
        evictor: Option<&mut Evictor>,
        hist: Option<&mut hdrhistogram::Histogram<u64>>,
    ) -> StepCounts {
        match self {
            Subject::Kinematic { law, .. } => {
                let obs = ctx.kin.obs.as_slice();
                let step = |k: usize| law.step(&obs[k % POOL]);
                match hist {
                    Some(h) => harness::measure_with_rest(steps, warmup, rest, evictor, h, step),
                    None => harness::run_untimed(steps, step),
                }
            }
            Subject::Arm {
                from_pixels,
                ctrl,
                tick,
                ..
            } => {
                let Some(smc) = ctx.smc.as_ref() else {
                    return StepCounts {
                        ok: 0,
                        failed: steps as u64,
                    };
                };
                let (model, reference, samples) = (&smc.model, &smc.reference, &smc.samples);
                let from_pixels = *from_pixels;
                let step = |_k: usize| {
                    *tick += 1;
                    let s = &samples[*tick as usize % POOL];
                    let f = if from_pixels {
                        model.marker_features(&s.obs)?
                    } else {
                        s.features
                    };
                    ctrl.step(&ControlInputs {
                        features: Some(&f),
                        observation: &s.obs,
                        q: s.q,
                        qdot: s.qdot,
                        reference: Some(reference),
                        t: *tick as f64 * inputs::DT,
                        dt: inputs::DT,
                    })
                };
                match hist {
                    Some(h) => harness::measure_with_rest(steps, warmup, rest, evictor, h, step),
                    None => harness::run_untimed(steps, step),
                }
            }
        }
    }
}

fn usize_of(n: u64) -> Result<usize, Failure> {
    usize::try_from(n).map_err(|_| Failure::usage(anyhow::anyhow!("{n} is too large")))
}

fn write_file(path: &Path, text: &str) -> Result<(), Failure> {
    std::fs::write(path, text)
        .with_context(|| format!("cannot write {}", path.display()))
        .map_err(Failure::other)
}

fn machine_line(m: &os::MachineInfo) -> String {
    format!(
        "{} ({} CPUs{}), kernel {} ({}{}), clock source {}, caches: {}",
        m.cpu_model,
        m.cpus,
        if m.virtualised {
            ", virtual machine"
        } else {
            ""
        },
        m.kernel,
        m.kernel_version,
        if m.preempt_rt { ", PREEMPT_RT" } else { "" },
        m.clocksource,
        m.caches.join(", ")
    )
}

fn rt_line(st: &RtStatus) -> String {
    format!(
        "policy {}{}, CPU {}, memory {}",
        st.policy,
        st.fifo_priority.map_or(String::new(), |p| format!(" {p}")),
        st.cpu.map_or("not pinned".to_owned(), |c| c.to_string()),
        if st.memory_locked {
            "locked"
        } else {
            "not locked"
        }
    )
}

/// One controller's result.
struct Row {
    name: &'static str,
    kind: &'static str,
    classical: Option<bool>,
    counts: StepCounts,
    ns: Summary,
}

fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 {
        f64::NAN
    } else {
        a as f64 / b as f64
    }
}

fn worst_case(args: &WorstCaseArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let steps = usize_of(args.steps)?;
    let warmup = usize_of(args.warmup)?;
    let rounds = usize_of(args.rounds)?.min(steps);
    let machine = os::machine_info();
    let rt = args.rt.apply(&mut std::io::stderr());
    // Everything is allocated here, before the first timed step.
    let ctx = Context::new(&args.law.0, args.seed)?;
    let mut subjects = args
        .law
        .0
        .iter()
        .map(|&c| Subject::new(c, &ctx, args.cond_exact_above))
        .collect::<Result<Vec<_>, _>>()?;
    let mut hists: Vec<_> = subjects.iter().map(|_| harness::new_histogram()).collect();
    let mut counts = vec![StepCounts::default(); subjects.len()];
    let evict_bytes = usize_of(args.evict_mib)? << 20;
    let mut evictor = args.cold.then(|| Evictor::new(evict_bytes));
    let overhead = harness::timer_overhead(20_000);
    // A FIFO thread that never sleeps is throttled for 50 ms of every second (vcc_rt::bench::Rest).
    let rest = if rt.fifo_priority.is_some() {
        Rest::FIFO
    } else {
        Rest::NEVER
    };
    for r in 0..rounds {
        // the block sizes add up to `steps`
        let block = steps * (r + 1) / rounds - steps * r / rounds;
        for ((s, h), c) in subjects.iter_mut().zip(&mut hists).zip(&mut counts) {
            let got = s.run(&ctx, block, warmup, rest, evictor.as_mut(), Some(h));
            c.ok += got.ok;
            c.failed += got.failed;
        }
    }
    let rows: Vec<Row> = subjects
        .iter()
        .zip(&hists)
        .zip(&counts)
        .map(|((s, h), c)| Row {
            name: s.controller().name(),
            kind: s.kind(),
            classical: s.classical(),
            counts: *c,
            ns: harness::summarize(h),
        })
        .collect();
    let ratios: Vec<(&str, &str, f64, f64)> = rows
        .iter()
        .filter(|r| r.classical == Some(true))
        .flat_map(|slow| {
            rows.iter()
                .filter(|r| r.classical == Some(false))
                .map(move |fast| {
                    (
                        slow.name,
                        fast.name,
                        ratio(slow.ns.p50, fast.ns.p50),
                        ratio(slow.ns.p99, fast.ns.p99),
                    )
                })
        })
        .collect();

    let mode = if args.cold {
        format!(
            "cold (caches evicted before every step with a {} MiB read)",
            args.evict_mib
        )
    } else {
        "warm".to_owned()
    };
    let mut md = String::new();
    let _ = writeln!(md, "### vcc bench worst-case: {mode}\n");
    let _ = writeln!(md, "* machine: {}", machine_line(&machine));
    let _ = writeln!(md, "* real-time set-up: {}", rt_line(&rt));
    let _ = writeln!(
        md,
        "* {} timed steps per controller in {} round-robin blocks (warm-up {} per block), {} \
         random valid inputs (seed {}); kinematic laws: rig O observations, lambda = {} 1/s; \
         sliding-mode: a UR5 carrying the marker in rig O, joint states within {} rad of the \
         home configuration, |qdot| < {} rad/s, dt = {} s, docs/method.md §7 starting gains, torque \
         output, regressor with friction",
        args.steps,
        rounds,
        args.warmup,
        POOL,
        args.seed,
        inputs::LAMBDA,
        inputs::Q_SPREAD,
        inputs::QDOT_SPREAD,
        inputs::DT
    );
    let _ = writeln!(
        md,
        "* timer overhead (empty step, included in every sample): p50 {} ns, p99 {} ns",
        overhead.p50, overhead.p99
    );
    let _ = writeln!(
        md,
        "* VCC laws: the exact cond(J_X) only when its Frobenius bound reaches {} \
         (--cond-exact-above; 0 = always exact); sliding-mode: the registry's controller \
         (vcc_core::control::Controller, as vcc-rt steps it)",
        args.cond_exact_above
    );
    if rest.every > 0 {
        let _ = writeln!(
            md,
            "* SCHED_FIFO: a {} ms sleep after every {} steps (untimed) keeps the loop under the \
             kernel's RT throttling budget",
            rest.pause.as_millis(),
            rest.every
        );
    }
    let _ = writeln!(md);
    let _ = writeln!(
        md,
        "| controller | failed | min | p50 | p90 | p99 | p99.9 | p99.99 | max | mean |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|");
    for r in &rows {
        let s = &r.ns;
        let _ = writeln!(
            md,
            "| `{}` | {} | {} | {} | {} | {} | {} | {} | {} | {:.0} |",
            r.name, r.counts.failed, s.min, s.p50, s.p90, s.p99, s.p99_9, s.p99_99, s.max, s.mean
        );
    }
    let _ = writeln!(md, "\nAll times in ns.");
    let slow: Vec<&Row> = rows.iter().filter(|r| r.classical == Some(true)).collect();
    let fast: Vec<&Row> = rows.iter().filter(|r| r.classical == Some(false)).collect();
    if !slow.is_empty() && !fast.is_empty() {
        let _ = write!(
            md,
            "\nSpeed-up, classical step / VCC step (p50 ratio, p99 ratio):\n\n| VCC law |"
        );
        for s in &slow {
            let _ = write!(md, " `{}` |", s.name);
        }
        let _ = writeln!(md, "\n|---|{}", "---|".repeat(slow.len()));
        for f in &fast {
            let _ = write!(md, "| `{}` |", f.name);
            for s in &slow {
                let _ = write!(
                    md,
                    " {:.1}, {:.1} |",
                    ratio(s.ns.p50, f.ns.p50),
                    ratio(s.ns.p99, f.ns.p99)
                );
            }
            let _ = writeln!(md);
        }
    }
    out.write_all(md.as_bytes())?;

    let json_doc = json!({
        "kind": "worst-case",
        "machine": machine,
        "rt": rt,
        "config": {
            "steps": args.steps,
            "warmup": args.warmup,
            "rounds": rounds,
            "cold": args.cold,
            "evict_bytes": evictor.as_ref().map(Evictor::bytes),
            "seed": args.seed,
            "cond_exact_above": args.cond_exact_above,
            "pool": POOL,
            "rest_every": rest.every,
            "rest_ns": rest.pause.as_nanos(),
            "rig": inputs::RIG,
            "lambda": inputs::LAMBDA,
            "smc_dt": inputs::DT,
            "timer": "std::time::Instant (clock_gettime CLOCK_MONOTONIC), ns",
        },
        "timer_overhead_ns": overhead,
        "laws": rows.iter().map(|r| json!({
            "law": r.name,
            "kind": r.kind,
            "ok": r.counts.ok,
            "failed": r.counts.failed,
            "ns": r.ns,
        })).collect::<Vec<Value>>(),
        "ratios": ratios.iter().map(|(slow, fast, p50, p99)| json!({
            "slow": slow, "fast": fast, "p50": p50, "p99": p99,
        })).collect::<Vec<Value>>(),
    });
    if let Some(p) = &args.json {
        write_file(p, &format!("{json_doc:#}\n"))?;
        writeln!(out, "wrote {}", p.display())?;
    }
    if let Some(p) = &args.markdown {
        write_file(p, &md)?;
        writeln!(out, "wrote {}", p.display())?;
    }
    Ok(())
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1e3)
}

fn opt_us(v: Option<u64>) -> String {
    v.map_or("overflow".to_owned(), |v| v.to_string())
}

fn jitter(args: &JitterArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let machine = os::machine_info();
    let rt = args.rt.apply(&mut std::io::stderr());
    let period_ns = i64::try_from(args.period_us * 1000)
        .map_err(|_| Failure::usage(anyhow::anyhow!("--period-us is too large")))?;
    let samples = args.seconds * 1_000_000 / args.period_us;
    let mut hist = harness::new_histogram();
    let dma = harness::DmaLatencyGuard::request_zero();
    let dma_zero = dma.is_some();
    let counts = harness::jitter_loop(period_ns, samples, &mut hist)
        .context("jitter loop")
        .map_err(Failure::other)?;
    drop(dma);
    let ours = harness::summarize(&hist);
    let (cyc, cyc_error) = if args.no_cyclictest {
        (None, Some("not run (--no-cyclictest)".to_owned()))
    } else {
        match harness::run_cyclictest(args.period_us, args.seconds, args.rt.cpu, args.rt.fifo) {
            Ok(Some(r)) => (Some(r), None),
            Ok(None) => (
                None,
                Some("cyclictest is not installed (apt-get install rt-tests)".into()),
            ),
            Err(e) => (None, Some(e.to_string())),
        }
    };

    let mut md = String::new();
    let _ = writeln!(
        md,
        "### vcc bench jitter: {} us period, {} s\n",
        args.period_us, args.seconds
    );
    let _ = writeln!(md, "* machine: {}", machine_line(&machine));
    let _ = writeln!(md, "* real-time set-up: {}", rt_line(&rt));
    let _ = writeln!(
        md,
        "* /dev/cpu_dma_latency held at 0 us during our loop: {}",
        if dma_zero { "yes" } else { "no" }
    );
    let _ = writeln!(
        md,
        "* our loop: {} wake-ups, {} later than a period, {} periods skipped\n",
        counts.samples, counts.overruns, counts.missed_cycles
    );
    let _ = writeln!(
        md,
        "| wake-up lateness (us) | samples | min | p50 | p99 | p99.9 | max |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    let _ = writeln!(
        md,
        "| vcc jitter loop | {} | {} | {} | {} | {} | {} |",
        ours.count,
        us(ours.min),
        us(ours.p50),
        us(ours.p99),
        us(ours.p99_9),
        us(ours.max)
    );
    match &cyc {
        Some(c) => {
            let _ = writeln!(
                md,
                "| cyclictest | {} | {} | {} | {} | {} | {} |",
                c.samples,
                c.min_us,
                opt_us(c.p50_us),
                opt_us(c.p99_us),
                opt_us(c.p99_9_us),
                c.max_us
            );
            let _ = writeln!(md, "\ncyclictest: `{}` (avg {} us)", c.command, c.avg_us);
        }
        None => {
            let _ = writeln!(md, "\ncyclictest: {}", cyc_error.as_deref().unwrap_or("-"));
        }
    }
    out.write_all(md.as_bytes())?;

    let json_doc = json!({
        "kind": "jitter",
        "machine": machine,
        "rt": rt,
        "config": {
            "period_ns": period_ns,
            "seconds": args.seconds,
            "samples": samples,
            "clock": "CLOCK_MONOTONIC, clock_nanosleep TIMER_ABSTIME",
        },
        "dma_latency_zero": dma_zero,
        "loop": { "counts": counts, "lateness_ns": ours },
        "cyclictest": cyc,
        "cyclictest_error": cyc_error,
    });
    if let Some(p) = &args.json {
        write_file(p, &format!("{json_doc:#}\n"))?;
        writeln!(out, "wrote {}", p.display())?;
    }
    if let Some(p) = &args.markdown {
        write_file(p, &md)?;
        writeln!(out, "wrote {}", p.display())?;
    }
    Ok(())
}

fn count(args: &CountArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let steps = usize_of(args.steps)?;
    let ctx = Context::new(&[args.law], args.seed)?;
    let mut s = Subject::new(args.law, &ctx, args.cond_exact_above)?;
    let c = s.run(&ctx, steps, 0, Rest::NEVER, None, None);
    writeln!(
        out,
        "{}: {} untimed steps ({} ok, {} failed), {} inputs",
        args.law.name(),
        args.steps,
        c.ok,
        c.failed,
        POOL
    )?;
    Ok(())
}
