//! Malformed content of every message type is rejected with the right [`IpcError`] variant;
//! well-formed content is accepted.

use vcc_ipc::IpcError;
use vcc_ipc::msgs::{
    CommandMode, ControllerStatus, FaultReasons, JointCommand, JointState, MarkerPose,
    StereoFeatures, Target, TargetKind, joint_array,
};
use vcc_ipc::validate::{
    FeatureRules, JointCommandRules, JointStateRules, MarkerPoseRules, StatusRules, TargetRules,
    Validate, Validator,
};

const NOW: u64 = 1_000_000_000_000;

/// A mutation of a valid message and the error variant it must produce.
type Case<M> = (Box<dyn Fn(&mut M)>, &'static str);

fn features(seq: u64) -> StereoFeatures {
    let mut f = StereoFeatures {
        t_capture_ns: NOW - 30_000_000,
        t_publish_ns: NOW - 1_000,
        seq,
        frame_id: seq,
        ..StereoFeatures::default()
    };
    for i in 0..4 {
        f.set_point(
            i,
            Some(([10.0 + i as f64, 20.0], [630.0, 470.0 - i as f64])),
        );
    }
    f
}

fn kind<M: Validate>(m: &M, rules: &M::Rules) -> &'static str {
    match m.check(rules, NOW) {
        Ok(()) => "ok",
        Err(e) => e.kind(),
    }
}

#[test]
fn features_every_error_variant() {
    let r = FeatureRules::REFERENCE;
    assert_eq!(kind(&features(1), &r), "ok");
    let cases: Vec<Case<StereoFeatures>> = vec![
        (Box::new(|f| f.left[1][0] = f64::NAN), "NonFinite"),
        (Box::new(|f| f.right[3][1] = f64::INFINITY), "NonFinite"),
        (Box::new(|f| f.n_points = 9), "PointCountExceedsCapacity"),
        (
            Box::new(|f| f.n_points = u32::MAX),
            "PointCountExceedsCapacity",
        ),
        (Box::new(|f| f.valid_mask = 0x1f), "ValidityMaskOutOfRange"),
        (
            Box::new(|f| f.valid_mask = 1 << 31),
            "ValidityMaskOutOfRange",
        ),
        (Box::new(|f| f.left[0] = [-0.5, 10.0]), "PixelOutsideImage"),
        (
            Box::new(|f| f.right[2] = [640.5, 10.0]),
            "PixelOutsideImage",
        ),
        (
            Box::new(|f| f.left[3] = [10.0, 480.01]),
            "PixelOutsideImage",
        ),
        (
            Box::new(|f| f.t_publish_ns = NOW + 2_000_000),
            "TimestampInFuture",
        ),
        (Box::new(|f| f.t_capture_ns = NOW - 300_000_000), "Stale"),
        (Box::new(|f| f.t_capture_ns = 0), "Stale"),
        (
            Box::new(|f| f.t_publish_ns = f.t_capture_ns - 1),
            "PublishedBeforeCapture",
        ),
    ];
    for (i, (mutate, want)) in cases.iter().enumerate() {
        let mut f = features(1);
        mutate(&mut f);
        assert_eq!(kind(&f, &r), *want, "case {i}: {f:?}");
    }
    // Invalid slots are not looked at: garbage there is fine.
    let mut f = features(1);
    f.set_point(2, None);
    f.left[2] = [f64::NAN, -1e300];
    f.left[7] = [f64::NAN, f64::NAN];
    assert_eq!(kind(&f, &r), "ok");
    // Exactly on the image border is inside.
    let mut f = features(1);
    f.left[0] = [0.0, 0.0];
    f.right[0] = [640.0, 480.0];
    assert_eq!(kind(&f, &r), "ok");
    // The error carries the details.
    let mut f = features(1);
    f.right[2] = [700.0, 5.0];
    assert_eq!(
        f.check(&r, NOW),
        Err(IpcError::PixelOutsideImage {
            image: vcc_ipc::Image::Right,
            index: 2,
            u: 700.0,
            v: 5.0
        })
    );
}

