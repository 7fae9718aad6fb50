//! The `vcc-rt` process: real-time set-up, the fixed-rate loop thread, the non-real-time
//! status/log thread, shutdown and exit codes.
//!
//! **Threads.** The loop thread applies the real-time set-up ([`crate::os`]: `mlockall`, stack
//! pre-fault, CPU affinity, `SCHED_FIFO`), creates its iceoryx2 node and ports, connects them
//! (`update_connections`) and then runs [`crate::cycle`] at the configured rate, sleeping to
//! absolute deadlines (`clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`, `next += period`).
//! It talks to the status thread only through a lock-free SPSC queue ([`heapless::spsc`]):
//! every `status_every` cycles a [`ControllerStatus`] snapshot, and every state transition;
//! a full queue drops the event and counts it, the loop never blocks. The status thread
//! publishes `ControllerStatus`, logs transitions through the `log` facade and watches for
//! SIGINT/SIGTERM (iceoryx2's handler), which it hands to the loop as an atomic flag.
//!
//! **Overruns.** A wake-up later than one period counts as an overrun. With
//! `overrun_policy = "skip"` the schedule re-phases to the next future deadline (the missed
//! deadlines are counted); with `"late"` every cycle runs, late, until caught up. More than
//! `safety.max_consecutive_overruns` in a row latches a fault.
//!
//! **Shutdown.** On SIGINT/SIGTERM (or `loop.duration_s`) the loop ramps the command down with
//! the hold deceleration, sends a final hold command, the threads end, ports and nodes are
//! dropped (removing their iceoryx2 resources).
//!
//! **One controller per robot.** At start the process draws a random session id
//! ([`vcc_ipc::lease::new_session_id`]) that every command carries; the robot driver applies
//! only the commands of the session holding its lease and names the holder in every joint
//! state. While the robot names another session the loop does not servo; if that lasts
//! `ipc.lease_wait_ms` the process stops with exit code 73 (another controller holds the
//! robot). A controller restarted after a crash waits the old lease out (the driver ends it
//! after its lease timeout, or at once when the dead controller's publisher is removed).
//!
//! **Exit codes** ([`exit`]): 0 clean stop, 64 configuration error, 70 real-time set-up
//! required (`loop.realtime = "require"`) but refused, 71 a fault was latched, 73 the robot is
//! held by another controller, 1 other failures (IPC set-up).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use heapless::spsc::{Consumer, Producer, Queue};
use vcc_ipc::msgs::{
    ControllerStatus, JointCommand, JointState, StereoFeatures, Target, TargetKind,
};
use vcc_ipc::reject::{RejectCause, RejectCounts};
use vcc_ipc::{Domain, IpcError, Topic};

use crate::config::{Config, OverrunPolicy, RealtimeMode};
use crate::cycle::{Counters, Cycle, TargetEvent, WaitEvent};
use crate::os;
use crate::ports::{CycleEvents, CyclePorts};
use crate::safety::{Reason, State, Supervisor, Transition};
use crate::stats::{LoopStats, PhaseStats};
use crate::status::StatusBuilder;
use crate::target::TargetCounters;

/// The log level type of [`init_logging`].
pub use log::LevelFilter;

/// Process exit codes.
pub mod exit {
    /// Clean stop.
    pub const OK: u8 = 0;
    /// Other failures (IPC set-up, ...).
    pub const OTHER: u8 = 1;
    /// Configuration error (file, field out of range, rig, or a goal where `J_X` is invalid or
    /// `cond(J_X)` exceeds `safety.cond_enter`).
    pub const CONFIG: u8 = 64;
    /// Real-time set-up required but refused.
    pub const RT_SETUP: u8 = 70;
    /// A fault was latched.
    pub const FAULT: u8 = 71;
    /// The robot's command lease is held by another controller.
    pub const LEASE: u8 = 73;
}

/// The loop thread's node name.
pub const NODE_NAME: &str = "vcc-rt";
/// The status thread's node name.
pub const STATUS_NODE_NAME: &str = "vcc-rt-status";

/// Capacity of the loop -> status queue.
const QUEUE: usize = 256;

/// A failure of the process.
#[derive(Debug)]
pub enum AppError {
    /// Real-time set-up refused while required.
    RtSetup(String),
    /// IPC set-up failed.
    Ipc(IpcError),
    /// The robot named another controller's session as its lease holder for
    /// `ipc.lease_wait_ms`: this one stopped without servoing.
    LeaseHeldElsewhere {
        /// This process's session id.
        own: u64,
        /// The holder's session id.
        holder: u64,
        /// How long the robot named the holder, ms.
        waited_ms: u64,
    },
    /// A thread panicked.
    Panic,
}

impl AppError {
    /// The exit code.
    pub fn code(&self) -> u8 {
        match self {
            Self::RtSetup(_) => exit::RT_SETUP,
            Self::LeaseHeldElsewhere { .. } => exit::LEASE,
            Self::Ipc(_) | Self::Panic => exit::OTHER,
        }
    }
}

impl std::fmt::Display for AppError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::RtSetup(m) => write!(f, "real-time set-up required but refused: {m}"),
            Self::Ipc(e) => write!(f, "IPC: {e}"),
            Self::LeaseHeldElsewhere {
                own,
                holder,
                waited_ms,
            } => write!(
                f,
                "the robot is held by another controller (session {holder:#018x}; this one is \
                 {own:#018x}) for {waited_ms} ms: not servoing. Only one controller per robot: \
                 stop the other one first"
            ),
            Self::Panic => write!(f, "a thread panicked"),
        }
    }
}

