//! `vcc-tunnel bench`: one-way latency of `StereoFeatures` and `StereoImages` through the tunnel
//! beside local shared memory, in one run, with loss and the tunnel's CPU time per MB.
//!
//! The bench starts both ends as child processes (`vcc-tunnel run`), publishes `StereoFeatures`
//! and/or `StereoImages` (bgr8 of the chosen size, written in place) in the producing end's
//! domain, each at its fixed rate with `t_publish_ns` = the send time, and receives every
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
use vcc_ipc::msgs::images::{
    IMAGE_HEADER_BYTES, ImageHeader, ImagePublisher, ImageSubscriber, PixelFormat,
};
use vcc_ipc::msgs::{StereoFeatures, StereoImages};
use vcc_ipc::{Publisher, ServiceKind, Subscriber, Topic};

/// Settings of one bench run.
#[derive(Debug, Clone)]
pub struct BenchSettings {
    /// The tunnel configuration file (must carry the measured services from one producing end,
    /// clock `shared`).
    pub config: PathBuf,
    /// The `vcc-tunnel` executable that runs the ends.
    pub exe: PathBuf,
    /// `StereoFeatures` publication rate, Hz (0: not measured).
    pub features_hz: f64,
    /// `StereoImages` publication rate, Hz (0: not measured).
    pub images_hz: f64,
    /// Width of the published images, px (bgr8).
    pub image_width: u32,
    /// Height of the published images, px.
    pub image_height: u32,
    /// Measured window, s.
    pub duration_s: f64,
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

/// One measured service.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct LaneReport {
    /// The service key (`stereo_features`, `stereo_images`).
    pub service: String,
    /// Publication rate, Hz.
    pub rate_hz: f64,
    /// Samples published in the measured window.
    pub published: u64,
    /// Bytes of one sample as the tunnel carries it (the whole message type), B.
    pub payload_bytes: usize,
    /// Bytes of one sample in use (header and the pixels of both images), B.
    pub used_bytes: usize,
    /// The local shared-memory path.
    pub shm: PathStats,
    /// Through the tunnel.
    pub tunnel: PathStats,
}

/// The result of a bench run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct BenchReport {
    /// The measured services.
    pub lanes: Vec<LaneReport>,
    /// Image size, px (width, height; bgr8), if images were measured.
    pub image_size: Option<(u32, u32)>,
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
    /// `/proc/loadavg` (1, 5, 15 min) when the window started.
    pub load_avg: [f64; 3],
    /// CPUs available to this process.
    pub cpus: usize,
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

fn load_avg() -> [f64; 3] {
    let s = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let mut v = s
        .split_whitespace()
        .map(|x| x.parse::<f64>().unwrap_or(f64::NAN));
    [
        v.next().unwrap_or(f64::NAN),
        v.next().unwrap_or(f64::NAN),
        v.next().unwrap_or(f64::NAN),
    ]
}

fn histogram() -> Result<Histogram<u64>> {
    Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3).map_err(|e| TunnelError::Io {
        what: format!("histogram: {e}"),
        source: std::io::Error::other("histogram"),
    })
}

/// One service's publisher, its two subscribers (local and through the tunnel) and counters.
struct Lane {
    kind: ServiceKind,
    period: Duration,
    next: Instant,
    seq: u64,
    first: u64,
    published: u64,
    local_h: Histogram<u64>,
    remote_h: Histogram<u64>,
    ports: Ports,
}

enum Ports {
    Features {
        publisher: Publisher<StereoFeatures>,
        local: Subscriber<StereoFeatures>,
        remote: Subscriber<StereoFeatures>,
    },
    Images {
        publisher: ImagePublisher,
        local: ImageSubscriber,
        remote: ImageSubscriber,
        header: ImageHeader,
    },
}

impl Lane {
    fn publish(&mut self) -> Result<()> {
        self.seq += 1;
        let now = vcc_ipc::clock::monotonic_ns();
        match &self.ports {
            Ports::Features { publisher, .. } => {
                let m = StereoFeatures {
                    t_capture_ns: now,
                    t_publish_ns: now,
                    seq: self.seq,
                    frame_id: self.seq,
                    n_points: 4,
                    valid_mask: 0xf,
                    ..Default::default()
                };
                publisher.publish(&m)?;
            }
            Ports::Images {
                publisher, header, ..
            } => {
                let h = ImageHeader {
                    t_capture_ns: now,
                    t_publish_ns: 0,
                    seq: self.seq,
                    frame_id: self.seq,
                    ..*header
                };
                let seq = self.seq;
                publisher.publish_with(&h, |_, px| {
                    // One byte per row differs per frame: the pixels are not all zero.
                    for row in px.left.chunks_mut(h.stride().max(1)) {
                        if let Some(b) = row.first_mut() {
                            *b = seq as u8;
                        }
                    }
                })?;
            }
        }
        Ok(())
    }

