//! The iceoryx2 cost floor of the vcc-rt cycle (issue 11): exactly the iceoryx2 calls one cycle
//! makes ([`crate::ports::CyclePorts::poll_some`] and [`crate::ports::CyclePorts::publish`]), timed
//! call by call, in the cycle's conditions and warm.
//!
//! A producer thread with a node of its own stands in for `vcc sim-robot` and `vcc sim-camera`: it
//! publishes a [`JointState`] every `joint_period_ns` (1 kHz), a [`StereoFeatures`] every
//! `features_every` joint states (30 Hz at 33) on absolute `CLOCK_MONOTONIC` deadlines, and
//! drains the [`JointCommand`] service as the robot does. Nobody publishes a [`Target`] (as in
//! `vcc demo` without `--track`). The calling thread then measures, in two modes:
//!
//! * **cycle**: sleep to an absolute 1 ms deadline (`clock_nanosleep`, as `vcc rt` with
//!   `loop.spin_us = 0`), then the cycle's calls: `receive` on the joint-state subscriber until
//!   it is empty (the first call returns the waiting sample, the second finds the buffer empty),
//!   the same on the features subscriber, one `receive` on the target subscriber (`target_every`
//!   = 1: the worst cycle) and the publish of a `JointCommand` (`loan_uninit`, write, `send`);
//! * **spin**: as *cycle*, busy-waiting to each deadline instead of sleeping (`loop.spin_us` of
//!   a whole period: the core stays in the process, the producer's writes still arrive from
//!   another core);
//! * **warm**: the same calls back to back, no sleep (caches and branch predictors warm);
//! * **buffer 1, once**: as *cycle*, with joint-state and feature subscribers of buffer size 1
//!   received from once per cycle (no draining call): the cheaper legal sequence when only the
//!   newest sample counts (with the services' `safe_overflow` a buffer of one holds the newest).
//!
//! Each call is timed with `CLOCK_MONOTONIC` around it; [`FloorReport::clock`] is the cost of
//! one such pair of clock reads with nothing between (part of every figure). The ports are the
//! project's ([`vcc_ipc::Topic`], the services' QoS of [`vcc_ipc::qos`]), in a domain of their
//! own (`floor-<pid>`). Wall-clock figures depend on the machine and its load: report them with
//! the load, never assert them in tests.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use vcc_ipc::clock::monotonic_ns;
use vcc_ipc::msgs::{JointCommand, JointState, StereoFeatures, Target};
use vcc_ipc::{Domain, IpcError, Message, Subscriber, Topic};

use crate::bench::{Summary, new_histogram, summarize};
use crate::os;

/// What to measure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FloorOptions {
    /// Cycles of the sleeping mode (one per `period_ns`).
    pub cycles: u64,
    /// Iterations of the warm mode.
    pub warm_iterations: u64,
    /// Period of the measuring loop, ns (1 ms: vcc-rt at 1 kHz).
    pub period_ns: u64,
    /// Period of the producer's joint states, ns (1 ms: `vcc sim-robot`).
    pub joint_period_ns: u64,
    /// The producer publishes features every this many joint states (33: 30 Hz).
    pub features_every: u32,
    /// Unrecorded cycles before each mode.
    pub warmup: u64,
}

impl Default for FloorOptions {
    fn default() -> Self {
        Self {
            cycles: 5_000,
            warm_iterations: 200_000,
            period_ns: 1_000_000,
            joint_period_ns: 1_000_000,
            features_every: 33,
            warmup: 200,
        }
    }
}

/// The timed calls, in the order of [`CallStats::NAMES`].
#[derive(Debug, Clone)]
pub struct CallStats {
    /// One histogram per call kind, ns.
    pub calls: [Histogram<u64>; 9],
}

impl CallStats {
    /// The call kinds: `receive` returning the waiting joint state; `receive` on the joint-state
    /// subscriber finding it empty with no sample taken before in this cycle; the draining
    /// `receive` after a taken joint state (it finds the buffer empty); the same three for the
    /// features; the target `receive` (empty, no publisher); the command publish; the sum of one
    /// cycle's calls (first receive to the end of the publish, clock reads included).
    pub const NAMES: [&'static str; 9] = [
        "joint state: receive, sample waiting",
        "joint state: receive, empty",
        "joint state: draining receive after a sample",
        "features: receive, sample waiting",
        "features: receive, empty",
        "features: draining receive after a sample",
        "target: receive, empty",
        "command: publish (loan_uninit + write + send)",
        "sum of one cycle's calls",
    ];

    fn new() -> Self {
        Self {
            calls: std::array::from_fn(|_| new_histogram()),
        }
    }

