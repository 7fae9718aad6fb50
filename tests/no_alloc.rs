//! Zero heap allocations over 10,000 `step` calls of every kinematic law (DEVELOPERS.md: "prove it
//! with a test"). This file is its own test binary so that `AllocDisabler` is its global
//! allocator; the `warn_*` features make a violation count instead of abort, so the assertion
//! reports how many there were.

use assert_no_alloc::{AllocDisabler, assert_no_alloc, reset_violation_count, violation_count};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::rigs::rig_o;
use vcc_core::servo::{Law, Method};
use vcc_core::so3::{exp, rotation_from_zyz};
use vcc_core::{Vec2, Vec3};

#[global_allocator]
static A: AllocDisabler = AllocDisabler;

#[test]
fn no_law_allocates_in_step() {
    let s = rig_o().unwrap();
    let m = SquareMarker::default();
    let pd = Vec3::new(-0.0353553391, 0.1, 0.3181980515);
    let rd = s.world.r * rotation_from_zyz(&Vec3::new(-2.44, -0.52, -0.35));
    let desired = StereoObservation::project(&s.rig, &m, &pd, &rd).unwrap();
    let mut laws: Vec<Law> = Method::ALL
        .iter()
        .map(|m| m.build(&s, 5.0, &desired).unwrap())
        .collect();
    // 100 observations along a path, plus bad inputs on the error paths.
    let obs: Vec<StereoObservation> = (0..100)
        .map(|k| {
            let t = f64::from(k) / 100.0;
            let p = pd + Vec3::new(0.05, -0.04, 0.03) * t;
            let r = exp(&Vec3::new(0.1, 0.2, -0.1).scale(t)) * rd;
            StereoObservation::project(&s.rig, &m, &p, &r).unwrap()
        })
        .collect();
    let mut bad = obs[0];
    bad.left[2] = Vec2::new(f64::NAN, 1.0);
    for law in &mut laws {
        law.step(&obs[0]).unwrap();
        reset_violation_count();
        let mut ok = 0usize;
        assert_no_alloc(|| {
            for k in 0..10_000 {
                let o = if k % 97 == 0 {
                    &bad
                } else {
                    &obs[k % obs.len()]
                };
                if law.step(o).is_ok() {
                    ok += 1;
                }
            }
        });
        assert_eq!(violation_count(), 0, "allocations in {law:?}");
        assert!(ok > 9_800, "only {ok} successful steps");
    }
}