#[test]
fn features_to_observation_needs_the_four_corners() {
    let f = features(1);
    let obs = f.to_observation().expect("four corners");
    assert_eq!(obs.left[1].x, 11.0);
    let mut g = f;
    g.set_point(1, None);
    assert_eq!(g.to_observation(), Err(IpcError::PointMissing { index: 1 }));
    let mut h = StereoFeatures::default();
    h.set_observation(&obs);
    assert_eq!((h.n_points, h.valid_mask), (4, 0xf));
    assert_eq!(h.to_observation(), Ok(obs));
}

#[test]
fn validator_sequence_gaps_publisher_changes_and_counters() {
    use vcc_ipc::ports::{PublisherId, Received};
    let mut v = Validator::<StereoFeatures>::new(FeatureRules::REFERENCE);
    let rx = |seq, origin| Received {
        msg: features(seq),
        origin: PublisherId(origin),
    };
    assert_eq!(v.accept(&rx(5, 1), NOW).unwrap().missed, 0);
    assert_eq!(v.accept(&rx(6, 1), NOW).unwrap().missed, 0);
    assert_eq!(v.accept(&rx(9, 1), NOW).unwrap().missed, 2);
    assert_eq!(
        v.accept(&rx(9, 1), NOW),
        Err(IpcError::DuplicateSequence { seq: 9 })
    );
    assert_eq!(
        v.accept(&rx(3, 1), NOW),
        Err(IpcError::SequenceNotIncreasing { last: 9, got: 3 })
    );
    // A rejected sample does not move the baseline.
    let mut bad = rx(10, 1);
    bad.msg.n_points = 100;
    assert!(v.accept(&bad, NOW).is_err());
    assert_eq!(v.last_seq(), Some(9));
    // A restarted producer (new publisher id) restarts the sequence.
    let a = v.accept(&rx(1, 2), NOW).unwrap();
    assert!(a.new_publisher);
    assert_eq!(v.accept(&rx(2, 2), NOW).unwrap().missed, 0);
    let s = v.stats();
    assert_eq!(
        (s.accepted, s.rejected, s.missed, s.publisher_changes),
        (5, 3, 2, 1)
    );
}

/// The per-publisher sequence policy (module docs of `vcc_ipc::validate`): interleaved
/// publishers keep their own sequence, a new publisher starts its own, a counter that restarts
/// or wraps within one publisher is taken after one rejected sample, a duplicate is its own
/// error, and the oldest publisher is forgotten when the table is full.
#[test]
fn validator_sequence_policy_per_publisher() {
    use vcc_ipc::ports::{PublisherId, Received};
    use vcc_ipc::reject::RejectCause;
    use vcc_ipc::validate::PUBLISHER_SLOTS;
    let rx = |seq, origin| Received {
        msg: features(seq),
        origin: PublisherId(origin),
    };
    let mut v = Validator::<StereoFeatures>::new(FeatureRules::REFERENCE);
    // Two interleaved publishers: each one's sequence is checked on its own; switching between
    // them restarts nothing, so an old sample of either is still refused.
    for k in 1..=5u64 {
        assert_eq!(v.accept(&rx(100 + k, 1), NOW).unwrap().missed, 0);
        let b = v.accept(&rx(k, 2), NOW).unwrap();
        assert_eq!(b.new_publisher, k == 1);
        assert_eq!(
            v.accept(&rx(100 + k, 1), NOW),
            Err(IpcError::DuplicateSequence { seq: 100 + k })
        );
    }
    assert_eq!(
        v.accept(&rx(3, 2), NOW),
        Err(IpcError::SequenceNotIncreasing { last: 5, got: 3 })
    );
    assert_eq!(v.stats().publisher_changes, 1);
    // A producer restart: a new publisher with a lower sequence is accepted at once.
    let r = v.accept(&rx(1, 3), NOW).unwrap();
    assert!(r.new_publisher && !r.restarted);
    // A counter restart within one publisher: the first lower sample is refused and counted,
    // the second (higher than the first) is taken, and the stream goes on from there.
    let e = v.accept(&rx(10, 1), NOW).unwrap_err();
    assert_eq!(RejectCause::of(&e), RejectCause::Sequence);
    let r = v.accept(&rx(11, 1), NOW).unwrap();
    assert!(r.restarted && !r.new_publisher);
    assert_eq!(v.accept(&rx(13, 1), NOW).unwrap().missed, 1);
    assert_eq!(v.stats().restarts, 1);
    // One stray lower sample between good ones restarts nothing.
    assert!(v.accept(&rx(2, 1), NOW).is_err());
    assert!(v.accept(&rx(14, 1), NOW).is_ok());
    assert!(v.accept(&rx(3, 1), NOW).is_err());
    assert_eq!(v.stats().restarts, 1);
    // A 64-bit counter that wraps goes on (serial-number arithmetic).
    let mut w = Validator::<StereoFeatures>::new(FeatureRules::REFERENCE);
    assert!(w.accept(&rx(u64::MAX - 1, 7), NOW).is_ok());
    assert!(w.accept(&rx(u64::MAX, 7), NOW).is_ok());
    assert_eq!(w.accept(&rx(1, 7), NOW).unwrap().missed, 1);
    assert_eq!(w.stats().restarts, 0);
    // More publishers than slots: the least recently seen is forgotten (and restarts).
    let mut t = Validator::<StereoFeatures>::new(FeatureRules::REFERENCE);
    for p in 0..PUBLISHER_SLOTS as u128 {
        assert!(t.accept(&rx(50, p), NOW).is_ok());
    }
    assert!(t.accept(&rx(51, 1), NOW).is_ok());
    assert!(t.accept(&rx(50, 99), NOW).is_ok()); // replaces publisher 0
    assert!(t.accept(&rx(50, 2), NOW).is_err()); // still remembered
    assert!(t.accept(&rx(50, 0), NOW).unwrap().new_publisher); // forgotten
}