    /// Summaries in the order of [`CallStats::NAMES`].
    pub fn summaries(&self) -> [Summary; 9] {
        std::array::from_fn(|k| summarize(&self.calls[k]))
    }
}

/// The result of [`measure_floor`].
#[derive(Debug, Clone)]
pub struct FloorReport {
    /// The sleeping mode (the cycle's conditions).
    pub cycle: CallStats,
    /// The spinning mode: as the sleeping one, busy-waiting to each deadline instead of sleeping
    /// (`loop.spin_us` = the whole period: the core never leaves the process).
    pub spin: CallStats,
    /// The warm mode (back to back).
    pub warm: CallStats,
    /// The sleeping mode with buffer-1 joint-state and feature subscribers received from once
    /// per cycle (no draining call): the cheaper legal sequence when only the newest sample
    /// counts (with `safe_overflow` a buffer of one holds the newest).
    pub cycle_single: CallStats,
    /// Two clock reads with nothing between, ns (measured back to back).
    pub clock: Summary,
    /// Joint states the producer published.
    pub joint_states_sent: u64,
    /// Commands the producer received.
    pub commands_received: u64,
}

/// The errors of [`measure_floor`].
#[derive(Debug)]
pub enum FloorError {
    /// An iceoryx2 port, node or service could not be created or used.
    Ipc(IpcError),
    /// The producer thread did not do this (start, connect, publish, finish) within 5 s.
    Producer(&'static str),
    /// The absolute-deadline sleep failed.
    Sleep(std::io::Error),
}

impl std::fmt::Display for FloorError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Ipc(e) => write!(f, "ipc: {e}"),
            Self::Producer(what) => write!(f, "the producer thread did not {what} within 5 s"),
            Self::Sleep(e) => write!(f, "clock_nanosleep: {e}"),
        }
    }
}

impl std::error::Error for FloorError {}

impl From<IpcError> for FloorError {
    fn from(e: IpcError) -> Self {
        Self::Ipc(e)
    }
}

impl From<std::io::Error> for FloorError {
    fn from(e: std::io::Error) -> Self {
        Self::Sleep(e)
    }
}

/// The bound on every wait for the producer.
const TIMEOUT: Duration = Duration::from_secs(5);

/// The producer: joint states every `joint_period_ns`, features every `features_every` of them,
/// the command service drained; until `stop`. Returns (joint states sent, commands received).
fn producer(
    domain: &Domain,
    joint_period_ns: u64,
    features_every: u32,
    ready: &AtomicBool,
    stop: &AtomicBool,
) -> Result<(u64, u64), IpcError> {
    let (node, _) = vcc_ipc::create_node(domain, "floor-producer")?;
    let joints = Topic::<JointState>::open(&node, domain)?.publisher()?;
    let features = Topic::<StereoFeatures>::open(&node, domain)?.publisher()?;
    let commands = Topic::<JointCommand>::open(&node, domain)?.subscriber(None)?;
    ready.store(true, Ordering::Release);
    let period = i64::try_from(joint_period_ns).unwrap_or(1_000_000);
    let mut next = os::add_ns(&os::monotonic_now(), period);
    let (mut sent, mut received) = (0u64, 0u64);
    let mut j = JointState::default();
    let mut f = StereoFeatures::default();
    while !stop.load(Ordering::Acquire) {
        let _ = os::sleep_until(&next);
        next = os::add_ns(&next, period);
        let _ = joints.update_connections();
        let _ = features.update_connections();
        let _ = commands.update_connections();
        j.seq += 1;
        j.t_ns = monotonic_ns();
        if joints.publish(&j).is_ok() {
            sent += 1;
        }
        if j.seq.is_multiple_of(u64::from(features_every.max(1))) {
            f.seq += 1;
            f.t_capture_ns = j.t_ns;
            let _ = features.publish(&f);
        }
        while let Ok(Some(_)) = commands.receive() {
            received += 1;
        }
    }
    Ok((sent, received))
}

/// `receive` until empty on `sub` (only once if `!until_empty`), each call timed: the first
/// call into `waiting` (it returned a sample) or `empty`, the draining calls after a sample into
/// `drain`. Returns the end time.
fn timed_drain<M: Message>(
    sub: &Subscriber<M>,
    until_empty: bool,
    t_start: u64,
    waiting: &mut Histogram<u64>,
    empty: &mut Histogram<u64>,
    drain: &mut Histogram<u64>,
) -> u64 {
    let mut t0 = t_start;
    let mut first = true;
    loop {
        let got = matches!(sub.receive(), Ok(Some(_)));
        let t1 = monotonic_ns();
        let d = t1.saturating_sub(t0).max(1);
        let h = match (first, got) {
            (true, true) => &mut *waiting,
            (true, false) => &mut *empty,
            (false, _) => &mut *drain,
        };
        h.saturating_record(d);
        first = false;
        t0 = t1;
        if !got || !until_empty {
            return t1;
        }
    }
}

