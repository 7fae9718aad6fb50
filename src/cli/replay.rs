//! `vcc replay FILE.csv|FILE.mcap`: publishes recorded [`StereoFeatures`] and [`JointState`]
//! streams at their recorded times. The CSV format is the one `vcc listen --record` writes
//! ([`CSV_HEADER`]); the MCAP format the one `vcc record` writes ([`super::record`]).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use clap::Args;
use vcc_ipc::Message;
use vcc_ipc::clock::monotonic_ns;
use vcc_ipc::msgs::{JOINTS, JointState, MAX_POINTS, StereoFeatures};

use super::Failure;
use super::ipc_common::{self, DomainArg, ipc, sleep_until};

/// Long help of `vcc replay`.
pub const LONG_ABOUT: &str = "\
Publishes recorded stereo-feature and joint-state streams at their recorded times (iceoryx2).

FILE.csv has one row per sample, in the format `vcc listen --record` writes. The header is \
`stream,t_ns,t_publish_ns,seq,frame_id,n_points,valid_mask,lu0,lv0..lu7,lv7,ru0,rv0..ru7,rv7,\
q0..q5,qdot0..qdot5,tau0..tau5,last_command_seq,mode`; `stream` is `features` (t_ns = capture \
time; the joint columns empty) or `joint_state` (t_ns = sample time; the feature columns \
empty). Times are ns on CLOCK_MONOTONIC of the recording machine, pixels px, angles rad, speeds \
rad/s, torques N m.

Rows are published in order of their publication time (features: t_publish_ns, joint states: \
t_ns), the first one at once, the others at their recorded offsets divided by --speed. Every \
timestamp is shifted to the replay clock (the capture-to-publish latency is kept) unless \
--keep-times is given; sequence numbers and content are published as recorded. Publishers are \
created only for the streams in the file. Stops at the end of the file or on SIGINT/SIGTERM.

FILE.mcap (by extension; anything else is read as CSV) is a `vcc record` recording: its \
messages with schema `vcc.StereoFeatures.v1` and `vcc.JointState.v3` or `v2` (whatever their topic or \
domain) are replayed exactly as the CSV rows, the other channels (commands, status, ...) are \
counted and skipped. A joint state's lease_session is published as 0, as from a CSV file (it \
names a controller session of the recording, which a fresh controller would otherwise take \
for another controller holding the robot).";

/// The CSV header shared with `vcc listen --record`.
pub static CSV_HEADER: std::sync::LazyLock<Vec<String>> = std::sync::LazyLock::new(|| {
    let mut h: Vec<String> = [
        "stream",
        "t_ns",
        "t_publish_ns",
        "seq",
        "frame_id",
        "n_points",
        "valid_mask",
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    for side in ["l", "r"] {
        for i in 0..MAX_POINTS {
            h.push(format!("{side}u{i}"));
            h.push(format!("{side}v{i}"));
        }
    }
    for name in ["q", "qdot", "tau"] {
        for j in 0..JOINTS {
            h.push(format!("{name}{j}"));
        }
    }
    h.push("last_command_seq".into());
    h.push("mode".into());
    h
});

/// Arguments of `vcc replay`.
#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// The recording: CSV (`vcc listen --record`) or MCAP (`vcc record`), by extension.
    #[arg(value_name = "FILE.csv|FILE.mcap")]
    file: PathBuf,
    #[command(flatten)]
    domain: DomainArg,
    /// Playback speed factor (2 = twice as fast).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Publish the recorded timestamps unchanged (consumers will find them old).
    #[arg(long)]
    keep_times: bool,
}

/// The node name of `vcc replay`.
pub const NODE_NAME: &str = "vcc-replay";

/// One recorded sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Row {
    /// A stereo-feature sample.
    Features(StereoFeatures),
    /// A joint-state sample.
    JointState(JointState),
}

impl Row {
    /// Its recorded publication time, ns.
    pub fn publish_ns(&self) -> u64 {
        match self {
            Row::Features(f) => f.t_publish_ns,
            Row::JointState(j) => j.t_ns,
        }
    }
}

/// Writes the CSV header.
pub fn write_header<W: Write>(w: &mut csv::Writer<W>) -> csv::Result<()> {
    w.write_record(CSV_HEADER.iter())
}

