//! The [`ControllerStatus`] (v2) of the loop: built from what the cycle already has, every
//! `loop.status_every` cycles, after the command is published (off the cycle's critical part).
//!
//! Building allocates nothing: the visual error and the conditioning are evaluated once more on
//! the held frame (the same `measure` and `factor` the control law uses, a few microseconds),
//! the timing percentiles are one pass over each pre-sized histogram
//! ([`hdrhistogram::Histogram::value_at_quantiles`]).

use vcc_core::control::Controller;
use vcc_core::so3;
use vcc_ipc::msgs::{ControllerState, ControllerStatus};
use vcc_ipc::reject::{RejectCause, RejectCounts};

use crate::app::LoopCycle;
use crate::cycle::{Counters, Cycle};
use crate::redundant::RedundantCycle;
use crate::safety::{Reason, State, Supervisor, Transition};
use crate::stats::LoopStats;
use crate::target::TargetCounters;
use vcc_core::control::VisualReference;
use vcc_ipc::msgs::{JointCommand, JointState};

/// What both cycles hand to [`StatusBuilder::common`].
struct Common<'a> {
    supervisor: &'a Supervisor,
    command: &'a JointCommand,
    conditioning: f64,
    since_features: u64,
    since_joint: u64,
    last_joint: Option<&'a JointState>,
    counters: &'a Counters,
    targets: TargetCounters,
}

impl<'a> Common<'a> {
    /// What `cycle` (of either joint count) has for the status.
    fn of<C: LoopCycle>(cycle: &'a C) -> Self {
        Self {
            supervisor: cycle.supervisor(),
            command: cycle.last_command(),
            conditioning: cycle.conditioning(),
            since_features: cycle.cycles_since_features(),
            since_joint: cycle.cycles_since_joint(),
            last_joint: cycle.last_joint(),
            counters: cycle.counters(),
            targets: cycle.target_counters(),
        }
    }
}

/// The visual error and `cond(J_X)` of a measurement of the held frame.
fn set_measurement(s: &mut ControllerStatus, m: &vcc_core::control::VisualMeasurement) {
    s.e = m.e.into();
    s.e_lin_px = m.e.fixed_rows::<3>(0).norm();
    s.e_ang_rad = m.e.fixed_rows::<3>(3).norm();
    s.cond_jx = m.cond_jx;
}

/// No visual error, `cond(J_X)` or `cond(J)` (NaN) until a measurement fills them.
fn clear_error(s: &mut ControllerStatus) {
    s.e = [f64::NAN; 6];
    s.e_lin_px = f64::NAN;
    s.e_ang_rad = f64::NAN;
    s.cond_jx = f64::NAN;
    s.cond_j = f64::NAN;
}

/// The reference's features and orientation (NaN without a VCC reference).
fn set_reference(s: &mut ControllerStatus, r: Option<&VisualReference>) {
    match r {
        Some(r) => {
            s.reference_xs = r.xs.into();
            s.reference_rotvec = so3::log(&r.r_s).map_or([f64::NAN; 3], Into::into);
        }
        None => {
            s.reference_xs = [f64::NAN; 3];
            s.reference_rotvec = [f64::NAN; 3];
        }
    }
}

/// The stable wire code of a [`Reason`] ([`vcc_ipc::msgs::status::CAUSE_NAMES`] index): its
/// index in [`Reason::ALL`] plus one (0 = none).
pub const fn cause_code(r: Reason) -> u32 {
    r.index() as u32 + 1
}

/// The wire code of an optional reason (0 = none).
fn code_of(r: Option<Reason>) -> u32 {
    r.map_or(0, cause_code)
}

/// The wire code of a [`vcc_core::control::ControllerKind`]
/// ([`vcc_ipc::msgs::status::CONTROLLER_NAMES`] index).
pub fn controller_code(k: vcc_core::control::ControllerKind) -> u32 {
    vcc_core::control::ControllerKind::ALL
        .iter()
        .position(|x| *x == k)
        .map_or(0, |i| i as u32)
}