fn joint_state() -> JointState {
    JointState {
        t_ns: NOW - 1_000_000,
        seq: 1,
        joints: 6,
        q: joint_array(&[0.0, -1.5, 1.55, -0.05, 1.57, 0.0]),
        qdot: joint_array(&[0.1; 6]),
        tau: joint_array(&[10.0, -50.0, 20.0, 1.0, 0.5, 0.1]),
        mode: CommandMode::Velocity as u32,
        ..JointState::default()
    }
}

#[test]
fn joint_state_every_error_variant() {
    let r = JointStateRules::UR5;
    assert_eq!(kind(&joint_state(), &r), "ok");
    let cases: Vec<Case<JointState>> = vec![
        (Box::new(|j| j.q[2] = f64::NAN), "NonFinite"),
        (Box::new(|j| j.qdot[5] = f64::NEG_INFINITY), "NonFinite"),
        (Box::new(|j| j.tau[0] = f64::NAN), "NonFinite"),
        (Box::new(|j| j.q[0] = 7.0), "OutOfRange"),
        // Beyond the UR5's joint range of +-2 pi (issue 12: 6.35 rad was accepted).
        (Box::new(|j| j.q[3] = 6.35), "OutOfRange"),
        (Box::new(|j| j.q[1] = -6.35), "OutOfRange"),
        (Box::new(|j| j.qdot[1] = -5.0), "OutOfRange"),
        (Box::new(|j| j.tau[4] = 100.0), "OutOfRange"),
        (Box::new(|j| j.mode = 3), "UnknownValue"),
        // v3: the joint count and the unused entries beyond it.
        (Box::new(|j| j.joints = 0), "JointCountOutOfRange"),
        (Box::new(|j| j.joints = 8), "JointCountOutOfRange"),
        (Box::new(|j| j.joints = 7), "JointCountMismatch"),
        (Box::new(|j| j.joints = 5), "JointCountMismatch"),
        (Box::new(|j| j.q[6] = 0.1), "UnusedJointNotZero"),
        (Box::new(|j| j.qdot[6] = f64::NAN), "UnusedJointNotZero"),
        (Box::new(|j| j.tau[6] = f64::INFINITY), "UnusedJointNotZero"),
        (Box::new(|j| j.t_ns = NOW + 10_000_000), "TimestampInFuture"),
        (Box::new(|j| j.t_ns = NOW - 21_000_000), "Stale"),
    ];
    for (i, (mutate, want)) in cases.iter().enumerate() {
        let mut j = joint_state();
        mutate(&mut j);
        assert_eq!(kind(&j, &r), *want, "case {i}");
    }
    // The position error names the bound crossed; narrower configured limits apply.
    let mut j = joint_state();
    j.q[3] = 6.35;
    assert_eq!(
        j.check(&r, NOW),
        Err(IpcError::OutOfRange {
            field: "q",
            index: 3,
            value: 6.35,
            limit: 2.0 * std::f64::consts::PI
        })
    );
    j.q[3] = 2.0 * std::f64::consts::PI;
    assert_eq!(j.check(&r, NOW), Ok(()));
    let narrow = r.with_positions([-1.0; 6], [1.0, 1.0, 2.0, 1.0, 2.0, 1.0]);
    let j = joint_state();
    assert_eq!(
        j.check(&narrow, NOW),
        Err(IpcError::OutOfRange {
            field: "q",
            index: 1,
            value: -1.5,
            limit: -1.0
        })
    );
    let mut j = joint_state();
    j.tau[4] = 100.0;
    assert_eq!(
        j.check(&r, NOW),
        Err(IpcError::OutOfRange {
            field: "tau",
            index: 4,
            value: 100.0,
            limit: 56.0
        })
    );
    // The count and unused-entry errors name the field.
    let mut j = joint_state();
    j.joints = 9;
    assert_eq!(
        j.check(&r, NOW),
        Err(IpcError::JointCountOutOfRange {
            field: "joints",
            count: 9,
            capacity: 7
        })
    );
    let mut j = joint_state();
    j.qdot[6] = -0.5;
    assert_eq!(
        j.check(&r, NOW),
        Err(IpcError::UnusedJointNotZero {
            field: "qdot",
            index: 6,
            value: -0.5
        })
    );
}

