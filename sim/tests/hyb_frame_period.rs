//! The kinematic simulator passes its step `dt` to the law as the frame period (`vcc scenario
//! --dt`, `vcc montecarlo --dt`): `vcc_lsq_hyb`'s near-mode filter (docs/method.md §6.1 LS-6b)
//! predicts the pose with the twist it commanded applied for one frame period, so a simulator
//! that leaves the preset's 10 ms at another `dt` runs a different (mispredicting) law.
//!
//! Each test runs `vcc_sim::scenario::run` at a `dt` other than 10 ms and replays the same
//! noise-free run by hand (the same plant, `p += v dt`, `R <- orthonormalize(exp(w dt) R)`), once
//! with the law's frame period set to `dt` and once left at the preset's 10 ms: the scenario's
//! trajectory must follow the first and not the second.

use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::rigs::RigSetup;
use vcc_core::servo::{Law, Method};
use vcc_core::so3::{angle, exp, orthonormalize};
use vcc_sim::montecarlo::{PoseBox, StudyConfig, pose_pair};
use vcc_sim::scenario::{ObjectPose, RunConfig, run};

/// The parallel rig and its Monte Carlo settings (`vcc montecarlo --rig parallel --seed 1`).
fn parallel() -> (RigSetup, StudyConfig) {
    let truth = vcc_core::rigs::builtin("parallel").unwrap();
    let pb = PoseBox::of_builtin_rig("parallel").unwrap();
    (truth, StudyConfig::protocol(1000, 1, pb))
}

/// The poses of a noise-free run of `law` from `start`, `steps + 1` of them, `dt` apart, and
/// whether the law was ever in its near mode.
fn replay(
    truth: &RigSetup,
    mut law: Law,
    start: ObjectPose,
    dt: f64,
    steps: usize,
) -> (Vec<ObjectPose>, bool) {
    let marker = SquareMarker::default();
    let mut pose = start;
    let mut poses = Vec::with_capacity(steps + 1);
    let mut near = false;
    for k in 0..=steps {
        poses.push(pose);
        let obs = StereoObservation::project(&truth.rig, &marker, &pose.p, &pose.r).unwrap();
        let tw = law.step(&obs).unwrap();
        if let Law::Lsq(l) = &law {
            near |= l.near_mode();
        }
        if k < steps {
            pose.p += tw.v * dt;
            pose.r = orthonormalize(&(exp(&(tw.w * dt)) * pose.r));
        }
    }
    (poses, near)
}

/// Largest position (m) and angle (rad) difference between two trajectories.
fn max_diff(a: &[ObjectPose], b: &[ObjectPose]) -> (f64, f64) {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .fold((0.0_f64, 0.0_f64), |(dp, da), (x, y)| {
            (
                dp.max((x.p - y.p).norm()),
                da.max(angle(&(x.r * y.r.transpose()))),
            )
        })
}

fn check(dt: f64) {
    let (truth, study) = parallel();
    let marker = SquareMarker::default();
    let method = Method::from_name("vcc_lsq_hyb").unwrap();
    let duration = 2.5;
    let steps = (duration / dt).round() as usize;
    let cfg = RunConfig {
        dt,
        duration,
        lambda: 5.0,
        record_samples: true,
        noise_px: 0.0,
        noise_seed: 0,
    };
    for i in 0..2 {
        let (start, goal) = pose_pair(&truth, &study, i).unwrap();
        let sim = run(&truth, &truth, method, start, goal, &cfg).unwrap();
        let sim: Vec<ObjectPose> = sim.samples.iter().map(|s| s.pose).collect();
        let desired = StereoObservation::project(&truth.rig, &marker, &goal.p, &goal.r).unwrap();
        let mut law = method.build(&truth, 5.0, &desired).unwrap();
        let preset = replay(&truth, law, start, dt, steps);
        law.set_frame_period(dt).unwrap();
        let (right, near) = replay(&truth, law, start, dt, steps);
        assert!(
            near,
            "pair {i}: the run never used the near mode (the filter)"
        );
        let (dp_right, da_right) = max_diff(&sim, &right);
        let (dp_preset, da_preset) = max_diff(&sim, &preset.0);
        println!(
            "dt {dt}, pair {i}: scenario vs period dt {dp_right:.3e} m / {da_right:.3e} rad, \
             vs 10 ms {dp_preset:.3e} m / {da_preset:.3e} rad"
        );
        assert!(
            dp_right < 1e-9 && da_right < 1e-9,
            "pair {i}: the scenario differs from the law with frame period {dt} s by \
             {dp_right:.3e} m / {da_right:.3e} rad"
        );
        assert!(
            dp_preset > 1e-6 || da_preset > 1e-6,
            "pair {i}: the frame period made no difference ({dp_preset:.3e} m / \
             {da_preset:.3e} rad): this test cannot detect a missing period"
        );
    }
}

#[test]
fn the_scenario_passes_a_5_ms_step_to_the_law_as_its_frame_period() {
    check(0.005);
}

#[test]
fn the_scenario_passes_a_20_ms_step_to_the_law_as_its_frame_period() {
    check(0.02);
}

#[test]
fn an_invalid_frame_period_is_refused_and_other_laws_ignore_it() {
    let (truth, study) = parallel();
    let marker = SquareMarker::default();
    let (_, goal) = pose_pair(&truth, &study, 0).unwrap();
    let desired = StereoObservation::project(&truth.rig, &marker, &goal.p, &goal.r).unwrap();
    for m in Method::ALL {
        let mut law = m.build(&truth, 5.0, &desired).unwrap();
        // Debug text: the fresh law's diagnostics hold NaN, which `==` never equals.
        let before = format!("{law:?}");
        for bad in [0.0, -0.01, f64::NAN, f64::INFINITY] {
            assert!(
                law.set_frame_period(bad).is_err(),
                "{} took {bad}",
                m.name()
            );
        }
        assert_eq!(
            format!("{law:?}"),
            before,
            "{}: a refused period changed the law",
            m.name()
        );
        law.set_frame_period(0.005).unwrap();
        if m.name() == "vcc_lsq_hyb" {
            assert_ne!(
                format!("{law:?}"),
                before,
                "vcc_lsq_hyb: the period was not set"
            );
        } else {
            assert_eq!(
                format!("{law:?}"),
                before,
                "{}: the period changed a law without it",
                m.name()
            );
        }
    }
}
