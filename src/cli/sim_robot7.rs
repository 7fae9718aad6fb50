//! `vcc sim-robot` with a 7-joint arm (e.g. `--robot robots/panda.urdf`): a kinematic plant.
//!
//! The joints follow the commanded velocity exactly (`q += v dt`, each `|v_i|` clamped to the
//! model's speed limit, `q` stopped at the model's position limits like a hard stop): the plant
//! of `vcc_sim::redundant_scenario`, here as a process. Same services, command lease,
//! validation (7 joints, the model's speed and effort limits) and command timeout as the 6-joint
//! plant; `vcc.JointState.v3` with `joints = 7` (tau = 0: a kinematic plant has no torques).
//! Torque commands are refused (counted as rejected): the rigid-body 7-joint plant is not built
//! yet.

use std::io::Write;
use std::time::Duration;

use vcc_core::pose::Pose;
use vcc_core::robot::JointVec;
use vcc_ipc::Message;
use vcc_ipc::clock::monotonic_ns;
use vcc_ipc::lease::LeaseEnd;
use vcc_ipc::msgs::{CommandMode, JointCommand, JointState, MarkerPose};
use vcc_ipc::validate::{JointCommandRules, Validator};
use vcc_rt::redundant::{JOINTS7, RedundantSetup};

use super::Failure;
use super::ipc_common::{self, Ticker, deadline, ipc, period_of};
use super::sim_robot::{BackendArg, NODE_NAME, SimRobotArgs};

fn core_failure(what: &str, e: vcc_core::Error) -> Failure {
    Failure::other(anyhow::anyhow!("{what}: {e:?}"))
}

/// One tick of the kinematic plant: `q += clamp(v, +-speed) dt` within `[q_min, q_max]`;
/// returns the velocity the joints actually had (0 at a position limit it pushes against).
pub fn kinematic_step(
    q: &mut [f64; JOINTS7],
    v: &[f64; JOINTS7],
    speed: &[f64; JOINTS7],
    q_min: &[f64; JOINTS7],
    q_max: &[f64; JOINTS7],
    dt: f64,
) -> [f64; JOINTS7] {
    let mut qdot = [0.0; JOINTS7];
    for j in 0..JOINTS7 {
        let vj = if v[j].is_finite() {
            v[j].clamp(-speed[j], speed[j])
        } else {
            0.0
        };
        let next = (q[j] + vj * dt).clamp(q_min[j], q_max[j]);
        qdot[j] = (next - q[j]) / dt;
        q[j] = next;
    }
    qdot
}

