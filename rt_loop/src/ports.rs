//! The iceoryx2 ports of the real-time thread and one full cycle over them: take the newest
//! sample of each input without blocking, step the [`Cycle`], publish the command.
//!
//! Nothing here allocates after [`CyclePorts::update_connections`] (`tests/no_alloc_rt.rs`).

use vcc_ipc::msgs::{JointCommand, JointState, StereoFeatures, Target};
use vcc_ipc::{Publisher, Received, Subscriber};

use crate::cycle::{Counters, Cycle, TargetEvent, WaitEvent};
use crate::safety::Transition;

/// What [`CyclePorts::run_cycle`] has for the log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleEvents {
    /// The state transition, if any.
    pub transition: Option<Transition>,
    /// The target received this cycle, if any.
    pub target: Option<TargetEvent>,
    /// The wait reason changed this cycle, if it did.
    pub wait: Option<WaitEvent>,
    /// The phases' durations (profiling on), ns.
    pub phases: Option<Phases>,
}

/// Durations of the phases of one cycle, ns (`loop.profile`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Phases {
    /// Wake-up to the samples taken (the iceoryx2 receive calls).
    pub receive: u64,
    /// Validation of the samples (and, for the VCC kinds, their features).
    pub validation: u64,
    /// The control law (or, outside Servoing, the conditioning of the view).
    pub controller: u64,
    /// The target intake, command shaping, the safety state machine and the command message.
    pub shaping: u64,
    /// The iceoryx2 publish of the command.
    pub publish: u64,
    /// When the command was published, ns (`CLOCK_MONOTONIC`; the bookkeeping runs from here).
    pub end_ns: u64,
}

impl Phases {
    /// The phases of a cycle from its clock reads (ns, `CLOCK_MONOTONIC`): the wake-up, the
    /// samples taken, the step done and the command published, with the step's own
    /// validation and controller durations `inner` (ns); the shaping is the rest of the step.
    pub fn of(clocks: [u64; 4], inner: [u64; 2]) -> Self {
        let [woke, t_recv, t_step, t_pub] = clocks;
        Self {
            receive: t_recv.saturating_sub(woke),
            validation: inner[0],
            controller: inner[1],
            shaping: t_step
                .saturating_sub(t_recv)
                .saturating_sub(inner[0] + inner[1]),
            publish: t_pub.saturating_sub(t_step),
            end_ns: t_pub,
        }
    }
}

/// The newest sample of `sub`, counting older ones in `skipped` and errors in `errors`. A
/// subscriber with a buffer of one sample holds only the newest (the services overflow safely:
/// a new sample replaces the held one), so one `receive` takes it and the draining call that
/// would find the buffer empty is not made (`vcc bench ipc-floor` times that call: about a
/// microsecond on a core woken from a 1 ms sleep); a larger buffer is drained.
fn newest<M: vcc_ipc::Message>(
    sub: &Subscriber<M>,
    skipped: &mut u64,
    errors: &mut u64,
) -> Option<Received<M>> {
    let r = if sub.buffer_size() == 1 {
        sub.receive().map(|r| r.map(|r| (r, 0)))
    } else {
        sub.receive_latest()
    };
    match r {
        Ok(Some((r, n))) => {
            *skipped += n as u64;
            Some(r)
        }
        Ok(None) => None,
        Err(_) => {
            *errors += 1;
            None
        }
    }
}

/// The iceoryx2 ports of the real-time thread (created before arming, on that thread).
#[derive(Debug)]
pub struct CyclePorts {
    /// Stereo features in.
    pub features: Subscriber<StereoFeatures>,
    /// Joint state in.
    pub joints: Subscriber<JointState>,
    /// Joint commands out.
    pub commands: Publisher<JointCommand>,
    /// Servo targets in.
    pub targets: Subscriber<Target>,
}

/// The newest samples of one poll.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Polled {
    /// Newest features.
    pub features: Option<Received<StereoFeatures>>,
    /// Newest joint state.
    pub joint: Option<Received<JointState>>,
    /// Newest target.
    pub target: Option<Received<Target>>,
}

impl CyclePorts {
    /// Takes the newest sample of each input without blocking; older ones are counted as skipped
    /// in `counters`, receive errors too.
    pub fn poll(&self, counters: &mut Counters) -> Polled {
        self.poll_some(counters, true)
    }

    /// [`CyclePorts::poll`], with the Target service only if `with_target` (it is polled at a
    /// lower rate, `loop.target_every`).
    pub fn poll_some(&self, counters: &mut Counters, with_target: bool) -> Polled {
        let features = newest(
            &self.features,
            &mut counters.features_skipped,
            &mut counters.receive_errors,
        );
        let joint = newest(
            &self.joints,
            &mut counters.joints_skipped,
            &mut counters.receive_errors,
        );
        // Only the newest target counts: older ones were replaced before they took effect.
        let target = if with_target {
            let mut skipped = 0;
            newest(&self.targets, &mut skipped, &mut counters.receive_errors)
        } else {
            None
        };
        Polled {
            features,
            joint,
            target,
        }
    }

    /// Publishes a command, counting success or failure.
    pub fn publish(&self, cmd: &JointCommand, counters: &mut Counters) {
        match self.commands.publish(cmd) {
            Ok(_) => counters.commands_sent += 1,
            Err(_) => counters.commands_failed += 1,
        }
    }

    /// Connects to peers that appeared (allocates: only before arming).
    pub fn update_connections(&self) -> vcc_ipc::Result<()> {
        self.features.update_connections()?;
        self.joints.update_connections()?;
        self.targets.update_connections()?;
        self.commands.update_connections()
    }

    /// A full cycle: poll (the Target service every `target_every` cycles), take a new
    /// target, step, publish. With the cycle's profiling on, the phases' durations are in
    /// [`CycleEvents::phases`].
    pub fn run_cycle(
        &self,
        cycle: &mut Cycle,
        now_ns: u64,
        consecutive_overruns: u32,
        target_every: u64,
    ) -> CycleEvents {
        let with_target = cycle.counters.cycles.is_multiple_of(target_every.max(1));
        let p = self.poll_some(&mut cycle.counters, with_target);
        let t_recv = cycle.profile_clock();
        let target = cycle.intake_target(p.target, now_ns);
        let out = cycle.step(now_ns, p.features, p.joint, consecutive_overruns);
        let t_step = cycle.profile_clock();
        self.publish(&out.command, &mut cycle.counters);
        let t_pub = cycle.profile_clock();
        let phases = cycle
            .profiling()
            .then(|| Phases::of([now_ns, t_recv, t_step, t_pub], cycle.step_phases()));
        CycleEvents {
            transition: out.transition,
            target,
            wait: cycle.wait_event(),
            phases,
        }
    }
}
