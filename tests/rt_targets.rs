//! The loop's target intake (`vcc_rt::target`): a pose target in frame 0, the same pose in the
//! task frame W and the same goal as desired pixels give the same visual reference; every kind of
//! bad target is rejected with its cause and leaves the reference in force alone.

use vcc_core::Vec3;
use vcc_core::control::Controller;
use vcc_core::control::{VisualChain, VisualReference};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::pose::Pose;
use vcc_core::rigs::{RigSetup, rig_a, rig_o};
use vcc_ipc::Received;
use vcc_ipc::msgs::{Target, TargetFrame, TargetKind};
use vcc_ipc::ports::PublisherId;
use vcc_ipc::reject::RejectCause;
use vcc_ipc::validate::TargetRules;
use vcc_rt::config::Config;
use vcc_rt::controller::{build, goal};
use vcc_rt::target::{TargetIntake, reference_of_pose};
use vcc_sim::ur5_scenario::Ur5Scene;

const NOW: u64 = 5_000_000_000;

struct Setup {
    rig: RigSetup,
    chain: VisualChain,
    ctrl: Controller,
    goal: Pose,
    intake: TargetIntake,
    seq: u64,
}

impl Setup {
    fn new(name: &str, rig: RigSetup) -> Self {
        let scene = Ur5Scene::new(name, rig, rig).unwrap();
        let chain = scene.visual_chain().unwrap();
        let cfg = Config::from_toml("").unwrap();
        let g = goal(&cfg, &chain).unwrap();
        let ctrl = build(
            &cfg,
            chain,
            vcc_core::robot::ur5::tuned_smc(chain.chain()),
            &g,
        )
        .unwrap();
        Self {
            rig,
            chain,
            ctrl,
            goal: g.pose,
            intake: TargetIntake::new(
                TargetRules::for_rig(&rig.rig),
                rig.world,
                SquareMarker::default(),
            ),
            seq: 0,
        }
    }

    fn send(&mut self, mut t: Target) -> Result<VisualReference, RejectCause> {
        self.seq += 1;
        t.seq = self.seq;
        t.t_ns = NOW;
        self.intake
            .accept(
                &Received {
                    msg: t,
                    origin: PublisherId(7),
                },
                NOW,
                &self.ctrl,
            )
            .map(|g| g.reference.expect("a VCC reference for the kinematic law"))
    }

    fn pose_target(&self, pose: &Pose, frame: TargetFrame) -> Target {
        Target {
            kind: TargetKind::Pose as u32,
            frame: frame as u32,
            position: pose.t.into(),
            rotation: vcc_ipc::msgs::rotation_rows(&pose.r),
            ..Target::default()
        }
    }

    fn pixel_target(&self, pose: &Pose) -> Target {
        let obs =
            StereoObservation::project(&self.rig.rig, &SquareMarker::default(), &pose.t, &pose.r)
                .unwrap();
        let mut t = Target {
            kind: TargetKind::Features as u32,
            ..Target::default()
        };
        t.set_observation(&obs);
        t
    }
}

fn close(a: &VisualReference, b: &VisualReference, tol: f64) {
    assert!((a.xs - b.xs).norm() < tol, "X_sd {} vs {}", a.xs, b.xs);
    assert!((a.r_s - b.r_s).norm() < tol, "R_sd {} vs {}", a.r_s, b.r_s);
}

#[test]
fn pose_task_frame_and_pixel_targets_give_the_same_reference() {
    // Rig A has a task frame W different from frame 0.
    for (name, rig) in [("o", rig_o().unwrap()), ("a", rig_a().unwrap())] {
        let mut s = Setup::new(name, rig);
        let pose = Pose {
            r: s.goal.r,
            t: s.goal.t + Vec3::new(0.01, -0.005, 0.0),
        };
        let want = reference_of_pose(&s.chain, &pose).unwrap();

        let got = s.send(s.pose_target(&pose, TargetFrame::Rig)).unwrap();
        close(&got, &want, 1e-12);

        // The same pose in W: p_W = R_0W^T (p_0 - t_0W), R_Wo = R_0W^T R_0o.
        let w = rig.world;
        let in_w = Pose {
            r: w.r.transpose() * pose.r,
            t: w.r.transpose() * (pose.t - w.t),
        };
        let got = s.send(s.pose_target(&in_w, TargetFrame::Task)).unwrap();
        close(&got, &want, 1e-9);

        let got = s.send(s.pixel_target(&pose)).unwrap();
        close(&got, &want, 1e-6);

        let c = s.intake.counters;
        assert_eq!((c.accepted, c.rejected, c.seq), (3, 0, 3), "rig {name}");
    }
}

#[test]
fn bad_targets_are_rejected_with_their_cause() {
    let mut s = Setup::new("o", rig_o().unwrap());
    let good = s.pose_target(&s.goal.clone(), TargetFrame::Rig);
    let pixels = s.pixel_target(&s.goal.clone());

    let mut nan = good;
    nan.position[2] = f64::NAN;
    let mut not_rotation = good;
    not_rotation.rotation[0][0] *= 1.1;
    let mut unknown_kind = good;
    unknown_kind.kind = 9;
    let mut unknown_frame = good;
    unknown_frame.frame = 5;
    // Far to the side: every corner outside both images.
    let mut out_of_view = good;
    out_of_view.position[1] += 2.0;
    // Half a metre behind the left camera.
    let left = &s.rig.rig.left;
    let axis = left.r_c0.transpose() * Vec3::z();
    let mut behind = good;
    behind.position = (left.centre - 0.5 * axis).into();
    let mut missing_corner = pixels;
    missing_corner.set_point(2, None);
    let mut off_image = pixels;
    off_image.left[0] = [-5.0, 100.0];

    let cases = [
        (nan, RejectCause::NonFinite),
        (not_rotation, RejectCause::OutOfRange),
        (unknown_kind, RejectCause::Malformed),
        (unknown_frame, RejectCause::Malformed),
        (out_of_view, RejectCause::OutOfRange),
        (behind, RejectCause::Unusable),
        (missing_corner, RejectCause::Unusable),
        (off_image, RejectCause::OutOfRange),
    ];
    let before = s.send(good).unwrap();
    for (k, (t, cause)) in cases.iter().enumerate() {
        assert_eq!(s.send(*t).map(|_| ()), Err(*cause), "case {k}");
        assert!(s.intake.counters.last_rejected);
        assert_eq!(s.intake.counters.seq, 1, "the first target stays in force");
    }
    // A replayed sequence number.
    let replay = Received {
        msg: Target {
            seq: 1,
            t_ns: NOW,
            ..good
        },
        origin: PublisherId(7),
    };
    assert_eq!(
        s.intake.accept(&replay, NOW, &s.ctrl).map(|_| ()),
        Err(RejectCause::Sequence)
    );
    let c = s.intake.counters;
    assert_eq!((c.accepted, c.rejected), (1, cases.len() as u64 + 1));
    assert_eq!(c.rejects.total(), c.rejected);
    assert_eq!(c.rejects.get(RejectCause::OutOfRange), 3);
    // A good target clears the flag.
    let after = s.send(good).unwrap();
    close(&after, &before, 1e-12);
    assert!(!s.intake.counters.last_rejected);
}