impl std::error::Error for AppError {}

/// What the loop sends to the status thread.
#[derive(Debug, Clone, Copy)]
// The status (808 bytes, v2) travels by value: boxing it would allocate in the loop. The queue
// (QUEUE events, about 200 KiB) is allocated once before arming.
#[allow(clippy::large_enum_variant)]
enum Event {
    Transition {
        cycle: u64,
        transition: Transition,
        cycles_since_features: u64,
        conditioning: f64,
    },
    Status(ControllerStatus),
    Target {
        cycle: u64,
        event: TargetEvent,
    },
    ResetIgnored {
        state: State,
    },
    Wait {
        cycle: u64,
        event: WaitEvent,
    },
    Lease {
        cycle: u64,
        holder: u64,
        own: u64,
    },
}

/// What the process driver ([`run`]) needs of a cycle: the 6-joint [`Cycle`] and the 7-joint
/// [`crate::redundant::RedundantCycle`] implement it, so both arms run through the same loop
/// thread (absolute deadlines, overrun policy, lease wait, fault reset, profiling), the same
/// status/log thread and the same [`Summary`]. Static dispatch only (`run` is generic): no
/// `dyn`, and no method allocates, locks, formats or does I/O.
pub trait LoopCycle {
    /// The controller's name in the log and the summary.
    fn controller_name(&self, cfg: &Config) -> &'static str;
    /// Sets the session id every command carries (the command lease).
    fn set_session(&mut self, session: u64);
    /// The session id.
    fn session(&self) -> u64;
    /// The counters (cycles, intake, commands).
    fn counters(&self) -> &Counters;
    /// The counters, to count a publication.
    fn counters_mut(&mut self) -> &mut Counters;
    /// The last command message built (published, or attempted).
    fn last_command(&self) -> &JointCommand;
    /// The newest accepted joint state.
    fn last_joint(&self) -> Option<&JointState>;
    /// Cycles since the last accepted joint state (`u64::MAX` = none yet).
    fn cycles_since_joint(&self) -> u64;
    /// The state machine.
    fn supervisor(&self) -> &Supervisor;
    /// The state.
    fn state(&self) -> State {
        self.supervisor().state()
    }
    /// Clears a latched fault (SIGUSR1): the transition, `None` if there was no fault.
    fn reset_fault(&mut self) -> Option<Transition>;
    /// Cycles since the last valid frame (`u64::MAX` = none yet).
    fn cycles_since_features(&self) -> u64;
    /// `max(cond J, cond J_X)` of the last evaluation (NaN = none, infinity = singular).
    fn conditioning(&self) -> f64;
    /// One full cycle over `ports` at `now_ns` (CLOCK_MONOTONIC, ns): poll, step, publish.
    fn run_cycle(
        &mut self,
        ports: &CyclePorts,
        now_ns: u64,
        consecutive_overruns: u32,
        target_every: u64,
    ) -> CycleEvents;
    /// The lease holder if it changed since it was last reported.
    fn lease_change(&mut self) -> Option<u64>;
    /// Another session named as the holder, and for how long (ns).
    fn lease_foreign(&self, now_ns: u64) -> Option<(u64, u64)>;
    /// The next [`ControllerStatus`] at `now_ns`.
    fn build_status(
        &self,
        builder: &mut StatusBuilder,
        stats: &LoopStats,
        now_ns: u64,
    ) -> ControllerStatus;
    /// Starts the shutdown ramp.
    fn begin_ramp(&mut self);
    /// One shutdown step over `ports`: polls the joint state, publishes the next ramp command
    /// (stamped after the poll); true once at rest.
    fn ramp_step(&mut self, ports: &CyclePorts) -> bool;
    /// The final hold command at `now_ns` (CLOCK_MONOTONIC, ns).
    fn hold_command(&mut self, now_ns: u64) -> JointCommand;
    /// Publishes the final hold command ([`LoopCycle::hold_command`]) over `ports`.
    fn publish_hold(&mut self, ports: &CyclePorts, now_ns: u64) {
        let hold = self.hold_command(now_ns);
        ports.publish(&hold, self.counters_mut());
    }
    /// The target intake's counters.
    fn target_counters(&self) -> TargetCounters;
    /// The feature and joint-state validators' stream counters.
    fn stream_stats(
        &self,
    ) -> (
        vcc_ipc::validate::ValidatorStats,
        vcc_ipc::validate::ValidatorStats,
    );
}