/// The measuring thread's ports (the cycle's: [`crate::ports::CyclePorts`] without the step).
struct Ports {
    joints: Subscriber<JointState>,
    features: Subscriber<StereoFeatures>,
    targets: Subscriber<Target>,
    commands: vcc_ipc::Publisher<JointCommand>,
}

impl Ports {
    /// One cycle's calls, each timed into `s` (with `until_empty` the joint-state and feature
    /// subscribers are drained as `receive_latest` does, else received from once).
    fn cycle(&self, cmd: &mut JointCommand, until_empty: bool, s: &mut CallStats) {
        let [jw, je, jd, fw, fe, fd, te, publish, sum] = &mut s.calls;
        let t0 = monotonic_ns();
        let t1 = timed_drain(&self.joints, until_empty, t0, jw, je, jd);
        let t2 = timed_drain(&self.features, until_empty, t1, fw, fe, fd);
        let _ = self.targets.receive();
        let t3 = monotonic_ns();
        te.saturating_record(t3.saturating_sub(t2).max(1));
        cmd.seq += 1;
        cmd.t_ns = t3;
        let _ = self.commands.publish(cmd);
        let t4 = monotonic_ns();
        publish.saturating_record(t4.saturating_sub(t3).max(1));
        sum.saturating_record(t4.saturating_sub(t0).max(1));
    }
}

/// Two `CLOCK_MONOTONIC` reads with nothing between, `samples` times.
fn clock_pair(samples: usize) -> Summary {
    let mut h = new_histogram();
    for _ in 0..samples {
        let a = monotonic_ns();
        let b = monotonic_ns();
        h.saturating_record(b.saturating_sub(a).max(1));
    }
    summarize(&h)
}

/// Measures the floor (see the module documentation). The calling thread is the measuring one;
/// `setup` runs on it after the producer thread started (pin it and set its policy there, as
/// `vcc bench` does with `--cpu` / `--fifo`, so that the producer keeps the caller's earlier
/// affinity and policy, as `vcc sim-robot` beside `vcc rt`); its result is returned beside the
/// report.
pub fn measure_floor<R>(
    opts: &FloorOptions,
    setup: impl FnOnce() -> R,
) -> Result<(FloorReport, R), FloorError> {
    let domain = Domain::new(&format!("floor-{}", std::process::id()))?;
    let ready = Arc::new(AtomicBool::new(false));
    let stop = Arc::new(AtomicBool::new(false));
    let thread = {
        let (domain, ready, stop) = (domain.clone(), ready.clone(), stop.clone());
        let (jp, fe) = (opts.joint_period_ns, opts.features_every);
        std::thread::spawn(move || producer(&domain, jp, fe, &ready, &stop))
    };
    let set = setup();
    let result = measure_with_producer(opts, &domain, &ready);
    stop.store(true, Ordering::Release);
    let counts = thread.join().map_err(|_| FloorError::Producer("finish"))?;
    let (cycle, spin, warm, cycle_single, clock) = result?;
    let (sent, received) = counts?;
    let report = FloorReport {
        cycle,
        spin,
        warm,
        cycle_single,
        clock,
        joint_states_sent: sent,
        commands_received: received,
    };
    Ok((report, set))
}