/// A 7-joint arm's rules: the seventh entry is checked against its limits, and a 6-joint
/// message is refused.
#[test]
fn joint_state_seven_joints() {
    let lim = [2.5; 7];
    let r = JointStateRules::UR5
        .with_positions(lim.map(|x| -x), lim)
        .with_rates([2.0; 7], [80.0; 7]);
    assert_eq!(r.joints, 7);
    let mut j = joint_state();
    assert_eq!(kind(&j, &r), "JointCountMismatch");
    j.joints = 7;
    j.q[6] = 2.4;
    assert_eq!(kind(&j, &r), "ok");
    j.q[6] = 2.6;
    assert_eq!(
        j.check(&r, NOW),
        Err(IpcError::OutOfRange {
            field: "q",
            index: 6,
            value: 2.6,
            limit: 2.5
        })
    );
    j.q[6] = 0.0;
    j.qdot[6] = 2.1;
    assert_eq!(kind(&j, &r), "OutOfRange");
    j.qdot[6] = f64::NAN;
    assert_eq!(kind(&j, &r), "NonFinite");
}

#[test]
fn joint_command_every_error_variant() {
    let r = JointCommandRules::UR5;
    let cmd = |mode: u32, v: f64| {
        let mut c = JointCommand {
            t_ns: NOW - 1_000,
            seq: 1,
            mode,
            joints: 6,
            ..JointCommand::default()
        };
        c.values = joint_array(&[v; 6]);
        c
    };
    assert_eq!(kind(&cmd(CommandMode::Hold as u32, f64::NAN), &r), "ok");
    assert_eq!(kind(&cmd(CommandMode::Velocity as u32, 3.0), &r), "ok");
    assert_eq!(kind(&cmd(CommandMode::Torque as u32, 27.0), &r), "ok");
    assert_eq!(
        kind(&cmd(CommandMode::Velocity as u32, 3.2), &r),
        "OutOfRange"
    );
    assert_eq!(
        kind(&cmd(CommandMode::Torque as u32, 29.0), &r),
        "OutOfRange"
    );
    assert_eq!(
        kind(&cmd(CommandMode::Torque as u32, f64::NAN), &r),
        "NonFinite"
    );
    assert_eq!(kind(&cmd(7, 0.0), &r), "UnknownValue");
    let mut c = cmd(CommandMode::Velocity as u32, 0.0);
    c.t_ns = NOW - 60_000_000;
    assert_eq!(kind(&c, &r), "Stale");
    c.t_ns = NOW + 2_000_000;
    assert_eq!(kind(&c, &r), "TimestampInFuture");
    // v3: the count, and the entries beyond it (even for hold).
    let mut c = cmd(CommandMode::Hold as u32, 0.0);
    c.joints = 0;
    assert_eq!(kind(&c, &r), "JointCountOutOfRange");
    c.joints = 7;
    assert_eq!(kind(&c, &r), "JointCountMismatch");
    c.joints = 6;
    c.values[6] = f64::NAN;
    assert_eq!(kind(&c, &r), "UnusedJointNotZero");
    let r7 = r.with_limits([80.0; 7], [2.5; 7]);
    let mut c = cmd(CommandMode::Velocity as u32, 2.0);
    c.joints = 7;
    c.values[6] = 2.4;
    assert_eq!(kind(&c, &r7), "ok");
    c.values[6] = -2.6;
    assert_eq!(
        c.check(&r7, NOW),
        Err(IpcError::OutOfRange {
            field: "values",
            index: 6,
            value: -2.6,
            limit: 2.5
        })
    );
}