impl LoopCycle for Cycle {
    fn controller_name(&self, cfg: &Config) -> &'static str {
        cfg.controller.kind.name()
    }
    fn set_session(&mut self, session: u64) {
        Cycle::set_session(self, session);
    }
    fn session(&self) -> u64 {
        Cycle::session(self)
    }
    fn counters(&self) -> &Counters {
        &self.counters
    }
    fn counters_mut(&mut self) -> &mut Counters {
        &mut self.counters
    }
    fn last_command(&self) -> &JointCommand {
        Cycle::last_command(self)
    }
    fn last_joint(&self) -> Option<&JointState> {
        Cycle::last_joint(self)
    }
    fn cycles_since_joint(&self) -> u64 {
        Cycle::cycles_since_joint(self)
    }
    fn supervisor(&self) -> &Supervisor {
        Cycle::supervisor(self)
    }
    fn reset_fault(&mut self) -> Option<Transition> {
        Cycle::reset_fault(self)
    }
    fn cycles_since_features(&self) -> u64 {
        Cycle::cycles_since_features(self)
    }
    fn conditioning(&self) -> f64 {
        Cycle::conditioning(self)
    }
    fn run_cycle(
        &mut self,
        ports: &CyclePorts,
        now_ns: u64,
        consecutive_overruns: u32,
        target_every: u64,
    ) -> CycleEvents {
        ports.run_cycle(self, now_ns, consecutive_overruns, target_every)
    }
    fn lease_change(&mut self) -> Option<u64> {
        Cycle::lease_change(self)
    }
    fn lease_foreign(&self, now_ns: u64) -> Option<(u64, u64)> {
        Cycle::lease_foreign(self, now_ns)
    }
    fn build_status(
        &self,
        builder: &mut StatusBuilder,
        stats: &LoopStats,
        now_ns: u64,
    ) -> ControllerStatus {
        builder.build(self, stats, now_ns)
    }
    fn begin_ramp(&mut self) {
        Cycle::begin_ramp(self);
    }
    fn ramp_step(&mut self, ports: &CyclePorts) -> bool {
        let joint = ports.poll(&mut self.counters).joint;
        let (cmd, at_rest) = self.ramp_command(vcc_ipc::clock::monotonic_ns(), joint);
        ports.publish(&cmd, &mut self.counters);
        at_rest
    }
    fn hold_command(&mut self, now_ns: u64) -> JointCommand {
        Cycle::hold_command(self, now_ns)
    }
    fn target_counters(&self) -> TargetCounters {
        *Cycle::target_counters(self)
    }
    fn stream_stats(
        &self,
    ) -> (
        vcc_ipc::validate::ValidatorStats,
        vcc_ipc::validate::ValidatorStats,
    ) {
        Cycle::stream_stats(self)
    }
}

/// Percentiles of a histogram, ns.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// Maximum.
    pub max: u64,
    /// Samples.
    pub count: u64,
}

impl Percentiles {
    fn of(h: &hdrhistogram::Histogram<u64>) -> Self {
        Self {
            p50: h.value_at_quantile(0.5),
            p99: h.value_at_quantile(0.99),
            p999: h.value_at_quantile(0.999),
            max: h.max(),
            count: h.len(),
        }
    }
}

/// One row of the transition table.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TransitionCount {
    /// From.
    pub from: &'static str,
    /// To.
    pub to: &'static str,
    /// How often.
    pub count: u64,
}