    /// Receives everything pending on both subscribers; with `record`, the latencies of the
    /// samples of the measured window. Returns the samples that came through the tunnel.
    fn drain(&mut self, record: bool) -> Result<u64> {
        let first = self.first;
        let mut through = 0;
        let rec = |h: &mut Histogram<u64>, seq: u64, t_publish_ns: u64| {
            if record && seq >= first {
                let now = vcc_ipc::clock::monotonic_ns();
                let _ = h.record(now.saturating_sub(t_publish_ns).max(1));
            }
        };
        match &self.ports {
            Ports::Features { local, remote, .. } => {
                while let Some(r) = local.receive()? {
                    rec(&mut self.local_h, r.msg.seq, r.msg.t_publish_ns);
                }
                while let Some(r) = remote.receive()? {
                    rec(&mut self.remote_h, r.msg.seq, r.msg.t_publish_ns);
                    through += 1;
                }
            }
            Ports::Images { local, remote, .. } => {
                while let Some((s, t)) = local.receive_with(|h, _, _| (h.seq, h.t_publish_ns))? {
                    rec(&mut self.local_h, s, t);
                }
                while let Some((s, t)) = remote.receive_with(|h, _, _| (h.seq, h.t_publish_ns))? {
                    rec(&mut self.remote_h, s, t);
                    through += 1;
                }
            }
        }
        Ok(through)
    }

