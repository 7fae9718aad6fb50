//! `vcc-tunnel`: one end of the vcc-servo tunnel over Zenoh (`run`), the configuration check
//! (`check`) and the latency measurement (`bench`). See the crate docs and README.md §Tunnel.

use clap::{Parser, Subcommand};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;
use vcc_tunnel::bench::{self, BenchSettings};
use vcc_tunnel::end::Direction;
use vcc_tunnel::{End, TunnelConfig, TunnelError};

/// Chosen vcc-servo services between two iceoryx2 domains (hosts) over Zenoh.
#[derive(Debug, Parser)]
#[command(name = "vcc-tunnel", version)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Runs one end until SIGINT/SIGTERM (or --duration).
    Run {
        /// The tunnel configuration (TOML; the same file at both ends).
        #[arg(long, value_name = "FILE")]
        config: PathBuf,
        /// Which end this process is (a [ends.NAME] table of the configuration).
        #[arg(long, value_name = "NAME")]
        end: String,
        /// Stop after this many seconds.
        #[arg(long, value_name = "S")]
        duration: Option<f64>,
        /// Seconds between counter reports (0: none).
        #[arg(long, default_value_t = 5.0, value_name = "S")]
        report: f64,
    },
    /// Checks the configuration and prints what each end forwards.
    Check {
        /// The tunnel configuration.
        #[arg(long, value_name = "FILE")]
        config: PathBuf,
    },
    /// Measures StereoFeatures and/or StereoImages latency through the tunnel beside local
    /// shared memory, in one run (starts both ends itself; needs nothing else running in the two
    /// domains).
    Bench {
        /// The tunnel configuration (the measured services tunneled, clock = "shared").
        #[arg(long, value_name = "FILE")]
        config: PathBuf,
        /// StereoFeatures rate, Hz (0: not measured).
        #[arg(long, default_value_t = 100.0, value_name = "HZ")]
        features_hz: f64,
        /// StereoImages rate, Hz (0: not measured).
        #[arg(long, default_value_t = 0.0, value_name = "HZ")]
        images_hz: f64,
        /// Image size, px (bgr8), WIDTHxHEIGHT.
        #[arg(long, default_value = "640x480", value_name = "WxH")]
        image_size: String,
        /// Measured window, s.
        #[arg(long, default_value_t = 20.0, value_name = "S")]
        duration: f64,
        /// Also write the report as JSON.
        #[arg(long, value_name = "FILE")]
        json: Option<PathBuf>,
    },
}

fn secs(what: &str, v: f64) -> Result<Option<Duration>, TunnelError> {
    if v == 0.0 {
        return Ok(None);
    }
    if !(v > 0.0 && v.is_finite() && v < 1e9) {
        return Err(TunnelError::ConfigValue {
            key: what.to_owned(),
            reason: format!("must be a positive number of seconds, got {v}"),
        });
    }
    Ok(Some(Duration::from_secs_f64(v)))
}

fn describe(cfg: &TunnelConfig, out: &mut dyn Write) -> std::io::Result<()> {
    writeln!(out, "clock {:?}, poll {} µs", cfg.clock, cfg.poll_us)?;
    for e in &cfg.ends {
        let plan = cfg
            .plan(&e.name)
            .map_err(|e| std::io::Error::other(e.to_string()))?;
        let keys =
            |v: &[vcc_ipc::ServiceKind]| v.iter().map(|k| k.key()).collect::<Vec<_>>().join(", ");
        writeln!(
            out,
            "end `{}`: domain `{}`{}, listen {:?}, connect {:?}; sends [{}], receives [{}]",
            e.name,
            e.domain,
            e.iceoryx2_prefix
                .as_ref()
                .map_or(String::new(), |p| format!(" (iceoryx2 prefix {p})")),
            e.listen,
            e.connect,
            keys(&plan.outbound),
            keys(&plan.inbound)
        )?;
    }
    Ok(())
}

fn run(cli: Cli) -> Result<(), TunnelError> {
    let mut out = std::io::stdout();
    let ioerr = |source: std::io::Error| TunnelError::Io {
        what: "stdout".into(),
        source,
    };
    match cli.cmd {
        Cmd::Run {
            config,
            end,
            duration,
            report,
        } => {
            let cfg = TunnelConfig::load(&config)?;
            let duration = duration
                .map(|d| secs("--duration", d))
                .transpose()?
                .flatten();
            let report_every = secs("--report", report)?;
            let mut e = End::open(&cfg, &end)?;
            let p = e.plan();
            writeln!(
                out,
                "vcc-tunnel: end `{end}` up: domain `{}`, sends [{}], receives [{}]",
                e.domain().name(),
                p.outbound
                    .iter()
                    .map(|k| k.key())
                    .collect::<Vec<_>>()
                    .join(", "),
                p.inbound
                    .iter()
                    .map(|k| k.key())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
            .map_err(ioerr)?;
            e.run(duration, report_every, |e| {
                let parts: Vec<String> = e
                    .stats()
                    .iter()
                    .map(|(k, d, s)| {
                        let arrow = if *d == Direction::Outbound {
                            "->"
                        } else {
                            "<-"
                        };
                        format!(
                            "{}{arrow} {} ({} B, {} refused)",
                            k.key(),
                            s.samples,
                            s.bytes,
                            s.refused
                        )
                    })
                    .collect();
                println!("vcc-tunnel: {}", parts.join(", "));
            })?;
            writeln!(out, "vcc-tunnel: end `{end}` stopped").map_err(ioerr)?;
        }
        Cmd::Check { config } => {
            let cfg = TunnelConfig::load(&config)?;
            describe(&cfg, &mut out).map_err(ioerr)?;
        }
        Cmd::Bench {
            config,
            features_hz,
            images_hz,
            image_size,
            duration,
            json,
        } => {
            let bad_size = || TunnelError::ConfigValue {
                key: "--image-size".into(),
                reason: format!("WIDTHxHEIGHT in px, e.g. 640x480, got `{image_size}`"),
            };
            let (w, h) = image_size.split_once('x').ok_or_else(bad_size)?;
            let (image_width, image_height) = (
                w.parse::<u32>().map_err(|_| bad_size())?,
                h.parse::<u32>().map_err(|_| bad_size())?,
            );
            let exe = std::env::current_exe().map_err(|source| TunnelError::Io {
                what: "current executable".into(),
                source,
            })?;
            let s = BenchSettings {
                config: config.clone(),
                exe,
                features_hz,
                images_hz,
                image_width,
                image_height,
                duration_s: duration,
                log_dir: std::env::temp_dir()
                    .join(format!("vcc-tunnel-bench-{}", std::process::id())),
            };
            let r = bench::run(&s)?;
            write!(out, "{}", bench::format_report(&r, &config)).map_err(ioerr)?;
            if let Some(p) = json {
                let text = serde_json::to_string_pretty(&r).map_err(|e| TunnelError::Io {
                    what: "json".into(),
                    source: std::io::Error::other(e),
                })?;
                std::fs::write(&p, text).map_err(|source| TunnelError::Io {
                    what: p.display().to_string(),
                    source,
                })?;
            }
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(
            e @ (TunnelError::ConfigRead { .. }
            | TunnelError::ConfigSyntax(_)
            | TunnelError::ConfigValue { .. }
            | TunnelError::UnknownEnd(_)
            | TunnelError::ZenohConfig { .. }),
        ) => {
            eprintln!("vcc-tunnel: {e}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("vcc-tunnel: {e}");
            ExitCode::FAILURE
        }
    }
}
