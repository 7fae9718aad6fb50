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
        let features = match self.features.receive_latest() {
            Ok(Some((r, skipped))) => {
                counters.features_skipped += skipped as u64;
                Some(r)
            }
            Ok(None) => None,
            Err(_) => {
                counters.receive_errors += 1;
                None
            }
        };
        let joint = match self.joints.receive_latest() {
            Ok(Some((r, skipped))) => {
                counters.joints_skipped += skipped as u64;
                Some(r)
            }
            Ok(None) => None,
            Err(_) => {
                counters.receive_errors += 1;
                None
            }
        };
        // Only the newest target counts: older ones were replaced before they took effect.
        let target = match self.targets.receive_latest() {
            Ok(r) => r.map(|(r, _)| r),
            Err(_) => {
                counters.receive_errors += 1;
                None
            }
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

    /// A full cycle: poll, take a new target, step, publish.
    pub fn run_cycle(
        &self,
        cycle: &mut Cycle,
        now_ns: u64,
        consecutive_overruns: u32,
    ) -> CycleEvents {
        let p = self.poll(&mut cycle.counters);
        let target = cycle.intake_target(p.target, now_ns);
        let out = cycle.step(now_ns, p.features, p.joint, consecutive_overruns);
        self.publish(&out.command, &mut cycle.counters);
        CycleEvents {
            transition: out.transition,
            target,
            wait: cycle.wait_event(),
        }
    }
}