#[test]
fn status_target_and_marker_pose_error_variants() {
    let s = ControllerStatus {
        t_ns: NOW,
        seq: 1,
        state: 2,
        faults: FaultReasons::FEATURES_STALE | FaultReasons::TARGET_INVALID,
        ..ControllerStatus::default()
    };
    let r = StatusRules::DEFAULT;
    assert_eq!(kind(&s, &r), "ok");
    assert_eq!(
        kind(&ControllerStatus { state: 6, ..s }, &r),
        "UnknownValue"
    );
    assert_eq!(
        ControllerStatus {
            faults: 1 << 12,
            ..s
        }
        .check(&r, NOW),
        Err(IpcError::UnknownFaultBits { bits: 1 << 12 })
    );
    // v2 codes.
    for bad in [
        ControllerStatus { controller: 4, ..s },
        ControllerStatus {
            last_cause: 17,
            ..s
        },
        ControllerStatus {
            wait_cause: 99,
            ..s
        },
        ControllerStatus { last_to: 6, ..s },
        ControllerStatus {
            command_mode: 3,
            ..s
        },
    ] {
        assert_eq!(kind(&bad, &r), "UnknownValue");
    }
    assert_eq!(
        kind(
            &ControllerStatus {
                controller: 3,
                last_cause: 16,
                wait_cause: 8,
                last_from: 5,
                command_mode: 2,
                ..s
            },
            &r
        ),
        "ok"
    );

    let identity = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let pose = Target {
        t_ns: 1,
        seq: 1,
        kind: TargetKind::Pose as u32,
        frame: 1,
        position: [0.1, 0.2, 0.3],
        rotation: identity,
        ..Target::default()
    };
    let tr = TargetRules::REFERENCE;
    assert_eq!(kind(&pose, &tr), "ok", "a target does not go stale");
    assert_eq!(kind(&Target { kind: 0, ..pose }, &tr), "UnknownValue");
    assert_eq!(kind(&Target { frame: 2, ..pose }, &tr), "UnknownValue");
    let mut p = pose;
    p.position[1] = f64::NAN;
    assert_eq!(kind(&p, &tr), "NonFinite");
    let mut p = pose;
    p.rotation[0][0] = -1.0; // det = -1: a reflection
    assert_eq!(kind(&p, &tr), "NotARotation");
    let mut p = pose;
    p.rotation[0][1] = 0.01;
    assert_eq!(kind(&p, &tr), "NotARotation");
    let mut feat = Target {
        kind: TargetKind::Features as u32,
        n_points: 4,
        valid_mask: 0xf,
        ..pose
    };
    assert_eq!(kind(&feat, &tr), "ok");
    feat.left[3] = [-3.0, 0.0];
    assert_eq!(kind(&feat, &tr), "PixelOutsideImage");
    let empty = Target {
        kind: TargetKind::Features as u32,
        n_points: 0,
        valid_mask: 0,
        ..pose
    };
    assert_eq!(kind(&empty, &tr), "PointMissing");

    let mp = MarkerPose {
        t_ns: NOW,
        seq: 1,
        position: [0.0; 3],
        rotation: identity,
    };
    let mr = MarkerPoseRules::DEFAULT;
    assert_eq!(kind(&mp, &mr), "ok");
    let mut m = mp;
    m.rotation[2][2] = f64::NAN;
    assert_eq!(kind(&m, &mr), "NonFinite");
    let mut m = mp;
    m.rotation = [[0.0; 3]; 3];
    assert_eq!(kind(&m, &mr), "NotARotation");
}