/// Waits for `ready`, at most [`TIMEOUT`].
fn wait_for(what: &'static str, mut ready: impl FnMut() -> bool) -> Result<(), FloorError> {
    let t0 = Instant::now();
    while !ready() {
        if t0.elapsed() > TIMEOUT {
            return Err(FloorError::Producer(what));
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    Ok(())
}

/// The measuring ports, joint-state and feature subscribers with `buffer` (`None`: the
/// service's maximum, as vcc-rt), connected and with a first joint state received.
fn connected_ports(
    node: &vcc_ipc::IpcNode,
    domain: &Domain,
    buffer: Option<usize>,
) -> Result<Ports, FloorError> {
    let j_t = Topic::<JointState>::open(node, domain)?;
    let f_t = Topic::<StereoFeatures>::open(node, domain)?;
    let c_t = Topic::<JointCommand>::open(node, domain)?;
    let t_t = Topic::<Target>::open(node, domain)?;
    let ports = Ports {
        joints: j_t.subscriber(buffer)?,
        features: f_t.subscriber(buffer)?,
        targets: t_t.subscriber(None)?,
        commands: c_t.publisher()?,
    };
    wait_for("connect", || {
        j_t.number_of_publishers() > 0
            && f_t.number_of_publishers() > 0
            && c_t.number_of_subscribers() > 0
    })?;
    ports.joints.update_connections()?;
    ports.features.update_connections()?;
    ports.targets.update_connections()?;
    ports.commands.update_connections()?;
    wait_for("publish", || matches!(ports.joints.receive(), Ok(Some(_))))?;
    Ok(ports)
}

/// `warmup + cycles` cycles of `ports`, each after a sleep to the next `period_ns` deadline (a
/// late wake-up re-phases); the last `cycles` recorded.
fn sleeping(
    ports: &Ports,
    opts: &FloorOptions,
    until_empty: bool,
    spin: bool,
    cmd: &mut JointCommand,
) -> Result<CallStats, FloorError> {
    let period = i64::try_from(opts.period_ns).unwrap_or(1_000_000);
    let mut scratch = CallStats::new();
    let mut stats = CallStats::new();
    let mut next = os::add_ns(&os::monotonic_now(), period);
    for k in 0..opts.warmup + opts.cycles {
        if spin {
            while os::diff_ns(&os::monotonic_now(), &next) < 0 {
                std::hint::spin_loop();
            }
        } else {
            os::sleep_until(&next)?;
        }
        next = os::add_ns(&next, period);
        let s = if k < opts.warmup {
            &mut scratch
        } else {
            &mut stats
        };
        ports.cycle(cmd, until_empty, s);
        let now = os::monotonic_now();
        if os::diff_ns(&now, &next) > 0 {
            next = os::add_ns(&now, period);
        }
    }
    Ok(stats)
}

fn measure_with_producer(
    opts: &FloorOptions,
    domain: &Domain,
    ready: &AtomicBool,
) -> Result<(CallStats, CallStats, CallStats, CallStats, Summary), FloorError> {
    wait_for("start", || ready.load(Ordering::Acquire))?;
    let (node, _) = vcc_ipc::create_node(domain, "floor-rt")?;
    let mut cmd = JointCommand::default();
    let clock = clock_pair(100_000);
    let ports = connected_ports(&node, domain, None)?;
    let cycle = sleeping(&ports, opts, true, false, &mut cmd)?;
    let spin = sleeping(&ports, opts, true, true, &mut cmd)?;
    let mut scratch = CallStats::new();
    let mut warm = CallStats::new();
    for k in 0..opts.warmup + opts.warm_iterations {
        let s = if k < opts.warmup {
            &mut scratch
        } else {
            &mut warm
        };
        ports.cycle(&mut cmd, true, s);
    }
    drop(ports);
    let ports = connected_ports(&node, domain, Some(1))?;
    let cycle_single = sleeping(&ports, opts, false, false, &mut cmd)?;
    drop(ports);
    drop(node);
    Ok((cycle, spin, warm, cycle_single, clock))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_cycle_is_timed_and_the_samples_flow_both_ways() {
        let opts = FloorOptions {
            cycles: 60,
            warm_iterations: 2_000,
            warmup: 5,
            ..FloorOptions::default()
        };
        let (r, ()) = measure_floor(&opts, || ()).unwrap();
        let sum = CallStats::NAMES.len() - 1;
        for (mode, s, n) in [
            ("cycle", &r.cycle, opts.cycles),
            ("spin", &r.spin, opts.cycles),
            ("warm", &r.warm, opts.warm_iterations),
            ("buffer 1", &r.cycle_single, opts.cycles),
        ] {
            let c = s.summaries();
            assert_eq!(c[sum].count, n, "{mode}");
            // Every cycle makes one first receive per subscriber, one target receive, one publish.
            assert_eq!(c[0].count + c[1].count, n, "{mode}");
            assert_eq!(c[3].count + c[4].count, n, "{mode}");
            assert_eq!(c[6].count, n, "{mode}");
            assert_eq!(c[7].count, n, "{mode}");
            // The sum of one cycle's calls is at least its publish.
            assert!(c[sum].min >= c[7].min, "{mode}");
        }
        // The producer's 1 kHz joint states arrive (usually one per cycle; a loaded machine may
        // delay the producer); drained cycles make one draining call per sample taken, single
        // receives none.
        let c = r.cycle.summaries();
        assert!(c[0].count > 0, "{c:?}");
        assert!(c[2].count >= c[0].count, "{c:?}");
        assert_eq!(r.cycle_single.summaries()[2].count, 0);
        assert!(r.joint_states_sent > 0 && r.commands_received > 0, "{r:?}");
    }
}
