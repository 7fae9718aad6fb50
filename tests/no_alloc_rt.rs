//! The real-time cycle of `vcc-rt` does not allocate: 10,000 cycles of poll (iceoryx2 receive of
//! the newest joint state and features), validation, the control law, the safety state machine,
//! command shaping and publication (iceoryx2 loan/write/send), all in-process, under
//! `assert_no_alloc` (own test binary so `AllocDisabler` is the global allocator; warn mode
//! counts violations).
//!
//! The run also goes through the state machine on the way: Waiting -> Servoing, a NaN frame
//! (rejected, Holding, recovery), a frame with left and right swapped (rejected by the stereo
//! consistency check, Holding, recovery), a duplicated frame (rejected, no hold), a camera
//! silence (stale, Holding, recovery), a frame and a joint state read after their age limits
//! (rejected as stale, Holding, recovery); the clock is
//! synthetic (1 ms per cycle), so the test asserts counts and order, never wall-clock times.

mod ipc_support;

use assert_no_alloc::{AllocDisabler, assert_no_alloc, reset_violation_count, violation_count};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::rigs::rig_o;
use vcc_core::{Vec3, Vec6};
use vcc_ipc::Topic;
use vcc_ipc::msgs::{
    CommandMode, JointCommand, JointState, StereoFeatures, Target, TargetFrame, TargetKind,
};
use vcc_ipc::reject::RejectCause;
use vcc_ipc::validate::TargetRules;
use vcc_rt::config::Config;
use vcc_rt::controller::{build, goal};
use vcc_rt::cycle::Cycle;
use vcc_rt::ports::CyclePorts;
use vcc_rt::safety::{Reason, State};
use vcc_rt::target::{TargetIntake, reference_of_pose};
use vcc_sim::ur5::Q_START;
use vcc_sim::ur5_scenario::{Ur5Scene, tuned_smc};

#[global_allocator]
static A: AllocDisabler = AllocDisabler;

const N: u64 = 10_000;
const PERIOD_NS: u64 = 1_000_000;
const T0: u64 = 1_000_000_000_000;

/// The loop's ports on `domain` and the test's side of them (producers of frames, joint
/// states and targets, a command watcher), all connected.
struct Harness {
    node: vcc_ipc::IpcNode,
    f_pub: vcc_ipc::Publisher<StereoFeatures>,
    j_pub: vcc_ipc::Publisher<JointState>,
    t_pub: vcc_ipc::Publisher<Target>,
    c_sub: vcc_ipc::Subscriber<JointCommand>,
    ports: CyclePorts,
}

impl Harness {
    fn new(domain: &vcc_ipc::Domain, name: &str) -> Self {
        let (node, _) = vcc_ipc::create_node(domain, name).unwrap();
        let f_t = Topic::<StereoFeatures>::open(&node, domain).unwrap();
        let j_t = Topic::<JointState>::open(&node, domain).unwrap();
        let c_t = Topic::<JointCommand>::open(&node, domain).unwrap();
        let t_t = Topic::<Target>::open(&node, domain).unwrap();
        let t_pub = t_t.publisher().unwrap();
        let f_pub = f_t.publisher().unwrap();
        let j_pub = j_t.publisher().unwrap();
        let c_sub = c_t.subscriber(None).unwrap();
        let ports = CyclePorts {
            features: f_t.subscriber(Some(1)).unwrap(),
            joints: j_t.subscriber(Some(1)).unwrap(),
            commands: c_t.publisher().unwrap(),
            targets: t_t.subscriber(None).unwrap(),
        };
        t_pub.update_connections().unwrap();
        f_pub.update_connections().unwrap();
        j_pub.update_connections().unwrap();
        ports.update_connections().unwrap();
        c_sub.update_connections().unwrap();
        Self {
            node,
            f_pub,
            j_pub,
            t_pub,
            c_sub,
            ports,
        }
    }
}

