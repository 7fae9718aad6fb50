//! `vcc-tunnel bench`: one-way latency of `StereoFeatures` through the tunnel beside local
//! shared memory, in one run, with loss and the tunnel's CPU time per MB.
//!
//! The bench starts both ends as child processes (`vcc-tunnel run`), publishes `StereoFeatures`
//! in the producing end's domain at a fixed rate with `t_publish_ns` = now, and receives every
//! sample twice: with a subscriber in the same domain (shared memory) and with one in the other
//! end's domain (through both tunnel ends and Zenoh on the configured endpoints). Latency is
//! receive time minus `t_publish_ns` (one `CLOCK_MONOTONIC`: the bench runs on one machine, so
//! the configuration's `clock` must be `shared`). Both subscribers are polled by the same loop,
//! so the poll granularity adds the same to both columns. CPU is user + system time of the two
//! end processes (from `/proc/PID/stat`) over the measured window.

use crate::clock::ClockMode;
use crate::config::TunnelConfig;
use crate::error::{Result, TunnelError};
use hdrhistogram::Histogram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use vcc_ipc::msgs::StereoFeatures;
use vcc_ipc::{ServiceKind, Topic};

/// Settings of one bench run.
#[derive(Debug, Clone)]
pub struct BenchSettings {
    /// The tunnel configuration file (must carry `stereo_features`, clock `shared`).
    pub config: PathBuf,
    /// The `vcc-tunnel` executable that runs the ends.
    pub exe: PathBuf,
    /// Publication rate, Hz.
    pub rate_hz: f64,
    /// Measured samples.
    pub count: u64,
    /// Directory for the ends' logs.
    pub log_dir: PathBuf,
}

/// Latency percentiles of one path, µs.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct PathStats {
    /// Samples received.
    pub received: u64,
    /// Samples published but never received (by the end of the drain time).
    pub lost: u64,
    /// Median one-way latency, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// Maximum, µs.
    pub max_us: f64,
}

/// The result of a bench run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct BenchReport {
    /// Samples published in the measured window.
    pub published: u64,
    /// Rate, Hz.
    pub rate_hz: f64,
    /// Payload size, bytes.
    pub payload_bytes: usize,
    /// The local shared-memory path.
    pub shm: PathStats,
    /// Through the tunnel.
    pub tunnel: PathStats,
    /// CPU time (user + system) of the producing end over the window, s.
    pub cpu_producer_end_s: f64,
    /// CPU time of the consuming end, s.
    pub cpu_consumer_end_s: f64,
    /// The window, s.
    pub window_s: f64,
    /// Payload carried through the tunnel, MB (10^6 bytes).
    pub tunnel_mb: f64,
    /// CPU seconds of both ends per MB carried.
    pub cpu_s_per_mb: f64,
}

struct EndProc(Child);

