//! Malformed content of every message type is rejected with the right [`IpcError`] variant;
//! well-formed content is accepted.

use vcc_ipc::IpcError;
use vcc_ipc::msgs::{
    CommandMode, ControllerStatus, FaultReasons, JointCommand, JointState, MarkerPose,
    StereoFeatures, Target, TargetKind,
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
        Err(IpcError::SequenceNotIncreasing { last: 9, got: 9 })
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

fn joint_state() -> JointState {
    JointState {
        t_ns: NOW - 1_000_000,
        seq: 1,
        q: [0.0, -1.5, 1.55, -0.05, 1.57, 0.0],
        qdot: [0.1; 6],
        tau: [10.0, -50.0, 20.0, 1.0, 0.5, 0.1],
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
        (Box::new(|j| j.qdot[1] = -5.0), "OutOfRange"),
        (Box::new(|j| j.tau[4] = 100.0), "OutOfRange"),
        (Box::new(|j| j.mode = 3), "UnknownValue"),
        (Box::new(|j| j.t_ns = NOW + 10_000_000), "TimestampInFuture"),
        (Box::new(|j| j.t_ns = NOW - 21_000_000), "Stale"),
    ];
    for (i, (mutate, want)) in cases.iter().enumerate() {
        let mut j = joint_state();
        mutate(&mut j);
        assert_eq!(kind(&j, &r), *want, "case {i}");
    }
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
}

#[test]
fn joint_command_every_error_variant() {
    let r = JointCommandRules::UR5;
    let cmd = |mode: u32, v: f64| {
        let mut c = JointCommand {
            t_ns: NOW - 1_000,
            seq: 1,
            mode,
            ..JointCommand::default()
        };
        c.values = [v; 6];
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
