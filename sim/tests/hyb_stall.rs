//! LS-6's progress test (docs/method.md §6.1): on a calibration-error run of the parallel rig
//! where the near-mode loop of `vcc_lsq_hyb` is an undamped oscillation (pair 188 of
//! `vcc montecarlo --rig parallel --seed 1`, perturbed rig 8), the preset converges, and without
//! the progress test it does not.

use vcc_core::features_ls::{LsqLaw, LsqPreset};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::so3::{angle, exp, orthonormalize, zyz_from_rotation};
use vcc_core::vcc::VccModel;
use vcc_sim::montecarlo::{PoseBox, StudyConfig, perturbed_rig, pose_pair};
use vcc_sim::outcome::{CONVERGED_ANG_DEG, CONVERGED_POS};

/// Runs pair 188 (dt = 10 ms, T = 6 s, lambda = 5 1/s, no noise) with the given progress-test
/// frame count; returns whether the run converged (stays within 1 mm / 0.5 deg to the end) and
/// whether the law ended in the far mode.
fn run_pair_188(stall_frames: u16) -> (bool, bool) {
    let truth = vcc_core::rigs::builtin("parallel").unwrap();
    let ws = vcc_core::rigs::builtin_workspace("parallel").unwrap();
    let f = vcc_core::robot::placement::facing_pose(&truth, &ws.centre).unwrap();
    let pb = PoseBox::from_workspace(&ws, zyz_from_rotation(&f.r).map(f64::to_degrees).into());
    let cfg = StudyConfig::protocol(1000, 1, pb);
    let i = 188;
    let (mut pose, goal) = pose_pair(&truth, &cfg, i).unwrap();
    let est = perturbed_rig(&truth, 1, i % 20);
    let marker = SquareMarker::default();
    let desired = StereoObservation::project(&truth.rig, &marker, &goal.p, &goal.r).unwrap();
    let mut lc = LsqPreset::Hybrid.config(5.0);
    let mut sw = lc.switch.unwrap();
    sw.stall_frames = stall_frames;
    lc.switch = Some(sw);
    let mut law = LsqLaw::new(VccModel::from_setup(&est).unwrap(), lc, &desired).unwrap();
    let mut within = false;
    for _ in 0..=600 {
        let obs = StereoObservation::project(&truth.rig, &marker, &pose.p, &pose.r).unwrap();
        let tw = law.step(&obs).unwrap();
        within = (pose.p - goal.p).norm() < CONVERGED_POS
            && angle(&(pose.r * goal.r.transpose())).to_degrees() < CONVERGED_ANG_DEG;
        pose.p += tw.v * 0.01;
        pose.r = orthonormalize(&(exp(&(tw.w * 0.01)) * pose.r));
    }
    (within, !law.near_mode())
}

#[test]
fn the_progress_test_ends_the_near_mode_oscillation() {
    let preset = LsqPreset::Hybrid.config(5.0).switch.unwrap().stall_frames;
    let (conv, far) = run_pair_188(preset);
    assert!(
        conv && far,
        "with the progress test: converged {conv}, far {far}"
    );
    let (conv, far) = run_pair_188(u16::MAX);
    assert!(!conv && !far, "without: converged {conv}, far {far}");
}