/// Runs `vcc sim-robot` for a 7-joint set-up (builtin backend only).
pub fn run(
    args: &SimRobotArgs,
    setup: &RedundantSetup,
    out: &mut dyn Write,
) -> Result<(), Failure> {
    if args.backend != BackendArg::Builtin {
        return Err(Failure::usage(anyhow::anyhow!(
            "--backend mujoco: not available for a 7-joint arm yet (the built-in kinematic \
             plant only)"
        )));
    }
    let domain = args.domain.resolve()?;
    let period = period_of(args.rate, "--rate")?;
    let (timeout_ns, mut lease) = args.timing()?;
    let dt = period.as_secs_f64();
    let chain = &setup.arm.chain;
    let pos = chain.position_limits();
    let q_min: [f64; JOINTS7] = core::array::from_fn(|j| pos.min[j]);
    let q_max: [f64; JOINTS7] = core::array::from_fn(|j| pos.max[j]);
    let speed: [f64; JOINTS7] = core::array::from_fn(|j| chain.limits().speed[j]);
    let effort: [f64; JOINTS7] = core::array::from_fn(|j| chain.limits().torque[j]);
    let t_fo =
        Pose::new(setup.mount.rot_fo, setup.mount.r_fo).map_err(|e| core_failure("mount", e))?;

    let node = ipc_common::start_node(&domain, NODE_NAME)?;
    let state_topic = ipc_common::open::<JointState>(&node, &domain)?;
    let pose_topic = ipc_common::open::<MarkerPose>(&node, &domain)?;
    let cmd_topic = ipc_common::open::<JointCommand>(&node, &domain)?;
    let state_pub = state_topic.publisher().map_err(ipc)?;
    let pose_pub = pose_topic.publisher().map_err(ipc)?;
    let cmd_sub = cmd_topic.subscriber(None).map_err(ipc)?;
    let mut validator =
        Validator::<JointCommand>::new(JointCommandRules::UR5.with_limits(effort, speed));

    let mut q: [f64; JOINTS7] = core::array::from_fn(|j| setup.q_start[j]);
    let mut active = CommandMode::Hold;
    let mut values = [0.0; JOINTS7];
    let mut last_cmd_ns = 0u64;
    let mut last_cmd_seq = 0u64;
    let mut timeouts = 0u64;
    let mut torque_refused = 0u64;
    let mut rejected_shown = 0u64;
    let mut seq = 0u64;
    let end = deadline(args.duration);
    let mut ticker = Ticker::new(period);
    let mut next_status = Duration::from_secs(1);
    writeln!(
        out,
        "sim-robot: {} Hz, rig `{}`, 7-joint kinematic plant ({}), publishing {} and {}, \
         commands on {}\nsim-robot: {}",
        args.rate,
        setup.rig.name,
        setup.arm.name,
        domain.service_name_string(JointState::SERVICE),
        domain.service_name_string(MarkerPose::SERVICE),
        domain.service_name_string(JointCommand::SERVICE),
        setup.base_summary(),
    )?;
    out.flush()?;

    loop {
        let now = monotonic_ns();
        if let Some(end) = lease.expire(now, |p| cmd_topic.has_publisher(p)) {
            active = CommandMode::Hold;
            let (h, why) = match end {
                LeaseEnd::Silent(h) => (h, "silent"),
                LeaseEnd::PublisherGone(h) => (h, "its publisher is gone"),
            };
            eprintln!(
                "sim-robot: lease of session {:#018x} ended after {:.3} s ({why}): holding",
                h.session,
                now.saturating_sub(h.since_ns) as f64 * 1e-9
            );
        }
        while let Some(r) = cmd_sub.receive().map_err(ipc)? {
            let checked = lease
                .admit(r.msg.session, r.origin, now)
                .and_then(|()| validator.accept(&r, now));
            match checked {
                Ok(_) if r.msg.command_mode() == Some(CommandMode::Torque) => {
                    torque_refused += 1;
                    if rejected_shown < 10 {
                        eprintln!(
                            "sim-robot: refused torque command seq {}: the 7-joint plant is \
                             kinematic",
                            r.msg.seq
                        );
                        rejected_shown += 1;
                    }
                }
                Ok(_) => {
                    if let Some(h) = lease.commit(r.msg.session, r.origin, now) {
                        eprintln!(
                            "sim-robot: lease granted to session {:#018x} (publisher {:#x})",
                            h.session, h.origin.0
                        );
                    }
                    active = r.msg.command_mode().unwrap_or(CommandMode::Hold);
                    values = core::array::from_fn(|j| r.msg.values[j]);
                    last_cmd_ns = now;
                    last_cmd_seq = r.msg.seq;
                }
                Err(e) => {
                    if rejected_shown < 10 {
                        eprintln!("sim-robot: rejected command seq {}: {e}", r.msg.seq);
                        rejected_shown += 1;
                    }
                }
            }
        }
        if active != CommandMode::Hold && now.saturating_sub(last_cmd_ns) > timeout_ns {
            active = CommandMode::Hold;
            timeouts += 1;
        }
        let v = match active {
            CommandMode::Velocity => values,
            CommandMode::Hold | CommandMode::Torque => [0.0; JOINTS7],
        };
        let qdot = kinematic_step(&mut q, &v, &speed, &q_min, &q_max, dt);
        seq += 1;
        let t_ns = monotonic_ns();
        let mut js = JointState {
            t_ns,
            seq,
            last_command_seq: last_cmd_seq,
            lease_session: lease.session(),
            mode: active as u32,
            joints: JOINTS7 as u32,
            ..JointState::default()
        };
        js.q[..JOINTS7].copy_from_slice(&q);
        js.qdot[..JOINTS7].copy_from_slice(&qdot);
        state_pub.publish(&js).map_err(ipc)?;
        let flange = chain
            .flange(&JointVec::<JOINTS7>::from(q))
            .map_err(|e| core_failure("kinematics", e))?;
        let marker = setup.base.compose(&flange).compose(&t_fo);
        let p = marker.t;
        let mp = MarkerPose {
            t_ns,
            seq,
            position: [p.x, p.y, p.z],
            rotation: vcc_ipc::msgs::rotation_rows(&marker.r),
        };
        pose_pub.publish(&mp).map_err(ipc)?;

        if !args.quiet && ticker.elapsed() >= next_status {
            next_status += Duration::from_secs(1);
            let s = validator.stats();
            writeln!(
                out,
                "sim-robot: t={:.0} s seq={} mode={} q=[{}] commands={} rejected={} \
                 torque_refused={torque_refused} timeouts={} missed_ticks={} lease={:#018x}",
                ticker.elapsed().as_secs_f64(),
                seq,
                active.name(),
                q.iter()
                    .map(|x| format!("{x:.3}"))
                    .collect::<Vec<_>>()
                    .join(","),
                s.accepted,
                s.rejected,
                timeouts,
                ticker.missed,
                lease.session(),
            )?;
            out.flush()?;
        }
        if end.is_some_and(|e| std::time::Instant::now() >= e) || !ticker.wait(&node)? {
            break;
        }
    }
    let s = validator.stats();
    writeln!(
        out,
        "sim-robot: stopped after {seq} ticks; commands accepted {} rejected {} (torque refused \
         {torque_refused}); {timeouts} command timeouts; {} missed ticks; q=[{}]",
        s.accepted,
        s.rejected + lease.stats().denied(),
        ticker.missed,
        q.iter()
            .map(|x| format!("{x:.4}"))
            .collect::<Vec<_>>()
            .join(",")
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kinematic_plant_integrates_clamps_speed_and_stops_at_the_limits() {
        let speed = [1.0; JOINTS7];
        let q_min = [-1.0; JOINTS7];
        let q_max = [1.0; JOINTS7];
        let mut q = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.9995];
        let v = [0.5, -2.0, 0.0, f64::NAN, 0.0, 0.0, 1.0];
        let qdot = kinematic_step(&mut q, &v, &speed, &q_min, &q_max, 1e-3);
        assert_eq!(q[0], 0.5e-3);
        assert_eq!(q[1], -1e-3); // clamped to the speed limit
        assert_eq!(q[3], 0.0); // not finite: no motion
        assert_eq!(q[6], 1.0); // stopped at the limit
        assert!((qdot[6] - 0.5).abs() < 1e-9, "{}", qdot[6]);
        assert!((qdot[1] + 1.0).abs() < 1e-12);
    }
}