/// Writes one row.
pub fn write_row<W: Write>(w: &mut csv::Writer<W>, row: &Row) -> csv::Result<()> {
    let n = CSV_HEADER.len();
    let mut rec: Vec<String> = vec![String::new(); n];
    match row {
        Row::Features(f) => {
            rec[0] = "features".into();
            rec[1] = f.t_capture_ns.to_string();
            rec[2] = f.t_publish_ns.to_string();
            rec[3] = f.seq.to_string();
            rec[4] = f.frame_id.to_string();
            rec[5] = f.n_points.to_string();
            rec[6] = f.valid_mask.to_string();
            let mut k = 7;
            for side in [&f.left, &f.right] {
                for p in side.iter() {
                    rec[k] = p[0].to_string();
                    rec[k + 1] = p[1].to_string();
                    k += 2;
                }
            }
        }
        Row::JointState(j) => {
            rec[0] = "joint_state".into();
            rec[1] = j.t_ns.to_string();
            rec[3] = j.seq.to_string();
            let mut k = 7 + 4 * MAX_POINTS;
            // The CSV format has six joints (a 7-joint arm's recording: `vcc record`, MCAP).
            for v in [&j.q, &j.qdot, &j.tau] {
                for x in v.iter().take(JOINTS) {
                    rec[k] = x.to_string();
                    k += 1;
                }
            }
            rec[k] = j.last_command_seq.to_string();
            rec[k + 1] = j.mode.to_string();
        }
    }
    w.write_record(&rec)
}

fn field<T: std::str::FromStr>(rec: &csv::StringRecord, i: usize, line: u64) -> Result<T, String>
where
    T::Err: std::fmt::Display,
{
    let name = CSV_HEADER.get(i).map_or("?", |s| s.as_str());
    let s = rec.get(i).unwrap_or("");
    s.trim()
        .parse::<T>()
        .map_err(|e| format!("line {line}, column `{name}`: `{s}`: {e}"))
}

/// Reads a recording; errors name the line and the column.
pub fn read_rows(path: &Path) -> Result<Vec<Row>, String> {
    let mut rd = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_path(path)
        .map_err(|e| format!("cannot read `{}`: {e}", path.display()))?;
    let header = rd
        .headers()
        .map_err(|e| format!("`{}`: {e}", path.display()))?
        .clone();
    if header.iter().ne(CSV_HEADER.iter().map(|s| s.as_str())) {
        return Err(format!(
            "`{}`: the header is not the `vcc listen --record` header (see `vcc replay --help`)",
            path.display()
        ));
    }
    let mut rows = Vec::new();
    for (k, rec) in rd.records().enumerate() {
        let line = k as u64 + 2;
        let rec = rec.map_err(|e| format!("line {line}: {e}"))?;
        match rec.get(0) {
            Some("features") => {
                let mut f = StereoFeatures {
                    t_capture_ns: field(&rec, 1, line)?,
                    t_publish_ns: field(&rec, 2, line)?,
                    seq: field(&rec, 3, line)?,
                    frame_id: field(&rec, 4, line)?,
                    n_points: field(&rec, 5, line)?,
                    valid_mask: field(&rec, 6, line)?,
                    ..StereoFeatures::default()
                };
                let mut c = 7;
                for i in 0..MAX_POINTS {
                    f.left[i] = [field(&rec, c, line)?, field(&rec, c + 1, line)?];
                    c += 2;
                }
                for i in 0..MAX_POINTS {
                    f.right[i] = [field(&rec, c, line)?, field(&rec, c + 1, line)?];
                    c += 2;
                }
                rows.push(Row::Features(f));
            }
            Some("joint_state") => {
                let mut j = JointState {
                    t_ns: field(&rec, 1, line)?,
                    seq: field(&rec, 3, line)?,
                    joints: JOINTS as u32,
                    ..JointState::default()
                };
                let mut c = 7 + 4 * MAX_POINTS;
                for v in [&mut j.q, &mut j.qdot, &mut j.tau] {
                    for x in v.iter_mut().take(JOINTS) {
                        *x = field(&rec, c, line)?;
                        c += 1;
                    }
                }
                j.last_command_seq = field(&rec, c, line)?;
                j.mode = field(&rec, c + 1, line)?;
                rows.push(Row::JointState(j));
            }
            other => {
                return Err(format!(
                    "line {line}, column `stream`: `{}`: expected `features` or `joint_state`",
                    other.unwrap_or("")
                ));
            }
        }
    }
    rows.sort_by_key(Row::publish_ns);
    Ok(rows)
}