fn rejects(c: &RejectCounts) -> [u64; vcc_ipc::msgs::status::REJECT_CAUSES] {
    let mut out = [0; vcc_ipc::msgs::status::REJECT_CAUSES];
    for (o, cause) in out.iter_mut().zip(RejectCause::ALL) {
        *o = c.get(cause);
    }
    out
}

/// Keeps the status between publications: its sequence number and the last transition.
#[derive(Debug, Clone, Copy)]
pub struct StatusBuilder {
    msg: ControllerStatus,
    last: Option<Transition>,
}

impl StatusBuilder {
    /// A builder for a loop of period `period_ns`.
    pub fn new(period_ns: u64) -> Self {
        Self {
            msg: ControllerStatus {
                period_ns,
                ..ControllerStatus::default()
            },
            last: None,
        }
    }

    /// Notes a state transition that happened at `cycle`.
    pub fn note_transition(&mut self, t: &Transition, cycle: u64) {
        self.last = Some(*t);
        self.msg.transitions += 1;
        self.msg.last_transition_cycle = cycle;
        self.msg.last_cause = cause_code(t.reason);
        self.msg.last_from = t.from.wire() as u32;
        self.msg.last_to = t.to.wire() as u32;
    }

    /// The last status built.
    pub fn last(&self) -> &ControllerStatus {
        &self.msg
    }

    /// The next status at `now_ns` (CLOCK_MONOTONIC, ns) from the cycle and the loop's timing.
    pub fn build(&mut self, cycle: &Cycle, stats: &LoopStats, now_ns: u64) -> ControllerStatus {
        cycle.fill_status(&mut self.msg);
        self.common(&Common::of(cycle), stats, now_ns);
        let s = &mut self.msg;
        let ctrl = cycle.controller();
        s.controller = controller_code(ctrl.kind());

        // The visual error, cond(J_X) and cond(J) of the held frame.
        clear_error(s);
        let q = cycle
            .last_joint()
            .map(|j| vcc_core::Vec6::from(vcc_ipc::msgs::first6(&j.q)));
        match (ctrl, cycle.held_features(), cycle.reference()) {
            (Controller::Classical(c), _, _) => {
                let d = c.diagnostics();
                s.e_lin_px = d.error_norm;
                s.cond_j = d.cond_j;
            }
            (_, Some(f), Some(r)) => {
                if let Ok(m) = ctrl.chain().measure(f, r) {
                    set_measurement(s, &m);
                    if let Some(q) = q {
                        s.cond_j = ctrl
                            .chain()
                            .factor(&q, &m.p_o)
                            .map_or(f64::INFINITY, |fac| fac.cond_j());
                    }
                }
            }
            _ => {}
        }
        set_reference(s, cycle.reference());

        // The adaptive estimate.
        if let Controller::Smc(smc) = ctrl {
            let (th, th0) = (smc.theta_hat(), smc.theta0());
            let d = th - th0;
            s.theta_count = th.len() as u32;
            s.theta_dev_norm = d.norm();
            let n0 = th0.norm();
            s.theta_rel_dev = if n0 > 0.0 { d.norm() / n0 } else { f64::NAN };
            s.theta_max_abs_dev = d.amax();
            for (i, m) in s.theta_masses.iter_mut().enumerate() {
                *m = th.get(10 * i).copied().unwrap_or(f64::NAN);
            }
        }
        *s
    }

    /// The next status of the 7-joint cycle at `now_ns` (CLOCK_MONOTONIC, ns): as
    /// [`StatusBuilder::build`], the controller code `kinematic` (the redundant kinematic law),
    /// `e` the 6-D visual error of the held frame, `cond_j` the 6x7 Jacobian's of the last law
    /// evaluation; `command` carries the first 6 of the 7 joint velocities (the wire's v2
    /// status is 6-wide).
    pub fn build_redundant(
        &mut self,
        cycle: &RedundantCycle,
        stats: &LoopStats,
        now_ns: u64,
    ) -> ControllerStatus {
        cycle.fill_status(&mut self.msg);
        self.common(&Common::of(cycle), stats, now_ns);
        let s = &mut self.msg;
        s.controller = controller_code(vcc_core::control::ControllerKind::Kinematic);
        clear_error(s);
        if let Some(f) = cycle.held_features()
            && let Ok(m) = cycle.law().measure(f, cycle.reference())
        {
            set_measurement(s, &m);
            s.cond_j = cycle.law().diagnostics().cond_j;
        }
        set_reference(s, Some(cycle.reference()));
        *s
    }

