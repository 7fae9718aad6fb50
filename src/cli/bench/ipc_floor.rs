//! `vcc bench ipc-floor`: the iceoryx2 calls of one vcc-rt cycle timed call by call, in the
//! cycle's conditions (1 ms sleeps) and warm ([`vcc_rt::ipc_floor`]).

use std::fmt::Write as _;
use std::io::Write;
use std::path::PathBuf;

use clap::Args;
use serde_json::json;
use vcc_rt::bench::Summary;
use vcc_rt::ipc_floor::{CallStats, FloorOptions, measure_floor};
use vcc_rt::os;

use super::{Failure, RtArgs, machine_line, rt_line, write_file};

/// Arguments of `vcc bench ipc-floor`.
#[derive(Debug, Clone, Args)]
pub struct IpcFloorArgs {
    /// Cycles of the sleeping mode (1 ms each).
    #[arg(long, value_name = "N", default_value_t = 5_000, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    cycles: u64,
    /// Iterations of the warm mode (back to back).
    #[arg(long, value_name = "N", default_value_t = 200_000, value_parser = clap::value_parser!(u64).range(1..=100_000_000))]
    warm: u64,
    #[command(flatten)]
    rt: RtArgs,
    /// Write the report as JSON (ns).
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write the report as Markdown.
    #[arg(long, value_name = "FILE")]
    markdown: Option<PathBuf>,
}

fn us(ns: u64) -> String {
    format!("{:.2}", ns as f64 / 1e3)
}

fn row(md: &mut String, name: &str, cols: [&Summary; 4]) {
    let _ = write!(md, "| {name} |");
    for c in cols {
        let _ = write!(md, " {} | {} | {} |", c.count, us(c.p50), us(c.p99));
    }
    let _ = writeln!(md);
}

fn summaries_json(s: &CallStats) -> serde_json::Value {
    let v: Vec<_> = CallStats::NAMES
        .iter()
        .zip(s.summaries())
        .map(|(n, s)| json!({ "call": n, "ns": s }))
        .collect();
    json!(v)
}

/// Runs `vcc bench ipc-floor`.
pub fn ipc_floor(args: &IpcFloorArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let machine = os::machine_info();
    let opts = FloorOptions {
        cycles: args.cycles,
        warm_iterations: args.warm,
        ..FloorOptions::default()
    };
    // The real-time set-up applies to the measuring thread only (the producer thread is started
    // before it, as `vcc sim-robot` runs beside `vcc rt`).
    let (r, rt) = measure_floor(&opts, || args.rt.apply(&mut std::io::stderr()))
        .map_err(|e| Failure::other(anyhow::anyhow!("ipc floor: {e}")))?;
    let (cyc, spin, warm, single) = (
        r.cycle.summaries(),
        r.spin.summaries(),
        r.warm.summaries(),
        r.cycle_single.summaries(),
    );
    let mut md = String::new();
    let _ = writeln!(
        md,
        "### vcc bench ipc-floor: the iceoryx2 calls of one vcc-rt cycle\n"
    );
    let _ = writeln!(md, "* machine: {}", machine_line(&machine));
    let _ = writeln!(md, "* real-time set-up: {}", rt_line(&rt));
    let _ = writeln!(
        md,
        "* producer thread (own node): joint states at 1 kHz, features every 33rd, commands \
         drained; {} joint states sent, {} commands received",
        r.joint_states_sent, r.commands_received
    );
    let _ = writeln!(
        md,
        "* two clock reads with nothing between (inside every figure): p50 {} us, p99 {} us\n",
        us(r.clock.p50),
        us(r.clock.p99)
    );
    let _ = writeln!(
        md,
        "cycle: after a sleep to a 1 ms deadline, subscribers drained as vcc-rt does; spin: the \
         same, busy-waiting to the deadline; warm: the same calls back to back; buffer 1, once: \
         after the sleep, buffer-1 subscribers received from once (no draining call).\n"
    );
    let _ = writeln!(
        md,
        "| call (us) | cycle: calls | p50 | p99 | spin: calls | p50 | p99 | warm: calls | p50 | p99 | buffer 1, once: calls | p50 | p99 |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (k, name) in CallStats::NAMES.iter().enumerate() {
        row(&mut md, name, [&cyc[k], &spin[k], &warm[k], &single[k]]);
    }
    out.write_all(md.as_bytes())?;
    let doc = json!({
        "kind": "ipc-floor",
        "machine": machine,
        "rt": rt,
        "config": {
            "cycles": opts.cycles,
            "warm_iterations": opts.warm_iterations,
            "period_ns": opts.period_ns,
            "joint_period_ns": opts.joint_period_ns,
            "features_every": opts.features_every,
        },
        "clock_pair_ns": r.clock,
        "cycle": summaries_json(&r.cycle),
        "spin": summaries_json(&r.spin),
        "warm": summaries_json(&r.warm),
        "cycle_buffer1_once": summaries_json(&r.cycle_single),
        "joint_states_sent": r.joint_states_sent,
        "commands_received": r.commands_received,
    });
    if let Some(p) = &args.json {
        write_file(p, &format!("{doc:#}\n"))?;
        writeln!(out, "wrote {}", p.display())?;
    }
    if let Some(p) = &args.markdown {
        write_file(p, &md)?;
        writeln!(out, "wrote {}", p.display())?;
    }
    Ok(())
}