/// The rigs the stereo check must handle: the three built-in rigs and a parallel rig with the
/// numbers of `configs/parallel.toml` (two 1280x720 cameras, 12 cm baseline, identical
/// intrinsics, axes parallel).
fn stereo_rigs() -> Vec<(&'static str, vcc_core::rigs::RigSetup)> {
    use vcc_core::camera::{Distortion, Intrinsics, StereoRig};
    use vcc_core::{Mat3, Vec3};
    let k = Intrinsics::new(914.0, 914.0, 640.0, 360.0, 0.0).unwrap();
    let parallel = StereoRig::from_opencv(
        k,
        Distortion::NONE,
        k,
        Distortion::NONE,
        &Mat3::identity(),
        &Vec3::new(-0.12, 0.0, 0.0),
        (1280, 720),
        &Mat3::identity(),
        &Vec3::zeros(),
    )
    .unwrap();
    // The built-in parallel rig (with its tuned virtual camera) is replaced by this plain one.
    let mut out: Vec<_> = vcc_core::rigs::BUILTIN_NAMES
        .iter()
        .filter(|n| **n != "parallel")
        .map(|n| (*n, vcc_core::rigs::builtin(n).unwrap()))
        .collect();
    out.push((
        "parallel",
        vcc_core::rigs::RigSetup {
            rig: parallel,
            ..out[0].1
        },
    ));
    out
}

/// A small deterministic generator: uniform in [0, 1) and standard normal (Box-Muller).
struct Lcg(u64);