fn run(kind: &str, hold: &str) {
    let td = ipc_support::TestDomain::new(&format!("noalloc-{kind}-{hold}"));
    let domain = td.domain();
    // The classical run also times its phases (loop.profile): the clock reads allocate nothing.
    let profile = kind == "classical";
    let cfg = Config::from_toml(&format!(
        "[loop]\nprofile = {profile}\n[controller]\nkind = \"{kind}\"\n[safety]\ntorque_hold = \"{hold}\"\n"
    ))
    .unwrap();
    let rig = rig_o().unwrap();
    let scene = Ur5Scene::new("o", rig, rig).unwrap();
    let chain = scene.visual_chain().unwrap();
    let g = goal(&cfg, &chain).unwrap();
    let goal_pose = g.pose;
    let ctrl = build(&cfg, chain, tuned_smc(chain.chain()), &g).unwrap();
    let mut cycle = Cycle::new(
        &cfg,
        ctrl,
        &g,
        cfg.feature_rules(&rig.rig),
        cfg.joint_state_rules(),
        TargetIntake::new(
            TargetRules::for_rig(&rig.rig),
            rig.world,
            SquareMarker::default(),
        ),
    );

    let Harness {
        node,
        f_pub,
        j_pub,
        t_pub,
        c_sub,
        ports,
    } = Harness::new(&domain, "ut-rt-noalloc");

    // The frame of the arm at rest at Q_START (the controller then commands towards the goal).
    let q = Vec6::from(Q_START);
    let pose = chain.marker_pose(&q).unwrap();
    let obs =
        StereoObservation::project(&rig.rig, &SquareMarker::default(), &pose.t, &pose.r).unwrap();
    let mut frame = StereoFeatures::default();
    frame.set_observation(&obs);
    let mut nan_frame = StereoFeatures::default();
    nan_frame.set_observation(&obs);
    nan_frame.left[1] = [f64::NAN, 10.0];
    let swapped_frame = StereoFeatures {
        left: frame.right,
        right: frame.left,
        ..frame
    };

    // Targets during the run: at 6000 a pose 1 cm beside the goal, at 6300 one with a NaN
    // position (rejected), at 6600 the same goal as desired pixels (accepted).
    let mut pose_target = Target {
        kind: TargetKind::Pose as u32,
        frame: TargetFrame::Rig as u32,
        position: (goal_pose.t + Vec3::new(0.01, 0.0, 0.0)).into(),
        rotation: vcc_ipc::msgs::rotation_rows(&goal_pose.r),
        ..Target::default()
    };
    let mut nan_target = pose_target;
    nan_target.position[1] = f64::NAN;
    let mut pixel_target = Target {
        kind: TargetKind::Features as u32,
        ..Target::default()
    };
    pixel_target.set_observation(
        &StereoObservation::project(
            &rig.rig,
            &SquareMarker::default(),
            &Vec3::from(pose_target.position),
            &goal_pose.r,
        )
        .unwrap(),
    );
    let mut tseq = 0u64;
    let mut fseq = 0u64;
    let mut jseq = 0u64;
    let mut received = 0u64;
    let mut torque_seen = false;
    let mut non_torque_after = 0u64;
    let mut non_finite = 0u64;
    // The ControllerStatus v2 built every 100 cycles, as the loop does after the publish.
    let mut status = vcc_rt::status::StatusBuilder::new(PERIOD_NS);
    let mut stats = vcc_rt::stats::LoopStats::new();
    let mut last_status = vcc_ipc::msgs::ControllerStatus::default();
    let mut step = |k: u64| {
        let now = T0 + k * PERIOD_NS;
        jseq += 1;
        // One joint state read 30 ms after it was sampled (limit 20 ms) at cycle 8000.
        let t_joint = if k == 8000 { now - 30_000_000 } else { now };
        j_pub
            .publish(&JointState {
                t_ns: t_joint,
                seq: jseq,
                joints: 6,
                q: vcc_ipc::msgs::joint_array(&Q_START),
                ..JointState::default()
            })
            .unwrap();
        // 30 Hz frames, 33 ms latency; a NaN frame at 3003; a swapped one at 4026; the frame of
        // 4488 again (same seq) at 4521; silence from 5000 to 5500; a frame captured 300 ms
        // before it arrives (limit 200 ms) at 7029.
        if k.is_multiple_of(33) && !(5000..5500).contains(&k) {
            if k != 4521 {
                fseq += 1;
            }
            let mut f = match k {
                3003 => nan_frame,
                4026 => swapped_frame,
                _ => frame,
            };
            f.seq = fseq;
            f.frame_id = fseq;
            f.t_capture_ns = now - if k == 7029 { 300_000_000 } else { 33_000_000 };
            f.t_publish_ns = now;
            f_pub.publish(&f).unwrap();
        }
        let target = match k {
            6000 => Some(&mut pose_target),
            6300 => Some(&mut nan_target),
            6600 => Some(&mut pixel_target),
            _ => None,
        };
        if let Some(t) = target {
            tseq += 1;
            t.seq = tseq;
            t.t_ns = now;
            t_pub.publish(t).unwrap();
        }
        let ev = ports.run_cycle(&mut cycle, now, 0, 1);
        assert_eq!(ev.phases.is_some(), profile);
        if let Some(t) = ev.transition {
            status.note_transition(&t, cycle.counters.cycles);
        }
        stats.record_wakeup(1_000 + k % 7, PERIOD_NS);
        stats.record_compute(20_000 + k % 13);
        if k.is_multiple_of(100) || k == 100 + N - 1 {
            last_status = status.build(&cycle, &stats, now);
        }
        while let Ok(Some(c)) = c_sub.receive() {
            received += 1;
            if !c.msg.values.iter().all(|v| v.is_finite()) {
                non_finite += 1;
            }
            // Commands other than torque once torque control has begun (the holds).
            if c.msg.mode == CommandMode::Torque as u32 {
                torque_seen = true;
            } else if torque_seen {
                non_torque_after += 1;
            }
        }
    };
    // Warm-up (the first samples through each port), then the measured run.
    for k in 0..100 {
        step(k);
    }
    reset_violation_count();
    assert_no_alloc(|| {
        for k in 100..100 + N {
            step(k);
        }
    });
    let violations = violation_count();
    assert_eq!(violations, 0, "allocations in the {kind} cycle");

    let c = cycle.counters;
    // The last status says what the cycle has.
    let st = last_status;
    assert_eq!(st.cycles, N + 100);
    assert_eq!(st.state_name(), "running");
    assert_eq!(st.controller_name(), kind);
    assert_eq!(st.last_cause_name(), "recovered");
    assert_eq!(st.feature_rejects.iter().sum::<u64>(), c.features_rejected);
    assert_eq!(
        st.feature_rejects[RejectCause::StereoMismatch.index()],
        c.feature_rejects.get(RejectCause::StereoMismatch)
    );
    assert_eq!(st.joint_state_rejects[RejectCause::Stale.index()], 1);
    assert_eq!(st.targets_accepted, 2);
    assert!(
        st.compute_p50_ns >= 20_000 && st.compute_p99_ns <= 20_020,
        "{st:?}"
    );
    assert!(st.cond_j.is_finite() && st.cond_j >= 1.0, "{st:?}");
    assert_eq!(st.theta_count > 0, kind == "smc", "{st:?}");
    let s = cycle.supervisor();
    assert_eq!(c.cycles, N + 100);
    assert_eq!(c.commands_sent, N + 100);
    assert_eq!(c.commands_failed, 0);
    assert_eq!(received, N + 100);
    match (kind, hold) {
        // The torque controller holds in torque mode with the torque hold ...
        ("smc", "torque") => assert!(torque_seen && non_torque_after == 0, "{non_torque_after}"),
        // ... and through velocity commands otherwise.
        ("smc", _) => assert!(torque_seen && non_torque_after > 0),
        _ => assert!(!torque_seen),
    }
    assert_eq!(non_finite, 0);
    assert_eq!(
        c.features_rejected, 4,
        "the NaN frame, the swapped one, the duplicate and the late one"
    );
    assert_eq!(c.feature_rejects.get(RejectCause::NonFinite), 1);
    assert_eq!(c.feature_rejects.get(RejectCause::StereoMismatch), 1);
    assert_eq!(c.feature_rejects.get(RejectCause::Duplicate), 1);
    assert_eq!(c.feature_rejects.get(RejectCause::Stale), 1);
    assert_eq!(c.feature_rejects.total(), c.features_rejected);
    assert_eq!(c.joints_rejected, 1, "the late joint state");
    assert_eq!(c.joint_rejects.get(RejectCause::Stale), 1);
    assert_eq!(s.count(State::Waiting, State::Servoing), 1);
    assert_eq!(s.reason_count(Reason::FeaturesInvalid), 1, "the NaN frame");
    assert_eq!(
        s.reason_count(Reason::StereoMismatch),
        1,
        "the swapped frame"
    );
    assert_eq!(
        s.reason_count(Reason::FeaturesStale),
        2,
        "the silence, the late frame"
    );
    assert_eq!(
        s.reason_count(Reason::JointStateStale),
        1,
        "the late joint state"
    );
    assert_eq!(s.reason_count(Reason::JointStateInvalid), 0);
    // The duplicate held nothing: five holds, five recoveries.
    assert_eq!(s.reason_count(Reason::Recovered), 5);
    assert_eq!(s.state(), State::Servoing);
    assert_eq!(s.fault(), None);
    let t = cycle.target_counters();
    assert_eq!((t.accepted, t.rejected, t.seq), (2, 1, 3), "{t:?}");
    assert_eq!(t.rejects.get(RejectCause::NonFinite), 1);
    assert!(!t.last_rejected);
    // The reference is the pixel target's, which is the pose target's view: the two routes
    // (pixels, pose) agree.
    let want = reference_of_pose(
        &chain,
        &vcc_core::pose::Pose {
            r: goal_pose.r,
            t: Vec3::from(pose_target.position),
        },
    )
    .unwrap();
    let Some(got) = cycle.reference() else {
        // The classical law servos to the desired pixels; it has no VCC reference.
        assert_eq!(kind, "classical");
        drop(ports);
        drop(node);
        return;
    };
    assert!(
        (got.xs - want.xs).norm() < 1e-6,
        "{} vs {}",
        got.xs,
        want.xs
    );
    assert!(
        (got.r_s - want.r_s).norm() < 1e-6,
        "{} vs {}",
        got.r_s,
        want.r_s
    );
    drop(ports);
    drop(node);
}