/// Whether `path` is read as MCAP (extension `mcap`, any case).
pub fn is_mcap(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// Reads a CSV or (by extension) MCAP recording, sorted by publication time; for MCAP, says
/// which channels are skipped and clears the joint states' lease session (see the long help).
fn read_any(path: &Path, out: &mut dyn Write) -> Result<Vec<Row>, Failure> {
    if !is_mcap(path) {
        return read_rows(path).map_err(|e| Failure::usage(anyhow::anyhow!(e)));
    }
    let c = super::record::read_mcap(path).map_err(|e| Failure::usage(anyhow::anyhow!(e)))?;
    if !c.skipped.is_empty() {
        let s: Vec<String> = c
            .skipped
            .iter()
            .map(|(k, n)| format!("{k} ({n})"))
            .collect();
        writeln!(out, "replay: not replayed: {}", s.join(", "))?;
    }
    let mut rows = c.rows;
    for r in &mut rows {
        if let Row::JointState(j) = r {
            j.lease_session = 0;
        }
    }
    rows.sort_by_key(Row::publish_ns);
    Ok(rows)
}

/// Runs `vcc replay`.
pub fn run(args: &ReplayArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let domain = args.domain.resolve()?;
    if !(args.speed > 0.0 && args.speed.is_finite()) {
        return Err(Failure::usage(anyhow::anyhow!(
            "--speed: must be > 0, got {}",
            args.speed
        )));
    }
    let rows = read_any(&args.file, out)?;
    let has_f = rows.iter().any(|r| matches!(r, Row::Features(_)));
    let has_j = rows.iter().any(|r| matches!(r, Row::JointState(_)));
    let node = ipc_common::start_node(&domain, NODE_NAME)?;
    let f_pub = if has_f {
        let t = ipc_common::open::<StereoFeatures>(&node, &domain)?;
        Some((t.publisher().map_err(ipc)?, t))
    } else {
        None
    };
    let j_pub = if has_j {
        let t = ipc_common::open::<JointState>(&node, &domain)?;
        Some((t.publisher().map_err(ipc)?, t))
    } else {
        None
    };
    writeln!(
        out,
        "replay: {} rows from `{}` on {}{}",
        rows.len(),
        args.file.display(),
        if has_f {
            domain.service_name_string(StereoFeatures::SERVICE)
        } else {
            String::new()
        },
        if has_j {
            format!(" {}", domain.service_name_string(JointState::SERVICE))
        } else {
            String::new()
        }
    )?;
    out.flush()?;

    let Some(t0) = rows.first().map(Row::publish_ns) else {
        writeln!(out, "replay: nothing to publish")?;
        return Ok(());
    };
    let start = Instant::now();
    let start_ns = monotonic_ns();
    let (mut nf, mut nj) = (0u64, 0u64);
    let mut stopped = false;
    for row in &rows {
        let offset = (row.publish_ns().saturating_sub(t0)) as f64 / args.speed;
        let due = start + Duration::from_secs_f64(offset / 1e9);
        if !sleep_until(&node, due)? {
            stopped = true;
            break;
        }
        let new_t = |old: u64| -> u64 {
            if args.keep_times {
                old
            } else {
                start_ns + ((old.saturating_sub(t0)) as f64 / args.speed) as u64
            }
        };
        match row {
            Row::Features(f) => {
                let mut f = *f;
                if !args.keep_times {
                    let lat = f.t_publish_ns.saturating_sub(f.t_capture_ns);
                    f.t_publish_ns = new_t(f.t_publish_ns).max(monotonic_ns());
                    f.t_capture_ns = f.t_publish_ns.saturating_sub(lat);
                }
                if let Some((p, _)) = &f_pub {
                    p.publish(&f).map_err(ipc)?;
                    nf += 1;
                }
            }
            Row::JointState(j) => {
                let mut j = *j;
                if !args.keep_times {
                    j.t_ns = new_t(j.t_ns).max(monotonic_ns());
                }
                if let Some((p, _)) = &j_pub {
                    p.publish(&j).map_err(ipc)?;
                    nj += 1;
                }
            }
        }
    }
    writeln!(
        out,
        "replay: published {nf} features and {nj} joint states{}",
        if stopped { " (stopped by signal)" } else { "" }
    )?;
    Ok(())
}