/// The end-of-run report (printed, and written as JSON with `--summary`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Control rate, Hz.
    pub rate_hz: u32,
    /// Controller.
    pub controller: &'static str,
    /// Real-time set-up achieved.
    pub rt: os::RtStatus,
    /// Kernel is PREEMPT_RT.
    pub preempt_rt: bool,
    /// Cycles run (including the shutdown ramp).
    pub cycles: u64,
    /// Cycles whose command was the control law's (Servoing).
    pub servo_cycles: u64,
    /// Overruns.
    pub overruns: u64,
    /// Deadlines skipped by re-phasing.
    pub skipped_deadlines: u64,
    /// Longest run of consecutive overruns.
    pub max_consecutive_overruns: u32,
    /// Wake-up lateness, ns.
    pub lateness_ns: Percentiles,
    /// Compute time, ns.
    pub compute_ns: Percentiles,
    /// Per-phase compute time, ns (`loop.profile` only; see
    /// [`PhaseStats::NAMES`](crate::stats::PhaseStats::NAMES)).
    pub phases_ns: Vec<(&'static str, Percentiles)>,
    /// `loop.spin_us`, us.
    pub spin_us: u32,
    /// The same loop doing no work (`loop.baseline_cycles` after the run; `None` if 0): its
    /// "compute" time (wake-up to the end-of-cycle clock read, nothing between), ns.
    pub baseline_compute_ns: Option<Percentiles>,
    /// Wake-up lateness of those no-work cycles, ns.
    pub baseline_lateness_ns: Option<Percentiles>,
    /// Final state.
    pub final_state: &'static str,
    /// The latched fault, if any.
    pub fault: Option<&'static str>,
    /// Transitions by (from, to).
    pub transitions: Vec<TransitionCount>,
    /// Transitions by reason.
    pub reasons: Vec<(&'static str, u64)>,
    /// Features accepted / rejected / skipped.
    pub features: [u64; 3],
    /// Joint states accepted / rejected / skipped.
    pub joint_states: [u64; 3],
    /// Rejected features by cause ([`RejectCause::name`]), causes seen only.
    pub feature_rejects: Vec<(&'static str, u64)>,
    /// Rejected joint states by cause, causes seen only.
    pub joint_state_rejects: Vec<(&'static str, u64)>,
    /// Targets accepted / rejected.
    pub targets: [u64; 2],
    /// Rejected targets by cause, causes seen only.
    pub target_rejects: Vec<(&'static str, u64)>,
    /// `seq` of the target in force at the end (0 = the configuration's goal).
    pub target_seq: u64,
    /// Commands sent / failed / clamped.
    pub commands: [u64; 3],
    /// Controller errors.
    pub controller_errors: u64,
    /// Feature stream: new publishers (restarted producers) / sequence restarts within a
    /// publisher / samples missed (`seq` gaps) ([`vcc_ipc::validate::ValidatorStats`]).
    pub feature_stream: [u64; 3],
    /// The same for the joint-state stream.
    pub joint_state_stream: [u64; 3],
    /// Events dropped because the status queue was full.
    pub dropped_events: u64,
    /// Stopped by SIGINT/SIGTERM.
    pub signalled: bool,
}

/// The loop's timing statistics a [`Summary`] reports.
struct Timing<'a> {
    /// The control loop's.
    stats: &'a LoopStats,
    /// Its phases (`loop.profile`).
    phases: Option<&'a PhaseStats>,
    /// The no-work loop's (`loop.baseline_cycles`).
    baseline: Option<&'a LoopStats>,
}

impl Summary {
    fn new<C: LoopCycle>(
        cfg: &Config,
        rt: os::RtStatus,
        timing: &Timing<'_>,
        cycle: &C,
        dropped: u64,
        signalled: bool,
    ) -> Self {
        let Timing {
            stats,
            phases,
            baseline,
        } = *timing;
        let c = cycle.counters();
        let targets = cycle.target_counters();
        let s = cycle.supervisor();
        let mut transitions = Vec::new();
        for from in State::ALL {
            for to in State::ALL {
                let n = s.count(from, to);
                if n > 0 {
                    transitions.push(TransitionCount {
                        from: from.name(),
                        to: to.name(),
                        count: n,
                    });
                }
            }
        }
        Self {
            rate_hz: cfg.loop_.rate_hz,
            controller: cycle.controller_name(cfg),
            rt,
            preempt_rt: os::is_preempt_rt(),
            cycles: c.cycles,
            servo_cycles: c.servo_cycles,
            overruns: stats.overruns,
            skipped_deadlines: stats.skipped_deadlines,
            max_consecutive_overruns: stats.max_consecutive,
            lateness_ns: Percentiles::of(&stats.lateness),
            compute_ns: Percentiles::of(&stats.compute),
            phases_ns: phases.map_or_else(Vec::new, |p| {
                PhaseStats::NAMES
                    .iter()
                    .zip(p.phases.iter())
                    .map(|(n, h)| (*n, Percentiles::of(h)))
                    .collect()
            }),
            spin_us: cfg.loop_.spin_us,
            baseline_compute_ns: baseline.map(|b| Percentiles::of(&b.compute)),
            baseline_lateness_ns: baseline.map(|b| Percentiles::of(&b.lateness)),
            final_state: s.state().name(),
            fault: s.fault().map(Reason::name),
            transitions,
            reasons: Reason::ALL
                .iter()
                .map(|r| (r.name(), s.reason_count(*r)))
                .filter(|(_, n)| *n > 0)
                .collect(),
            features: [c.features_accepted, c.features_rejected, c.features_skipped],
            joint_states: [c.joints_accepted, c.joints_rejected, c.joints_skipped],
            feature_rejects: by_cause(&c.feature_rejects),
            joint_state_rejects: by_cause(&c.joint_rejects),
            targets: [targets.accepted, targets.rejected],
            target_rejects: by_cause(&targets.rejects),
            target_seq: targets.seq,
            commands: [c.commands_sent, c.commands_failed, c.commands_clamped],
            controller_errors: c.controller_errors,
            feature_stream: stream(&cycle.stream_stats().0),
            joint_state_stream: stream(&cycle.stream_stats().1),
            dropped_events: dropped,
            signalled,
        }
    }

    /// The exit code of a finished run: 71 if a fault was latched, else 0.
    pub fn exit_code(&self) -> u8 {
        if self.fault.is_some() {
            exit::FAULT
        } else {
            exit::OK
        }
    }

    /// Human-readable report.
    pub fn text(&self) -> String {
        let us = |ns: u64| ns as f64 / 1e3;
        let mut t = format!(
            "vcc-rt: {} cycles at {} Hz ({}), {} overruns ({} deadlines skipped, longest run {})\n\
             wake-up latency us: p50 {:.1} p99 {:.1} p99.9 {:.1} max {:.1}\n\
             compute time us:    p50 {:.1} p99 {:.1} p99.9 {:.1} max {:.1}\n\
             features accepted {} rejected {} skipped {}; joint states accepted {} rejected {} \
             skipped {}; commands sent {} failed {} clamped {}; controller errors {}\n\
             final state {}{}\n",
            self.cycles,
            self.rate_hz,
            self.controller,
            self.overruns,
            self.skipped_deadlines,
            self.max_consecutive_overruns,
            us(self.lateness_ns.p50),
            us(self.lateness_ns.p99),
            us(self.lateness_ns.p999),
            us(self.lateness_ns.max),
            us(self.compute_ns.p50),
            us(self.compute_ns.p99),
            us(self.compute_ns.p999),
            us(self.compute_ns.max),
            self.features[0],
            self.features[1],
            self.features[2],
            self.joint_states[0],
            self.joint_states[1],
            self.joint_states[2],
            self.commands[0],
            self.commands[1],
            self.commands[2],
            self.controller_errors,
            self.final_state,
            self.fault
                .map(|f| format!(" (fault: {f})"))
                .unwrap_or_default(),
        );
        if !self.phases_ns.is_empty() {
            t.push_str(&format!(
                "compute by phase us (p50/p99, spin_us {}):",
                self.spin_us
            ));
            for (name, p) in &self.phases_ns {
                t.push_str(&format!(" {name} {:.2}/{:.2}", us(p.p50), us(p.p99)));
            }
            t.push('\n');
        }
        if let (Some(c), Some(l)) = (&self.baseline_compute_ns, &self.baseline_lateness_ns) {
            t.push_str(&format!(
                "no-work baseline ({} cycles, spin_us {}): compute us p50 {:.2} p99 {:.2} max \
                 {:.2}; wake-up latency us p50 {:.1} p99 {:.1}\n",
                c.count,
                self.spin_us,
                us(c.p50),
                us(c.p99),
                us(c.max),
                us(l.p50),
                us(l.p99),
            ));
        }
        if self.targets != [0, 0] {
            t.push_str(&format!(
                "targets accepted {} rejected {}; in force: {}\n",
                self.targets[0],
                self.targets[1],
                if self.target_seq == 0 {
                    "the configuration's goal".to_string()
                } else {
                    format!("target seq {}", self.target_seq)
                }
            ));
        }
        if !self.feature_rejects.is_empty()
            || !self.joint_state_rejects.is_empty()
            || !self.target_rejects.is_empty()
        {
            t.push_str("rejected by cause:");
            for (what, list) in [
                ("features", &self.feature_rejects),
                ("joint states", &self.joint_state_rejects),
                ("targets", &self.target_rejects),
            ] {
                if !list.is_empty() {
                    t.push_str(&format!(" {what}"));
                    for (c, n) in list {
                        t.push_str(&format!(" {c} x{n}"));
                    }
                    t.push(';');
                }
            }
            t.pop();
            t.push('\n');
        }
        for (what, [new, restarts, _]) in [
            ("features", self.feature_stream),
            ("joint states", self.joint_state_stream),
        ] {
            if new > 0 || restarts > 0 {
                t.push_str(&format!(
                    "{what} stream: {new} new publisher(s) (restarted producers), {restarts} \
                     sequence restart(s) within a publisher\n"
                ));
            }
        }
        t.push_str("transitions:");
        for tc in &self.transitions {
            t.push_str(&format!(" {}->{} x{}", tc.from, tc.to, tc.count));
        }
        t.push_str("\nreasons:");
        for (r, n) in &self.reasons {
            t.push_str(&format!(" {r} x{n}"));
        }
        t.push('\n');
        t
    }
}

/// A minimal `log` sink to standard error (the status thread is its only real-time-adjacent
/// user; the loop thread never logs).
struct StderrLogger;

impl log::Log for StderrLogger {
    fn enabled(&self, m: &log::Metadata<'_>) -> bool {
        m.level() <= log::max_level()
    }
    fn log(&self, r: &log::Record<'_>) {
        if self.enabled(r.metadata()) {
            eprintln!("vcc-rt {}: {}", r.level(), r.args());
        }
    }
    fn flush(&self) {}
}

static LOGGER: StderrLogger = StderrLogger;

/// New publishers, sequence restarts and missed samples of a stream.
fn stream(s: &vcc_ipc::validate::ValidatorStats) -> [u64; 3] {
    [s.publisher_changes, s.restarts, s.missed]
}

/// The causes seen in `c`, named.
fn by_cause(c: &RejectCounts) -> Vec<(&'static str, u64)> {
    c.nonzero()
        .map(|(r, n)| (RejectCause::name(r), n))
        .collect()
}

/// Installs the standard-error logger at `level` (once; later calls only change the level).
pub fn init_logging(level: log::LevelFilter) {
    let _ = log::set_logger(&LOGGER);
    log::set_max_level(level);
}

/// The real-time set-up `loop` asks for (memory lock, CPU, SCHED_FIFO priority, stack prefault).
pub(crate) fn rt_request(cfg: &Config) -> os::RtRequest {
    let l = &cfg.loop_;
    let on = l.realtime != RealtimeMode::Off;
    os::RtRequest {
        lock_memory: on && l.lock_memory,
        cpu: if on { l.cpu } else { None },
        fifo: on.then_some(l.fifo_priority),
        prefault_stack: l.stack_prefault_kib * 1024,
    }
}

/// The loop thread: set-up, the loop, the shutdown ramp.
fn rt_thread<C: LoopCycle>(
    cfg: &Config,
    domain: &Domain,
    mut cycle: C,
    stop: &AtomicBool,
    mut tx: Producer<'_, Event>,
) -> Result<(Summary, C), AppError> {
    let rt = rt_request(cfg).apply();
    for w in &rt.warnings {
        log::warn!("{w}");
    }
    if cfg.loop_.realtime == RealtimeMode::Require && !rt.warnings.is_empty() {
        return Err(AppError::RtSetup(rt.warnings.join("; ")));
    }
    if rt.warnings.is_empty() && cfg.loop_.realtime != RealtimeMode::Off {
        log::info!(
            "real-time set-up: memory locked {}, policy {}, priority {:?}, cpu {:?}",
            rt.memory_locked,
            rt.policy,
            rt.fifo_priority,
            rt.cpu
        );
    } else if cfg.loop_.realtime == RealtimeMode::Warn {
        log::warn!(
            "running without full real-time privileges (policy {}): timing is best effort",
            rt.policy
        );
    }
    if !os::is_preempt_rt() {
        log::info!("kernel is not PREEMPT_RT: worst-case latency is not bounded");
    }

    let (node, report) = vcc_ipc::create_node(domain, NODE_NAME).map_err(AppError::Ipc)?;
    if report.removed > 0 {
        log::info!("removed the resources of {} dead node(s)", report.removed);
    }
    let f_t = Topic::<StereoFeatures>::open(&node, domain).map_err(AppError::Ipc)?;
    let j_t = Topic::<JointState>::open(&node, domain).map_err(AppError::Ipc)?;
    let c_t = Topic::<JointCommand>::open(&node, domain).map_err(AppError::Ipc)?;
    let t_t = Topic::<Target>::open(&node, domain).map_err(AppError::Ipc)?;
    // Buffers of one sample for the features and joint states: only the newest counts, and one
    // receive takes it (no draining call, `ports::CyclePorts::poll_some`); samples the loop
    // never saw show as gaps in `seq` (the validators' `missed`).
    let ports = CyclePorts {
        features: f_t.subscriber(Some(1)).map_err(AppError::Ipc)?,
        joints: j_t.subscriber(Some(1)).map_err(AppError::Ipc)?,
        commands: c_t.publisher().map_err(AppError::Ipc)?,
        targets: t_t.subscriber(None).map_err(AppError::Ipc)?,
    };
    ports.update_connections().map_err(AppError::Ipc)?;
    // After the nodes exist, so that nothing replaces the handler.
    if let Err(e) = os::install_fault_reset_signal() {
        log::warn!("SIGUSR1 (fault reset) not available: {e}");
    }
    let mut stats = LoopStats::new();
    log::info!(
        "armed: {} Hz, controller {}, domain `{}`, session {:#018x}",
        cfg.loop_.rate_hz,
        cycle.controller_name(cfg),
        domain.name(),
        cycle.session()
    );
    let lease_wait_ns = u64::from(cfg.ipc.lease_wait_ms) * 1_000_000;
    let mut lease_refused = None;

    let period = cfg.period_ns();
    let period_i = period as i64;
    let max_cycles = (cfg.loop_.duration_s * f64::from(cfg.loop_.rate_hz)).round() as u64;
    let status_every = u64::from(cfg.loop_.status_every);
    let mut dropped = 0u64;
    let mut status = StatusBuilder::new(period);
    let send_status =
        |status: &mut StatusBuilder, cycle: &C, stats: &LoopStats, tx: &mut Producer<'_, Event>| {
            let s = cycle.build_status(status, stats, vcc_ipc::clock::monotonic_ns());
            tx.enqueue(Event::Status(s)).is_ok()
        };

    let mut phase_stats = cfg.loop_.profile.then(PhaseStats::new);
    let target_every = u64::from(cfg.loop_.target_every);
    let spin_ns = i64::from(cfg.loop_.spin_us) * 1000;
    let mut next = os::add_ns(&os::monotonic_now(), period_i);
    let mut signalled = false;
    loop {
        let woke = match wake_at(&next, spin_ns) {
            Ok(w) => w,
            Err(e) => {
                log::error!("clock_nanosleep failed: {e}");
                break;
            }
        };
        let late = os::diff_ns(&woke, &next).max(0) as u64;
        stats.record_wakeup(late, period);
        if stop.load(Ordering::Relaxed) {
            signalled = true;
            break;
        }
        // One clock read per cycle: `woke` is CLOCK_MONOTONIC, as every message stamp.
        let now_ns = os::timespec_ns(&woke);
        if os::take_fault_reset_request() {
            let ev = match cycle.reset_fault() {
                Some(t) => {
                    status.note_transition(&t, cycle.counters().cycles);
                    Event::Transition {
                        cycle: cycle.counters().cycles,
                        transition: t,
                        cycles_since_features: cycle.cycles_since_features(),
                        conditioning: cycle.conditioning(),
                    }
                }
                None => Event::ResetIgnored {
                    state: cycle.state(),
                },
            };
            if tx.enqueue(ev).is_err() {
                dropped += 1;
            }
        }
        let events = cycle.run_cycle(&ports, now_ns, stats.consecutive, target_every);
        if let Some(event) = events.target {
            let ev = Event::Target {
                cycle: cycle.counters().cycles,
                event,
            };
            if tx.enqueue(ev).is_err() {
                dropped += 1;
            }
        }
        if let Some(event) = events.wait {
            let ev = Event::Wait {
                cycle: cycle.counters().cycles,
                event,
            };
            if tx.enqueue(ev).is_err() {
                dropped += 1;
            }
        }
        if let Some(holder) = cycle.lease_change() {
            let ev = Event::Lease {
                cycle: cycle.counters().cycles,
                holder,
                own: cycle.session(),
            };
            if tx.enqueue(ev).is_err() {
                dropped += 1;
            }
        }
        if let Some((holder, ns)) = cycle.lease_foreign(now_ns)
            && ns >= lease_wait_ns
        {
            lease_refused = Some((holder, ns));
            break;
        }
        if let Some(t) = events.transition {
            status.note_transition(&t, cycle.counters().cycles);
            let ev = Event::Transition {
                cycle: cycle.counters().cycles,
                transition: t,
                cycles_since_features: cycle.cycles_since_features(),
                conditioning: cycle.conditioning(),
            };
            if tx.enqueue(ev).is_err() {
                dropped += 1;
            }
        }
        if cycle.counters().cycles.is_multiple_of(status_every)
            && !send_status(&mut status, &cycle, &stats, &mut tx)
        {
            dropped += 1;
        }
        let done = os::monotonic_now();
        stats.record_compute(os::diff_ns(&done, &woke).max(0) as u64);
        if let (Some(ps), Some(p)) = (phase_stats.as_mut(), events.phases) {
            ps.record(&p, os::timespec_ns(&done).saturating_sub(p.end_ns));
        }
        next = os::add_ns(&next, period_i);
        if cfg.loop_.overrun_policy == OverrunPolicy::Skip {
            let behind = os::diff_ns(&done, &next);
            if behind > 0 {
                let k = behind / period_i + 1;
                stats.skipped_deadlines += k as u64;
                next = os::add_ns(&next, k * period_i);
            }
        }
        if max_cycles > 0 && cycle.counters().cycles >= max_cycles {
            break;
        }
    }

    // Shutdown: ramp down at the hold deceleration, then a final hold command (not when another
    // controller holds the robot: it refuses them, and this one never moved it).
    cycle.begin_ramp();
    let ramp_limit = if lease_refused.is_some() {
        0
    } else {
        20 * u64::from(cfg.loop_.rate_hz)
    };
    for _ in 0..ramp_limit {
        let _ = os::sleep_until(&next);
        next = os::add_ns(&next, period_i);
        if cycle.ramp_step(&ports) {
            break;
        }
    }
    if lease_refused.is_none() {
        cycle.publish_hold(&ports, vcc_ipc::clock::monotonic_ns());
    }
    let baseline = (cfg.loop_.baseline_cycles > 0).then(|| {
        let policy = cfg.loop_.overrun_policy;
        no_work_loop(
            cfg.loop_.baseline_cycles,
            &mut next,
            spin_ns,
            period,
            policy,
        )
    });
    if !send_status(&mut status, &cycle, &stats, &mut tx) {
        dropped += 1;
    }
    let last = status.final_status(cycle.state() == State::Fault);
    let _ = tx.enqueue(Event::Status(last));
    let timing = Timing {
        stats: &stats,
        phases: phase_stats.as_ref(),
        baseline: baseline.as_ref(),
    };
    let summary = Summary::new(cfg, rt, &timing, &cycle, dropped, signalled);
    drop(ports);
    drop(node);
    if let Some((holder, ns)) = lease_refused {
        return Err(AppError::LeaseHeldElsewhere {
            own: cycle.session(),
            holder,
            waited_ms: ns / 1_000_000,
        });
    }
    Ok((summary, cycle))
}

/// Sleeps to `spin_ns` before `next` (to `next` if 0), then spins to `next`: the wake-up time.
fn wake_at(next: &libc::timespec, spin_ns: i64) -> std::io::Result<libc::timespec> {
    let at = if spin_ns > 0 {
        os::add_ns(next, -spin_ns)
    } else {
        *next
    };
    os::sleep_until(&at)?;
    let mut woke = os::monotonic_now();
    while spin_ns > 0 && os::diff_ns(&woke, next) < 0 {
        std::hint::spin_loop();
        woke = os::monotonic_now();
    }
    Ok(woke)
}

/// `cycles` cycles of the control loop's timing skeleton with no work in them: the same
/// absolute deadlines, `spin_us` and overrun policy, the wake-up and the end-of-cycle clock
/// reads and the statistics, but no receive, step or publish (`loop.baseline_cycles`). Its
/// compute time is what the measurement itself costs on a core woken from sleep.
fn no_work_loop(
    cycles: u32,
    next: &mut libc::timespec,
    spin_ns: i64,
    period: u64,
    policy: OverrunPolicy,
) -> LoopStats {
    let mut stats = LoopStats::new();
    let period_i = period as i64;
    for _ in 0..cycles {
        let Ok(woke) = wake_at(next, spin_ns) else {
            break;
        };
        let late = os::diff_ns(&woke, next).max(0) as u64;
        stats.record_wakeup(late, period);
        let done = os::monotonic_now();
        stats.record_compute(os::diff_ns(&done, &woke).max(0) as u64);
        *next = os::add_ns(next, period_i);
        if policy == OverrunPolicy::Skip {
            let behind = os::diff_ns(&done, next);
            if behind > 0 {
                let k = behind / period_i + 1;
                stats.skipped_deadlines += k as u64;
                *next = os::add_ns(next, k * period_i);
            }
        }
    }
    stats
}

fn log_event(ev: &Event, rate_hz: u32) {
    if let Event::Wait { cycle, event } = ev
        && let Some(reason) = event.reason
    {
        let why = match reason {
            Reason::FeaturesStale => "no valid camera frame yet (or too old)".to_owned(),
            Reason::FeaturesInvalid => {
                "the camera frames are rejected (see the rejection counts)".to_owned()
            }
            Reason::StereoMismatch => "the left and right features do not fit the rig's stereo \
                 geometry (cameras swapped? the same image twice? the wrong rig?): \
                 safety.epipolar_px, safety.stereo_max_depth_m"
                .to_owned(),
            Reason::JointStateStale => "no joint state yet (or too old)".to_owned(),
            Reason::JointStateInvalid => {
                "the joint states are rejected (see the rejection counts)".to_owned()
            }
            Reason::NearSingular => format!(
                "the view is ill-conditioned: conditioning {:.1} above safety.cond_enter \
                 (or the control law cannot be evaluated at this view)",
                event.conditioning
            ),
            other => other.name().to_owned(),
        };
        log::info!("waiting at cycle {cycle}: {} ({why})", reason.name());
    }
    if let Event::Lease { cycle, holder, own } = ev {
        match *holder {
            0 => log::info!("cycle {cycle}: the robot's command lease is free"),
            h if h == *own => log::info!(
                "cycle {cycle}: this controller holds the robot (lease session {h:#018x})"
            ),
            h => log::warn!(
                "cycle {cycle}: the robot is held by another controller (session {h:#018x}): \
                 not servoing"
            ),
        }
    }
    if let Event::ResetIgnored { state } = ev {
        log::info!(
            "fault reset requested (SIGUSR1) but no fault is latched (state {})",
            state.name()
        );
    }
    if let Event::Target { cycle, event } = ev {
        let kind = match TargetKind::from_u32(event.kind) {
            Some(TargetKind::Features) => "features",
            Some(TargetKind::Pose) => "pose",
            None => "unknown kind",
        };
        match event.outcome {
            Ok(()) => log::info!(
                "target seq {} ({kind}) accepted at cycle {cycle}: the new reference",
                event.seq
            ),
            Err(cause) => log::warn!(
                "target seq {} ({kind}) rejected at cycle {cycle} ({}): the reference is unchanged",
                event.seq,
                cause.name()
            ),
        }
    }
    if let Event::Transition {
        cycle,
        transition: t,
        cycles_since_features,
        conditioning,
    } = ev
    {
        let since_ms = if *cycles_since_features == u64::MAX {
            f64::INFINITY
        } else {
            *cycles_since_features as f64 * 1e3 / f64::from(rate_hz)
        };
        let msg = format!(
            "transition {} -> {} ({}) at cycle {cycle}; last valid frame {cycles_since_features} \
             cycles ({since_ms:.1} ms) ago; conditioning {conditioning:.1}",
            t.from.name(),
            t.to.name(),
            t.reason.name(),
        );
        match t.to {
            State::Fault => log::error!("{msg}"),
            State::Holding => log::warn!("{msg}"),
            _ => log::info!("{msg}"),
        }
    }
}

/// The status thread: publishes snapshots, logs transitions, turns SIGINT/SIGTERM into `stop`.
fn status_thread(
    domain: &Domain,
    rate_hz: u32,
    stop: &AtomicBool,
    rt_done: &AtomicBool,
    mut rx: Consumer<'_, Event>,
    published: &AtomicU64,
) -> Result<(), AppError> {
    let (node, _) = vcc_ipc::create_node(domain, STATUS_NODE_NAME).map_err(AppError::Ipc)?;
    let topic = Topic::<ControllerStatus>::open(&node, domain).map_err(AppError::Ipc)?;
    // Without a status publisher (another controller of the domain has the slot) the thread
    // still logs and watches for signals.
    let publisher = match topic.publisher() {
        Ok(p) => Some(p),
        Err(e) => {
            log::warn!("not publishing ControllerStatus: {e}");
            None
        }
    };
    loop {
        match vcc_ipc::node::wait(&node, Duration::from_millis(5)) {
            Ok(()) => {}
            Err(IpcError::TerminationRequested(_)) => {
                if !stop.swap(true, Ordering::Relaxed) {
                    log::info!("termination requested: ramping down");
                }
            }
            Err(e) => log::warn!("node wait: {e}"),
        }
        let finished = rt_done.load(Ordering::Acquire);
        while let Some(ev) = rx.dequeue() {
            log_event(&ev, rate_hz);
            if let (Event::Status(s), Some(publisher)) = (ev, &publisher) {
                match publisher.publish(&s) {
                    Ok(_) => {
                        published.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(e) => log::warn!("publishing status: {e}"),
                }
            }
        }
        if finished {
            // Let subscribers take the last status before the service goes.
            std::thread::sleep(Duration::from_millis(50));
            return Ok(());
        }
    }
}

/// Runs the process until SIGINT/SIGTERM (or `loop.duration_s`): returns the summary, or the
/// failure. The cycle is built by the caller (it owns the rig and the robot model).
pub fn run<C: LoopCycle + Send>(cfg: &Config, mut cycle: C) -> Result<Summary, AppError> {
    let domain = Domain::new(&cfg.ipc.domain).map_err(AppError::Ipc)?;
    cycle.set_session(vcc_ipc::lease::new_session_id());
    let stop = AtomicBool::new(false);
    let rt_done = AtomicBool::new(false);
    let published = AtomicU64::new(0);
    let mut queue: Box<Queue<Event, QUEUE>> = Box::new(Queue::new());
    let (tx, rx) = queue.split();
    let stack = (cfg.loop_.stack_prefault_kib * 4 * 1024).max(1 << 20);
    let result = std::thread::scope(|s| {
        let rt = std::thread::Builder::new()
            .name("vcc-rt-loop".into())
            .stack_size(stack)
            .spawn_scoped(s, || {
                let r = rt_thread(cfg, &domain, cycle, &stop, tx);
                rt_done.store(true, Ordering::Release);
                r
            })
            .map_err(|_| AppError::Panic)?;
        let st =
            s.spawn(|| status_thread(&domain, cfg.loop_.rate_hz, &stop, &rt_done, rx, &published));
        let r = rt.join().map_err(|_| AppError::Panic)?;
        match st.join() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => log::warn!("status thread: {e}"),
            Err(_) => log::warn!("status thread panicked"),
        }
        r
    });
    result.map(|(summary, _)| summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_no_work_loop_keeps_the_deadlines_and_measures_only_its_clock_reads() {
        let period = 1_000_000; // 1 kHz
        let start = os::monotonic_now();
        let mut next = start;
        let stats = no_work_loop(200, &mut next, 0, period, OverrunPolicy::Skip);
        assert_eq!(stats.compute.len(), 200);
        assert_eq!(stats.lateness.len(), 200);
        // 200 deadlines (and any skipped ones) later, never earlier.
        let advanced = os::diff_ns(&next, &start);
        let expected = (200 + stats.skipped_deadlines as i64) * period as i64;
        assert_eq!(advanced, expected);
        // Nothing but two clock reads between wake-up and "done": the compute times are
        // measured inside the cycles, so together they fit in the time the loop ran (a
        // property of what is measured, not a speed limit; hdrhistogram's 3 digits round up
        // by at most 0.1 %).
        let ran = os::diff_ns(&os::monotonic_now(), &start) as f64;
        let measured = stats.compute.mean() * stats.compute.len() as f64;
        assert!(measured <= ran * 1.001, "{measured} ns of {ran} ns");
        let now = os::monotonic_now();
        assert!(os::diff_ns(&now, &os::add_ns(&next, -(period as i64))) >= 0);
        // With a spin, the wake-up is never before the deadline.
        let mut next = os::monotonic_now();
        let spun = no_work_loop(20, &mut next, 200_000, period, OverrunPolicy::Late);
        assert_eq!(spun.compute.len(), 20);
        assert_eq!(spun.skipped_deadlines, 0);
    }
}
