//! The worst-case harness's timed loop allocates nothing (issue 7): `vcc_rt::bench::measure`
//! around every kinematic law's `step` (with and without rests) and the sliding-mode controller's (torque output,
//! regressor included), with and without cache eviction, under a counting `assert_no_alloc`
//! allocator (its own test binary, like tests/no_alloc.rs).

use vcc_sim::bench_inputs as inputs;

use assert_no_alloc::{AllocDisabler, assert_no_alloc, reset_violation_count, violation_count};
use vcc_core::control::SmcInputs;
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::rigs::rig_o;
use vcc_core::servo::{Law, Method};
use vcc_core::so3::{exp, rotation_from_zyz};
use vcc_core::{Vec2, Vec3};
use vcc_rt::bench::{Evictor, Rest, measure, measure_with_rest, new_histogram, run_untimed};

#[global_allocator]
static A: AllocDisabler = AllocDisabler;

#[test]
fn timed_loop_is_allocation_free() {
    let s = rig_o().unwrap();
    let m = SquareMarker::default();
    let pd = Vec3::new(-0.0353553391, 0.1, 0.3181980515);
    let rd = s.world.r * rotation_from_zyz(&Vec3::new(-2.44, -0.52, -0.35));
    let desired = StereoObservation::project(&s.rig, &m, &pd, &rd).unwrap();
    let mut obs: Vec<StereoObservation> = (0..64)
        .map(|k| {
            let t = f64::from(k) / 64.0;
            let p = pd + Vec3::new(0.05, -0.04, 0.03) * t;
            let r = exp(&Vec3::new(0.1, 0.2, -0.1).scale(t)) * rd;
            StereoObservation::project(&s.rig, &m, &p, &r).unwrap()
        })
        .collect();
    obs[5].left[1] = Vec2::new(f64::NAN, 0.0); // one error path
    let mut evictor = Evictor::new(1 << 20);
    for method in Method::ALL {
        let mut law: Law = method.build(&s, 5.0, &desired).unwrap();
        let mut hist = new_histogram();
        reset_violation_count();
        let (warm, cold, untimed) = assert_no_alloc(|| {
            let step = |law: &mut Law, k: usize| law.step(&obs[k % obs.len()]);
            let rest = Rest {
                every: 250,
                pause: std::time::Duration::from_micros(20),
            };
            let warm = measure_with_rest(500, 50, rest, None, &mut hist, |k| step(&mut law, k));
            let cold = measure(20, 0, Some(&mut evictor), &mut hist, |k| step(&mut law, k));
            let untimed = run_untimed(100, |k| step(&mut law, k));
            (warm, cold, untimed)
        });
        assert_eq!(violation_count(), 0, "allocations around {}", method.name());
        assert_eq!(hist.len(), 520);
        assert!(warm.failed > 0 && warm.ok > 400, "{warm:?}");
        assert_eq!(cold.ok + cold.failed, 20);
        assert_eq!(untimed.ok + untimed.failed, 100);
    }
}

#[test]
fn sliding_mode_step_in_the_timed_loop_is_allocation_free() {
    let sm = inputs::smc(64, 3).unwrap();
    let mut ctrl = sm.controller;
    let mut hist = new_histogram();
    let mut evictor = Evictor::new(1 << 20);
    let mut tick = 0u64;
    let mut step = |from_pixels: bool| {
        tick += 1;
        let s = &sm.samples[tick as usize % sm.samples.len()];
        let f = if from_pixels {
            sm.model.marker_features(&s.obs)?
        } else {
            s.features
        };
        ctrl.step(&SmcInputs {
            features: &f,
            q: s.q,
            qdot: s.qdot,
            reference: &sm.reference,
            t: tick as f64 * inputs::DT,
            dt: inputs::DT,
        })
    };
    step(false).unwrap();
    reset_violation_count();
    let (a, b) = assert_no_alloc(|| {
        let a = measure(500, 10, None, &mut hist, |k| step(k % 2 == 0));
        let b = measure(20, 0, Some(&mut evictor), &mut hist, |_| step(true));
        (a, b)
    });
    assert_eq!(violation_count(), 0, "allocations in the sliding-mode step");
    assert_eq!((a.ok, b.ok), (500, 20), "every sampled input is valid");
    assert_eq!(hist.len(), 520);
}
