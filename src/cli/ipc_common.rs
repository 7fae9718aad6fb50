//! Plumbing shared by the inter-process subcommands (`sim-robot`, `sim-camera`, `replay`,
//! `listen`): the `--domain` option, node start-up with dead-node clean-up, fixed-rate ticks
//! that stop on SIGINT/SIGTERM.

use std::time::{Duration, Instant};

use clap::Args;
use vcc_ipc::{Domain, IpcError, IpcNode, Message, Topic};

use super::Failure;

/// The `--domain` option.
#[derive(Debug, Clone, Args)]
pub struct DomainArg {
    /// Deployment domain: service names are `<domain>/camera/stereo_features` etc.; a domain
    /// other than `vcc` also gets its own iceoryx2 file prefix (`vcc_<domain>_`), so nodes and
    /// shared memory of different domains never meet. 1-48 characters of [A-Za-z0-9-].
    #[arg(long, value_name = "NAME", default_value = Domain::DEFAULT)]
    pub domain: String,
}

impl DomainArg {
    /// The validated domain; a bad name is a usage error.
    pub fn resolve(&self) -> Result<Domain, Failure> {
        Domain::new(&self.domain).map_err(|e| Failure::usage(anyhow::anyhow!("--domain: {e}")))
    }
}

/// An IPC failure (exit code 1).
pub fn ipc(e: IpcError) -> Failure {
    Failure::other(anyhow::Error::new(e))
}

/// Creates the process's node after removing the stale resources of dead nodes of the domain;
/// reports both on standard error.
pub fn start_node(domain: &Domain, name: &str) -> Result<IpcNode, Failure> {
    let (node, report) = vcc_ipc::create_node(domain, name).map_err(ipc)?;
    eprintln!(
        "{name}: domain `{}`; removed the resources of {} dead node(s){}",
        domain.name(),
        report.removed,
        if report.failed > 0 {
            format!(" ({} could not be removed)", report.failed)
        } else {
            String::new()
        }
    );
    Ok(node)
}

/// Opens `M`'s service with the shared QoS.
pub fn open<M: Message>(node: &IpcNode, domain: &Domain) -> Result<Topic<M>, Failure> {
    Topic::<M>::open(node, domain).map_err(ipc)
}

/// A drift-free fixed-rate schedule: tick `k` is due at `start + k period`. A tick more than one
/// period late re-phases the schedule (the missed ticks are counted, not run).
#[derive(Debug)]
pub struct Ticker {
    origin: Instant,
    start: Instant,
    period: Duration,
    k: u64,
    /// Ticks skipped by re-phasing.
    pub missed: u64,
}

impl Ticker {
    /// A schedule starting now.
    pub fn new(period: Duration) -> Self {
        let now = Instant::now();
        Self {
            origin: now,
            start: now,
            period,
            k: 0,
            missed: 0,
        }
    }

    /// Time since the schedule was created.
    pub fn elapsed(&self) -> Duration {
        self.origin.elapsed()
    }

    /// Sleeps until the next tick is due. `Ok(false)` if SIGINT/SIGTERM arrived (the caller
    /// stops and drops its ports and node, which removes its resources).
    pub fn wait(&mut self, node: &IpcNode) -> Result<bool, Failure> {
        self.k += 1;
        let mut due = self.start
            + self
                .period
                .saturating_mul(u32::try_from(self.k).unwrap_or(0));
        let now = Instant::now();
        if now > due + self.period {
            let behind = (now - due).as_nanos() / self.period.as_nanos().max(1);
            let behind = u64::try_from(behind).unwrap_or(u64::MAX);
            self.missed += behind;
            self.start = now;
            self.k = 0;
            due = now;
        }
        sleep_until(node, due)
    }
}

/// Sleeps until `t`; `Ok(false)` if SIGINT/SIGTERM arrived.
pub fn sleep_until(node: &IpcNode, t: Instant) -> Result<bool, Failure> {
    let d = t.saturating_duration_since(Instant::now());
    match vcc_ipc::node::wait(node, d) {
        Ok(()) => Ok(true),
        Err(IpcError::TerminationRequested(_)) => Ok(false),
        Err(e) => Err(ipc(e)),
    }
}

/// `--duration` in seconds to an optional deadline (0 = none).
pub fn deadline(duration_s: f64) -> Option<Instant> {
    (duration_s > 0.0).then(|| Instant::now() + Duration::from_secs_f64(duration_s))
}

/// Checks a rate argument (Hz): finite and in (0, 100 kHz].
pub fn period_of(rate_hz: f64, what: &str) -> Result<Duration, Failure> {
    if !(rate_hz > 0.0 && rate_hz <= 100_000.0) {
        return Err(Failure::usage(anyhow::anyhow!(
            "{what}: must be in (0, 100000] Hz, got {rate_hz}"
        )));
    }
    Ok(Duration::from_secs_f64(1.0 / rate_hz))
}