    /// The parts of the status both cycles fill alike: sequence, time, timing, state, wait
    /// cause, command, conditioning, ages, rejection counts, targets.
    fn common(&mut self, c: &Common<'_>, stats: &LoopStats, now_ns: u64) {
        let s = &mut self.msg;
        s.seq += 1;
        s.t_ns = now_ns;
        stats.fill_status(s);
        if self.last.is_none() {
            s.last_from = s.state;
            s.last_to = s.state;
        }
        // Why it is not running.
        let sup = c.supervisor;
        s.wait_cause = match sup.state() {
            State::Servoing => 0,
            State::Waiting => code_of(sup.wait_reason()),
            State::Holding => code_of(self.last.map(|t| t.reason)),
            State::Fault => code_of(sup.fault()),
        };
        s.command_seq = c.command.seq;
        s.command_mode = c.command.mode;
        s.command = vcc_ipc::msgs::first6(&c.command.values);
        s.conditioning = c.conditioning;
        s.cycles_since_features = c.since_features;
        s.cycles_since_joint_state = c.since_joint;
        s.joint_state_age_ns = c
            .last_joint
            .map_or(u64::MAX, |j| now_ns.saturating_sub(j.t_ns));
        s.feature_rejects = rejects(&c.counters.feature_rejects);
        s.joint_state_rejects = rejects(&c.counters.joint_rejects);
        s.target_rejects = rejects(&c.targets.rejects);
        s.targets_accepted = c.targets.accepted;
        s.target_seq = c.targets.seq;

        let q3 = [0.5, 0.99, 0.999];
        let mut p = [0u64; 3];
        for (o, v) in p.iter_mut().zip(stats.compute.value_at_quantiles(q3)) {
            *o = v;
        }
        [s.compute_p50_ns, s.compute_p99_ns, s.compute_p999_ns] = p;
        for (o, v) in p.iter_mut().zip(stats.lateness.value_at_quantiles(q3)) {
            *o = v;
        }
        [s.lateness_p50_ns, s.lateness_p99_ns, s.lateness_p999_ns] = p;
    }

    /// The final status of a run: the last one built with the state `Fault` if a fault is
    /// latched, else `Stopped`.
    pub fn final_status(&self, faulted: bool) -> ControllerStatus {
        let mut last = self.msg;
        last.state = if faulted {
            ControllerState::Fault as u32
        } else {
            ControllerState::Stopped as u32
        };
        last
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vcc_ipc::msgs::status::{CAUSE_NAMES, CONTROLLER_NAMES};

    #[test]
    fn cause_codes_name_the_reasons() {
        assert_eq!(CAUSE_NAMES.len(), Reason::ALL.len() + 1);
        for r in Reason::ALL {
            assert_eq!(CAUSE_NAMES[cause_code(r) as usize], r.name());
        }
    }

    #[test]
    fn controller_codes_name_the_kinds() {
        for k in vcc_core::control::ControllerKind::ALL {
            assert_eq!(CONTROLLER_NAMES[controller_code(k) as usize], k.name());
        }
    }

    #[test]
    fn reject_arrays_follow_the_causes() {
        let mut c = RejectCounts::default();
        c.add(RejectCause::Stale);
        c.add(RejectCause::Stale);
        c.add(RejectCause::Other);
        let a = rejects(&c);
        assert_eq!(a[RejectCause::Stale.index()], 2);
        assert_eq!(a[RejectCause::Other.index()], 1);
        assert_eq!(a.iter().sum::<u64>(), 3);
    }
}
