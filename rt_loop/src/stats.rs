//! Wake-up lateness and compute-time statistics of the loop, in histograms sized before the loop
//! starts (recording allocates nothing).

use hdrhistogram::Histogram;
use vcc_ipc::msgs::ControllerStatus;

/// Wake-up lateness and compute time, pre-sized histograms (1 ns to 10 s, 3 digits), overruns.
#[derive(Debug, Clone)]
pub struct LoopStats {
    /// Wake-up lateness (actual - deadline), ns.
    pub lateness: Histogram<u64>,
    /// Compute time of the cycle (wake-up to command published), ns.
    pub compute: Histogram<u64>,
    /// Cycles whose deadline was missed (the wake-up came after the next deadline).
    pub overruns: u64,
    /// Deadlines skipped by re-phasing.
    pub skipped_deadlines: u64,
    /// Current run of consecutive overruns.
    pub consecutive: u32,
    /// Longest run.
    pub max_consecutive: u32,
    /// Last lateness, ns.
    pub lateness_last: u64,
    /// Last compute time, ns.
    pub compute_last: u64,
}

impl LoopStats {
    /// Empty statistics (allocates the histograms: before arming).
    pub fn new() -> Self {
        let h = || {
            Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)
                .expect("1 ns .. 10 s with 3 digits is a valid histogram range")
        };
        Self {
            lateness: h(),
            compute: h(),
            overruns: 0,
            skipped_deadlines: 0,
            consecutive: 0,
            max_consecutive: 0,
            lateness_last: 0,
            compute_last: 0,
        }
    }

    /// Notes a wake-up `late_ns` after its deadline, with period `period_ns`; returns whether
    /// it was an overrun (later than one period). Only counters change here: the histogram takes
    /// the value in [`LoopStats::record_compute`], after the command is out.
    pub fn record_wakeup(&mut self, late_ns: u64, period_ns: u64) -> bool {
        self.lateness_last = late_ns;
        let overrun = late_ns >= period_ns;
        if overrun {
            self.overruns += 1;
            self.consecutive = self.consecutive.saturating_add(1);
            self.max_consecutive = self.max_consecutive.max(self.consecutive);
        } else {
            self.consecutive = 0;
        }
        overrun
    }

    /// Records a compute time and the cycle's wake-up lateness (bookkeeping after the publish).
    pub fn record_compute(&mut self, ns: u64) {
        self.compute_last = ns;
        self.compute.saturating_record(ns.max(1));
        self.lateness.saturating_record(self.lateness_last.max(1));
    }

    /// Fills the timing part of a [`ControllerStatus`].
    pub fn fill_status(&self, s: &mut ControllerStatus) {
        s.overruns = self.overruns;
        s.consecutive_overruns = self.consecutive;
        s.max_consecutive_overruns = self.max_consecutive;
        s.compute_last_ns = self.compute_last;
        s.compute_max_ns = self.compute.max();
        s.lateness_last_ns = self.lateness_last;
        s.lateness_max_ns = self.lateness.max();
    }
}

impl Default for LoopStats {
    fn default() -> Self {
        Self::new()
    }
}

/// Per-phase durations of the cycle (`loop.profile`), pre-sized histograms like [`LoopStats`].
#[derive(Debug, Clone)]
pub struct PhaseStats {
    /// One histogram per phase, in the order of [`PhaseStats::NAMES`], ns.
    pub phases: [Histogram<u64>; 6],
}

impl PhaseStats {
    /// The phases: receive, validation, controller, shaping (with the safety machine and the
    /// target intake), publish, bookkeeping (events, status, statistics).
    pub const NAMES: [&'static str; 6] = [
        "receive",
        "validation",
        "controller",
        "shaping",
        "publish",
        "bookkeeping",
    ];

    /// Empty statistics (allocates: before arming).
    pub fn new() -> Self {
        let h = || {
            Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)
                .expect("1 ns .. 10 s with 3 digits is a valid histogram range")
        };
        Self {
            phases: [h(), h(), h(), h(), h(), h()],
        }
    }

    /// Records one cycle's phases (`bookkeeping` last, measured by the caller), ns.
    pub fn record(&mut self, p: &crate::ports::Phases, bookkeeping: u64) {
        let v = [
            p.receive,
            p.validation,
            p.controller,
            p.shaping,
            p.publish,
            bookkeeping,
        ];
        for (h, x) in self.phases.iter_mut().zip(v) {
            h.saturating_record(x.max(1));
        }
    }
}

impl Default for PhaseStats {
    fn default() -> Self {
        Self::new()
    }
}