    fn report(&self) -> LaneReport {
        let (payload_bytes, used_bytes) = match &self.ports {
            Ports::Features { .. } => (
                core::mem::size_of::<StereoFeatures>(),
                core::mem::size_of::<StereoFeatures>(),
            ),
            Ports::Images { header, .. } => (
                core::mem::size_of::<StereoImages>(),
                IMAGE_HEADER_BYTES + 2 * header.image_bytes(),
            ),
        };
        LaneReport {
            service: self.kind.key().to_owned(),
            rate_hz: 1.0 / self.period.as_secs_f64(),
            published: self.published,
            payload_bytes,
            used_bytes,
            shm: stats(&self.local_h, self.published),
            tunnel: stats(&self.remote_h, self.published),
        }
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
    if !(s.duration_s > 0.0 && s.duration_s < 1e6) {
        return Err(TunnelError::ConfigValue {
            key: "--duration".into(),
            reason: format!("must be a positive number of seconds, got {}", s.duration_s),
        });
    }
    let mut wanted = Vec::new();
    for (kind, hz) in [
        (ServiceKind::StereoFeatures, s.features_hz),
        (ServiceKind::StereoImages, s.images_hz),
    ] {
        if hz == 0.0 {
            continue;
        }
        if !(hz > 0.0 && hz <= 100_000.0) {
            return Err(TunnelError::ConfigValue {
                key: format!("rate of {}", kind.key()),
                reason: format!("in (0, 100000] Hz, got {hz}"),
            });
        }
        wanted.push((kind, hz));
    }
    let mut producer: Option<String> = None;
    for (kind, _) in &wanted {
        let p = cfg
            .services
            .iter()
            .find(|(k, _)| k == kind)
            .map(|(_, e)| e.clone())
            .ok_or_else(|| TunnelError::ConfigValue {
                key: format!("services.{}", kind.key()),
                reason: "the bench measures it: it must be tunneled".into(),
            })?;
        if producer.as_ref().is_some_and(|q| *q != p) {
            return Err(TunnelError::ConfigValue {
                key: "services".into(),
                reason: "the measured services must be produced by the same end".into(),
            });
        }
        producer = Some(p);
    }
    let producer = producer.ok_or_else(|| TunnelError::ConfigValue {
        key: "--features-hz/--images-hz".into(),
        reason: "nothing to measure (both rates 0)".into(),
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
    let now = Instant::now();
    let mut lanes = Vec::new();
    for (kind, hz) in &wanted {
        let ports = match kind {
            ServiceKind::StereoImages => {
                let header = ImageHeader {
                    width: s.image_width,
                    height: s.image_height,
                    format: Some(PixelFormat::Bgr8),
                    ..Default::default()
                };
                header.check()?;
                let ta = Topic::<StereoImages>::open(&node_a, &da)?;
                let tb = Topic::<StereoImages>::open(&node_b, &db)?;
                Ports::Images {
                    publisher: ImagePublisher::new(&ta)?,
                    local: ImageSubscriber::new(&ta)?,
                    remote: ImageSubscriber::new(&tb)?,
                    header,
                }
            }
            _ => {
                let ta = Topic::<StereoFeatures>::open(&node_a, &da)?;
                let tb = Topic::<StereoFeatures>::open(&node_b, &db)?;
                Ports::Features {
                    publisher: ta.publisher()?,
                    local: ta.subscriber(None)?,
                    remote: tb.subscriber(None)?,
                }
            }
        };
        lanes.push(Lane {
            kind: *kind,
            period: Duration::from_secs_f64(1.0 / hz),
            next: now,
            seq: 0,
            first: u64::MAX,
            published: 0,
            local_h: histogram()?,
            remote_h: histogram()?,
            ports,
        });
    }

    let end_a = spawn_end(s, &producer)?;
    let end_b = spawn_end(s, &consumer)?;
    // Warm-up: every 50 ms until a sample of every lane made it through (both sessions
    // connected, the ends' ports up).
    let t0 = Instant::now();
    let mut through = vec![false; lanes.len()];
    while t0.elapsed() < Duration::from_secs(30) && through.iter().any(|t| !t) {
        for (l, t) in lanes.iter_mut().zip(&mut through) {
            l.publish()?;
            std::thread::sleep(Duration::from_millis(50));
            if l.drain(false)? > 0 {
                *t = true;
            }
        }
    }
    if let Some(l) = lanes.iter().zip(&through).find(|(_, t)| !**t) {
        return Err(TunnelError::Forward {
            service: l.0.kind,
            reason: format!(
                "nothing came through the tunnel within 30 s (logs in {})",
                s.log_dir.display()
            ),
        });
    }
    // Let the warm-up's stragglers arrive, then measure.
    std::thread::sleep(Duration::from_millis(300));
    for l in &mut lanes {
        l.drain(false)?;
        l.first = l.seq + 1;
    }
    let load = load_avg();
    let (cpu_a0, cpu_b0) = (cpu_seconds(end_a.0.id())?, cpu_seconds(end_b.0.id())?);
    let start = Instant::now();
    let stop = start + Duration::from_secs_f64(s.duration_s);
    for l in &mut lanes {
        l.next = start;
    }
    // One loop publishes every lane when due and polls all subscribers (both paths see the
    // same poll granularity, ~20 µs plus the time an image publication takes).
    loop {
        let now = Instant::now();
        if now >= stop {
            break;
        }
        for l in &mut lanes {
            if now >= l.next {
                l.publish()?;
                l.published += 1;
                l.next += l.period;
            }
        }
        for l in &mut lanes {
            l.drain(true)?;
        }
        std::thread::sleep(Duration::from_micros(20));
    }
    let window = start.elapsed().as_secs_f64();
    let drain_end = Instant::now() + Duration::from_secs(1);
    while Instant::now() < drain_end {
        for l in &mut lanes {
            l.drain(true)?;
        }
        std::thread::sleep(Duration::from_micros(20));
    }
    let (cpu_a1, cpu_b1) = (cpu_seconds(end_a.0.id())?, cpu_seconds(end_b.0.id())?);
    drop((end_a, end_b));
    let reports: Vec<LaneReport> = lanes.iter().map(Lane::report).collect();
    let mb = reports
        .iter()
        .map(|r| r.tunnel.received as f64 * r.payload_bytes as f64)
        .sum::<f64>()
        / 1e6;
    let cpu = (cpu_a1 - cpu_a0) + (cpu_b1 - cpu_b0);
    Ok(BenchReport {
        image_size: (s.images_hz > 0.0).then_some((s.image_width, s.image_height)),
        lanes: reports,
        cpu_producer_end_s: cpu_a1 - cpu_a0,
        cpu_consumer_end_s: cpu_b1 - cpu_b0,
        window_s: window,
        tunnel_mb: mb,
        cpu_s_per_mb: if mb > 0.0 { cpu / mb } else { f64::NAN },
        load_avg: load,
        cpus: std::thread::available_parallelism().map_or(0, |n| n.get()),
    })
}

/// The report as text lines.
pub fn format_report(r: &BenchReport, config: &Path) -> String {
    let row = |name: &str, p: &PathStats| {
        format!(
            "  {name:<20} received {:>7}  lost {:>5}  p50 {:>9.1} µs  p99 {:>9.1} µs  max {:>9.1} µs\n",
            p.received, p.lost, p.p50_us, p.p99_us, p.max_us
        )
    };
    let mut s = format!(
        "vcc-tunnel bench: config {}, {:.1} s window, load average {:.2} {:.2} {:.2} on {} CPUs\n",
        config.display(),
        r.window_s,
        r.load_avg[0],
        r.load_avg[1],
        r.load_avg[2],
        r.cpus
    );
    for l in &r.lanes {
        let size = match (l.service.as_str(), r.image_size) {
            ("stereo_images", Some((w, h))) => {
                format!(", {w}x{h} bgr8 ({} B in use)", l.used_bytes)
            }
            _ => String::new(),
        };
        s += &format!(
            "{}: {} published at {:.1} Hz, {} B per sample{size}\n",
            l.service, l.published, l.rate_hz, l.payload_bytes
        );
        s += &row("local shared memory", &l.shm);
        s += &row("through the tunnel", &l.tunnel);
    }
    s += &format!(
        "tunnel ends' CPU: producer end {:.3} s, consumer end {:.3} s over {:.1} s \
         ({:.1} % + {:.1} % of one core); {:.3} MB carried: {:.4} CPU-s per MB\n",
        r.cpu_producer_end_s,
        r.cpu_consumer_end_s,
        r.window_s,
        100.0 * r.cpu_producer_end_s / r.window_s,
        100.0 * r.cpu_consumer_end_s / r.window_s,
        r.tunnel_mb,
        r.cpu_s_per_mb,
    );
    s
}