impl Lcg {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform().max(1e-300), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// Frames of the marker around each rig's workspace centre (up to 10 cm and 20 deg away from
/// the pose facing both cameras), stamped fresh for [`NOW`].
fn marker_frames(setup: &vcc_core::rigs::RigSetup, name: &str, n: usize) -> Vec<StereoFeatures> {
    use vcc_core::Vec3;
    use vcc_core::marker::{SquareMarker, StereoObservation};
    use vcc_core::robot::placement::{facing_pose, workspace_centre};
    let centre = workspace_centre(name, setup);
    let face = facing_pose(setup, &centre).unwrap();
    let mut rng = Lcg(42);
    let mut out = Vec::new();
    while out.len() < n {
        let mut u = |s: f64| (2.0 * rng.uniform() - 1.0) * s;
        let dp = Vec3::new(u(0.1), u(0.1), u(0.1));
        let dw = Vec3::new(u(0.35), u(0.35), u(0.35));
        let r = face.r * vcc_core::so3::exp(&dw);
        let Ok(obs) =
            StereoObservation::project(&setup.rig, &SquareMarker::default(), &(face.t + dp), &r)
        else {
            continue;
        };
        let mut f = features(out.len() as u64 + 1);
        f.set_observation(&obs);
        let rules = FeatureRules::for_rig(&setup.rig);
        // Only views inside both images (the stereo check comes after the image bounds).
        if f.check(
            &FeatureRules {
                stereo: None,
                ..rules
            },
            NOW,
        )
        .is_ok()
        {
            out.push(f);
        }
    }
    out
}

fn swapped(f: &StereoFeatures) -> StereoFeatures {
    StereoFeatures {
        left: f.right,
        right: f.left,
        ..*f
    }
}

/// The two geometric criteria of a frame, evaluated separately (these rigs have no distortion,
/// so the pixels are ideal): the largest epipolar distance (px), and whether a corner
/// triangulates outside (0, max].
fn criteria(s: &vcc_ipc::validate::StereoConsistency, f: &StereoFeatures) -> (f64, bool) {
    use vcc_core::Vec2;
    let mut d = 0.0f64;
    let mut bad_depth = false;
    for i in 0..4 {
        let (l, r) = f.point(i).unwrap();
        let g = s.measure(&Vec2::new(l[0], l[1]), &Vec2::new(r[0], r[1]));
        d = d.max(g.distance_px);
        bad_depth |= !(g.depth_left > 0.0
            && g.depth_left <= s.max_depth_m
            && g.depth_right > 0.0
            && g.depth_right <= s.max_depth_m);
    }
    (d, bad_depth)
}

/// Issue 12, failure 2: every frame is checked against the rig's epipolar geometry and depth,
/// and the two images must differ. Noise-free frames pass with distance 0 on every rig; swapped
/// cameras and the same image in both slots are rejected as `stereo_mismatch` on every rig
/// (on the parallel rig by the depth test); 0.5 px pixel noise never trips the default 3 px
/// limit, and noise does not let a swapped or duplicated frame through.
#[test]
fn stereo_consistency_on_every_rig() {
    use vcc_ipc::reject::RejectCause;
    let cause =
        |f: &StereoFeatures, r: &FeatureRules| f.check(r, NOW).map_err(|e| RejectCause::of(&e));
    let wide = vcc_ipc::validate::ImageBounds {
        width: 1e4,
        height: 1e4,
    };
    for (name, setup) in stereo_rigs() {
        let rules = FeatureRules::for_rig(&setup.rig);
        // Noise may push a corner just outside an image: the bounds are not under test here.
        let loose = FeatureRules {
            left: wide,
            right: wide,
            ..rules
        };
        let s = rules.stereo.unwrap();
        let frames = marker_frames(&setup, name, 200);
        let mut exact_max = 0.0f64;
        let mut noise_max = 0.0f64;
        // Per kind (swapped, duplicated): smallest epipolar distance, frames failing the depth
        // test, and which error was reported.
        let mut worst = [(f64::INFINITY, 0usize); 2];
        let mut reported = std::collections::BTreeMap::<(&str, &str), usize>::new();
        let mut rng = Lcg(7);
        for f in &frames {
            assert_eq!(cause(f, &rules), Ok(()), "{name}: {f:?}");
            let (d, bad_depth) = criteria(&s, f);
            exact_max = exact_max.max(d);
            assert!(!bad_depth, "{name}");
            let sw = swapped(f);
            let dup = StereoFeatures {
                right: f.left,
                ..*f
            };
            for (k, (g, what)) in [(&sw, "swapped"), (&dup, "duplicated")].iter().enumerate() {
                let e = g.check(&rules, NOW).expect_err(what);
                assert_eq!(
                    RejectCause::of(&e),
                    RejectCause::StereoMismatch,
                    "{name} {what}: {e}"
                );
                *reported.entry((what, e.kind())).or_default() += 1;
                let (d, bad_depth) = criteria(&s, g);
                worst[k].0 = worst[k].0.min(d);
                worst[k].1 += bad_depth as usize;
                // A swap is refused with a margin: twice the limit, or by the depth test.
                if k == 0 {
                    assert!(d > 2.0 * s.epipolar_px || bad_depth, "{name}: swap {d} px");
                }
            }
            // Pixel noise of 0.5 px per coordinate, 10 draws per frame: the frame passes, its
            // swap and its duplicate are still rejected.
            for _ in 0..10 {
                let mut g = *f;
                for i in 0..4 {
                    for c in 0..2 {
                        g.left[i][c] += 0.5 * rng.normal();
                        g.right[i][c] += 0.5 * rng.normal();
                    }
                }
                noise_max = noise_max.max(criteria(&s, &g).0);
                assert_eq!(cause(&g, &loose), Ok(()), "{name}: noise rejected");
                let dup = StereoFeatures { right: g.left, ..g };
                let mut near_dup = dup;
                for p in near_dup.right.iter_mut().take(4) {
                    p[0] += 0.5 * rng.normal();
                    p[1] += 0.5 * rng.normal();
                }
                if name == "parallel" {
                    // Not identical, but zero disparity up to the noise: at infinity.
                    assert_eq!(
                        cause(&near_dup, &loose),
                        Err(RejectCause::StereoMismatch),
                        "{name}: a noisy duplicate passed"
                    );
                }
                for h in [swapped(&g), dup] {
                    assert_eq!(
                        cause(&h, &loose),
                        Err(RejectCause::StereoMismatch),
                        "{name}: a noisy swap or duplicate passed"
                    );
                }
            }
        }
        eprintln!(
            "{name} ({} frames): noise-free max {exact_max:.1e} px; 0.5 px noise max \
             {noise_max:.2} px; swapped: epipolar >= {:.1} px, depth fails {}; duplicated: \
             epipolar >= {:.1} px, depth fails {}; reported {reported:?}",
            frames.len(),
            worst[0].0,
            worst[0].1,
            worst[1].0,
            worst[1].1,
        );
        assert!(exact_max < 1e-6, "{name}: {exact_max}");
        assert!(noise_max < s.epipolar_px, "{name}: {noise_max}");
    }
}