#[test]
fn kinematic_cycle_does_not_allocate() {
    run("kinematic", "velocity");
}

#[test]
fn classical_cycle_does_not_allocate() {
    run("classical", "velocity");
}

#[test]
fn smc_cycle_does_not_allocate() {
    run("smc", "velocity");
}

#[test]
fn smc_cycle_with_the_torque_hold_does_not_allocate() {
    run("smc", "torque");
}

/// The 7-joint cycle (vcc_rt::redundant, the Franka Panda of robots/panda.urdf with the
/// redundant kinematic law) does not allocate either: the process driver's calls
/// ([`vcc_rt::app::LoopCycle`]: poll, validation, the law, shaping, publication, the phases of
/// `loop.profile`, the wait and lease events) and the `ControllerStatus` build, 5,000 cycles
/// with 30 Hz frames.
#[test]
fn redundant_cycle_does_not_allocate() {
    use vcc_ipc::msgs::ControllerStatus;
    use vcc_rt::app::LoopCycle;
    use vcc_rt::redundant::{JOINTS7, Q_START_7, RedundantCycle, resolve_redundant};
    use vcc_rt::stats::LoopStats;
    use vcc_rt::status::StatusBuilder;
    let td = ipc_support::TestDomain::new("noalloc-redundant");
    let domain = td.domain();
    let mut cfg = Config::from_toml("rig = \"o\"\n").unwrap();
    cfg.robot.model = Some(concat!(env!("CARGO_MANIFEST_DIR"), "/robots/panda.urdf").to_owned());
    cfg.loop_.profile = true;
    let s = resolve_redundant(&cfg, std::path::Path::new(".")).unwrap();
    let mut cycle = RedundantCycle::new(&cfg, &s).unwrap();
    let mut status = StatusBuilder::new(PERIOD_NS);
    let mut stats = LoopStats::new();
    let mut last_status = ControllerStatus::default();
    let mut phases = 0u64;
    let Harness {
        node,
        f_pub,
        j_pub,
        c_sub,
        ports,
        ..
    } = Harness::new(&domain, "ut-rt-noalloc7");
    let obs =
        StereoObservation::project(&s.rig.setup.rig, &s.marker, &s.start.t, &s.start.r).unwrap();
    let mut frame = StereoFeatures::default();
    frame.set_observation(&obs);
    let mut q = [0.0; vcc_ipc::msgs::MAX_JOINTS];
    q[..JOINTS7].copy_from_slice(&Q_START_7);
    let mut received = 0u64;
    let mut moving = 0u64;
    let mut wrong_count = 0u64;
    let mut step = |k: u64| {
        let now = T0 + k * PERIOD_NS;
        j_pub
            .publish(&JointState {
                t_ns: now,
                seq: k + 1,
                joints: JOINTS7 as u32,
                q,
                ..JointState::default()
            })
            .unwrap();
        if k.is_multiple_of(33) {
            let mut f = frame;
            f.seq = k + 1;
            f.frame_id = k + 1;
            f.t_capture_ns = now - 33_000_000;
            f.t_publish_ns = now;
            f_pub.publish(&f).unwrap();
        }
        let ev = LoopCycle::run_cycle(&mut cycle, &ports, now, 0, 1);
        phases += u64::from(ev.phases.is_some());
        if let Some(t) = ev.transition {
            status.note_transition(&t, cycle.counters.cycles);
        }
        let _ = LoopCycle::lease_change(&mut cycle);
        stats.record_wakeup(1_000 + k % 7, PERIOD_NS);
        stats.record_compute(20_000 + k % 13);
        if k.is_multiple_of(100) || k == 5099 {
            last_status = cycle.build_status(&mut status, &stats, now);
        }
        while let Ok(Some(c)) = c_sub.receive() {
            received += 1;
            wrong_count += u64::from(c.msg.joints != JOINTS7 as u32);
            moving += u64::from(c.msg.values.iter().any(|v| *v != 0.0));
        }
    };
    for k in 0..100 {
        step(k);
    }
    reset_violation_count();
    assert_no_alloc(|| {
        for k in 100..5100 {
            step(k);
        }
    });
    assert_eq!(violation_count(), 0, "allocations in the 7-joint cycle");
    assert!(received >= 5000, "{received}");
    assert_eq!(wrong_count, 0);
    assert!(moving > 4000, "{moving} moving commands");
    assert!(cycle.counters.servo_cycles > 4000, "{:?}", cycle.counters);
    assert_eq!(cycle.counters.controller_errors, 0);
    assert_eq!(cycle.state(), vcc_rt::safety::State::Servoing);
    assert_eq!(phases, 5100);
    // the status the process publishes: running, the 6-D visual error of the held frame
    assert_eq!(last_status.state_name(), "running");
    assert_eq!(last_status.cycles, 5100);
    assert_eq!(
        last_status.features_accepted,
        cycle.counters.features_accepted
    );
    assert!(
        last_status.e.iter().all(|x| x.is_finite()),
        "{:?}",
        last_status.e
    );
    assert!(last_status.e_lin_px > 1.0, "{}", last_status.e_lin_px);
    assert!(last_status.cond_j.is_finite() && last_status.cond_j >= 1.0);
    drop(ports);
    drop(node);
}