impl Drop for EndProc {
    fn drop(&mut self) {
        if let Ok(pid) = i32::try_from(self.0.id()) {
            // SAFETY: kill(2) on our own child.
            unsafe { libc::kill(pid, libc::SIGTERM) };
        }
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(3) {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> TunnelError {
    let what = what.into();
    move |source| TunnelError::Io { what, source }
}

/// CPU time (user + system) of process `pid`, s.
pub fn cpu_seconds(pid: u32) -> Result<f64> {
    let path = format!("/proc/{pid}/stat");
    let s = std::fs::read_to_string(&path).map_err(io(path.clone()))?;
    // Fields after the command name (which is in parentheses and may contain spaces).
    let rest = s.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the line, 12 and 13 after the name.
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    Ok((tick(11) + tick(12)) / if hz > 0.0 { hz } else { 100.0 })
}

fn spawn_end(s: &BenchSettings, end: &str) -> Result<EndProc> {
    let log = s.log_dir.join(format!("tunnel-{end}.log"));
    let f = std::fs::File::create(&log).map_err(io(log.display().to_string()))?;
    let f2 = f.try_clone().map_err(io("log file"))?;
    let child = Command::new(&s.exe)
        .args(["run", "--config"])
        .arg(&s.config)
        .args(["--end", end])
        .stdin(Stdio::null())
        .stdout(f)
        .stderr(f2)
        .spawn()
        .map_err(io(format!("starting {}", s.exe.display())))?;
    Ok(EndProc(child))
}

fn stats(h: &Histogram<u64>, published: u64) -> PathStats {
    let us = |v: u64| v as f64 / 1e3;
    PathStats {
        received: h.len(),
        lost: published.saturating_sub(h.len()),
        p50_us: us(h.value_at_quantile(0.50)),
        p99_us: us(h.value_at_quantile(0.99)),
        max_us: us(h.max()),
    }
}

/// Runs the bench (module docs).
pub fn run(s: &BenchSettings) -> Result<BenchReport> {
    let cfg = TunnelConfig::load(&s.config)?;
    if cfg.clock != ClockMode::Shared {
        return Err(TunnelError::ConfigValue {
            key: "clock".into(),
            reason: "the bench compares time stamps of one clock: use clock = \"shared\"".into(),
        });
    }
    let producer = cfg
        .services
        .iter()
        .find(|(k, _)| *k == ServiceKind::StereoFeatures)
        .map(|(_, e)| e.clone())
        .ok_or_else(|| TunnelError::ConfigValue {
            key: "services.stereo_features".into(),
            reason: "the bench needs stereo_features in the tunnel".into(),
        })?;
    let consumer = cfg
        .ends
        .iter()
        .find(|e| e.name != producer)
        .map(|e| e.name.clone())
        .unwrap_or_default();
    let (pa, pb) = (cfg.plan(&producer)?, cfg.plan(&consumer)?);
    let (da, db) = (pa.end.domain()?, pb.end.domain()?);
    std::fs::create_dir_all(&s.log_dir).map_err(io(s.log_dir.display().to_string()))?;

    let (node_a, _) = vcc_ipc::create_node(&da, "vcc-tunnel-bench-a")?;
    let (node_b, _) = vcc_ipc::create_node(&db, "vcc-tunnel-bench-b")?;
    let topic_a = Topic::<StereoFeatures>::open(&node_a, &da)?;
    let publisher = topic_a.publisher()?;
    let local = topic_a.subscriber(None)?;
    let topic_b = Topic::<StereoFeatures>::open(&node_b, &db)?;
    let remote = topic_b.subscriber(None)?;

    let end_a = spawn_end(s, &producer)?;
    let end_b = spawn_end(s, &consumer)?;
    // Warm-up: until a sample makes it through (both sessions connected, the ends' ports up).
    let t0 = Instant::now();
    let mut seq = 0u64;
    let mut through = false;
    while t0.elapsed() < Duration::from_secs(30) && !through {
        seq += 1;
        let now = vcc_ipc::clock::monotonic_ns();
        let m = StereoFeatures {
            t_capture_ns: now,
            t_publish_ns: now,
            seq,
            frame_id: seq,
            ..Default::default()
        };
        publisher.publish(&m)?;
        std::thread::sleep(Duration::from_millis(20));
        while local.receive()?.is_some() {}
        while remote.receive()?.is_some() {
            through = true;
        }
    }
    if !through {
        return Err(TunnelError::Forward {
            service: ServiceKind::StereoFeatures,
            reason: format!(
                "nothing came through the tunnel within 30 s (logs in {})",
                s.log_dir.display()
            ),
        });
    }
    // Let the warm-up's stragglers arrive, then measure.
    std::thread::sleep(Duration::from_millis(200));
    while local.receive()?.is_some() {}
    while remote.receive()?.is_some() {}
    let first = seq + 1;
    let mut h_local =
        Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3).map_err(|e| TunnelError::Io {
            what: format!("histogram: {e}"),
            source: std::io::Error::other("histogram"),
        })?;
    let mut h_remote = h_local.clone();
    let (cpu_a0, cpu_b0) = (cpu_seconds(end_a.0.id())?, cpu_seconds(end_b.0.id())?);
    let period = Duration::from_secs_f64(1.0 / s.rate_hz);
    let start = Instant::now();
    let mut record = |h: &mut Histogram<u64>, m: &StereoFeatures| {
        if m.seq >= first {
            let now = vcc_ipc::clock::monotonic_ns();
            let _ = h.record(now.saturating_sub(m.t_publish_ns).max(1));
        }
    };
    let drain_until = |deadline: Instant,
                       h_local: &mut Histogram<u64>,
                       h_remote: &mut Histogram<u64>,
                       record: &mut dyn FnMut(&mut Histogram<u64>, &StereoFeatures)|
     -> Result<()> {
        loop {
            while let Some(r) = local.receive()? {
                record(h_local, &r.msg);
            }
            while let Some(r) = remote.receive()? {
                record(h_remote, &r.msg);
            }
            if Instant::now() >= deadline {
                return Ok(());
            }
            std::thread::sleep(Duration::from_micros(20));
        }
    };
    for i in 0..s.count {
        seq += 1;
        let now = vcc_ipc::clock::monotonic_ns();
        let m = StereoFeatures {
            t_capture_ns: now,
            t_publish_ns: now,
            seq,
            frame_id: seq,
            n_points: 4,
            valid_mask: 0xf,
            ..Default::default()
        };
        publisher.publish(&m)?;
        let next = start + period.mul_f64((i + 1) as f64);
        drain_until(next, &mut h_local, &mut h_remote, &mut record)?;
    }
    let window = start.elapsed().as_secs_f64();
    drain_until(
        Instant::now() + Duration::from_millis(500),
        &mut h_local,
        &mut h_remote,
        &mut record,
    )?;
    let (cpu_a1, cpu_b1) = (cpu_seconds(end_a.0.id())?, cpu_seconds(end_b.0.id())?);
    drop((end_a, end_b));
    let payload = core::mem::size_of::<StereoFeatures>();
    let tunnel = stats(&h_remote, s.count);
    let mb = (tunnel.received as f64) * payload as f64 / 1e6;
    let cpu = (cpu_a1 - cpu_a0) + (cpu_b1 - cpu_b0);
    Ok(BenchReport {
        published: s.count,
        rate_hz: s.rate_hz,
        payload_bytes: payload,
        shm: stats(&h_local, s.count),
        tunnel,
        cpu_producer_end_s: cpu_a1 - cpu_a0,
        cpu_consumer_end_s: cpu_b1 - cpu_b0,
        window_s: window,
        tunnel_mb: mb,
        cpu_s_per_mb: if mb > 0.0 { cpu / mb } else { f64::NAN },
    })
}

/// The report as text lines.
pub fn format_report(r: &BenchReport, config: &Path) -> String {
    let row = |name: &str, p: &PathStats| {
        format!(
            "{name:<22} received {:>7}  lost {:>5}  p50 {:>9.1} µs  p99 {:>9.1} µs  max {:>9.1} µs\n",
            p.received, p.lost, p.p50_us, p.p99_us, p.max_us
        )
    };
    format!(
        "vcc-tunnel bench: {} StereoFeatures ({} B) at {} Hz, config {}\n{}{}\
         tunnel ends' CPU: producer end {:.3} s, consumer end {:.3} s over {:.1} s \
         ({:.1} % + {:.1} % of one core); {:.3} MB carried: {:.1} CPU-s per MB\n",
        r.published,
        r.payload_bytes,
        r.rate_hz,
        config.display(),
        row("local shared memory", &r.shm),
        row("through the tunnel", &r.tunnel),
        r.cpu_producer_end_s,
        r.cpu_consumer_end_s,
        r.window_s,
        100.0 * r.cpu_producer_end_s / r.window_s,
        100.0 * r.cpu_consumer_end_s / r.window_s,
        r.tunnel_mb,
        r.cpu_s_per_mb,
    )
}
