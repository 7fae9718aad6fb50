//! LS-6's progress test (docs/method.md §6.1): on calibration-error runs of the parallel rig
//! where the near-mode loop of `vcc_lsq_hyb` is an undamped oscillation (pairs of
//! `vcc montecarlo --rig parallel --seed 1`), the preset converges, and without the progress test
//! (pair 420, perturbed rig 0: the run session 12 left unconverged, oscillating below its floor)
//! or with the session-12 floor of 0.3 (pair 618, perturbed rig 18: with the near-mode filter of
//! LS-6b it oscillates below that floor) it does not. (Pair 188, session 12's example, converges
//! with the filter even without the progress test.)

use vcc_core::features_ls::{LsqLaw, LsqPreset, SwitchConfig};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::so3::{angle, exp, orthonormalize};
use vcc_core::vcc::VccModel;
use vcc_sim::montecarlo::{PoseBox, StudyConfig, perturbed_rig, pose_pair};
use vcc_sim::outcome::{CONVERGED_ANG_DEG, CONVERGED_POS};

/// Runs pair `i` (dt = 10 ms, T = 6 s, lambda = 5 1/s, no noise, perturbed rig `i % 20`) with
/// the preset's switch settings changed by `f`; returns whether the run converged (within 1 mm /
/// 0.5 deg at T) and whether the law ended in the far mode.
fn run_pair(i: usize, change: impl Fn(&mut SwitchConfig)) -> (bool, bool) {
    let truth = vcc_core::rigs::builtin("parallel").unwrap();
    let pb = PoseBox::of_builtin_rig("parallel").unwrap();
    let cfg = StudyConfig::protocol(1000, 1, pb);
    let (mut pose, goal) = pose_pair(&truth, &cfg, i).unwrap();
    let est = perturbed_rig(&truth, 1, i % 20);
    let marker = SquareMarker::default();
    let desired = StereoObservation::project(&truth.rig, &marker, &goal.p, &goal.r).unwrap();
    let mut lc = LsqPreset::Hybrid.config(5.0);
    let mut sw = lc.switch.unwrap();
    change(&mut sw);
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
    let (conv, far) = run_pair(420, |_| {});
    assert!(
        conv && far,
        "with the progress test: converged {conv}, far {far}"
    );
    let (conv, far) = run_pair(420, |s| s.stall_frames = u16::MAX);
    assert!(!conv && !far, "without: converged {conv}, far {far}");
}

#[test]
fn the_progress_test_reaches_below_the_session_12_floor() {
    let (conv, far) = run_pair(618, |_| {});
    assert!(conv && far, "preset: converged {conv}, far {far}");
    let (conv, far) = run_pair(618, |s| s.stall_floor = 0.3);
    assert!(!conv && !far, "floor 0.3: converged {conv}, far {far}");
}
