//! The Frobenius bound of `cond(J_X)` (`Limits::cond_exact_above`) decides exactly as the exact
//! value: on the benchmark inputs (the marker observations `vcc bench worst-case` times), on a grid
//! of points that crosses every threshold, and in the VCC law's step, whose twist is unchanged.

use vcc_core::Vec3;
use vcc_core::servo::{Method, VccLaw};
use vcc_core::vcc::{CheckedMarker, PointCheck, VccModel};
use vcc_sim::bench_inputs;

/// The thresholds a caller compares `cond(J_X)` with: vcc-rt's `cond_exit`/`cond_enter`
/// defaults, the model's `warn_cond` and `max_cond`, and some others.
const THRESHOLDS: [f64; 7] = [10.0, 100.0, 300.0, 500.0, 1e3, 1e4, 1e6];

/// Asserts that `b` (bounded) decides as `e` (exact) at every threshold `>= from`.
fn same_decisions(e: &PointCheck, b: &PointCheck, from: f64) {
    assert_eq!((e.z, e.d, e.near_singular), (b.z, b.d, b.near_singular));
    assert!(!e.cond_is_bound);
    if b.cond_is_bound {
        assert!(
            b.cond >= e.cond && b.cond < from,
            "{} vs {}",
            b.cond,
            e.cond
        );
    } else {
        assert_eq!(b.cond, e.cond);
    }
    for t in THRESHOLDS.into_iter().filter(|&t| t >= from) {
        assert_eq!(
            b.cond > t,
            e.cond > t,
            "threshold {t}: {} vs {}",
            b.cond,
            e.cond
        );
        assert_eq!(b.cond <= t, e.cond <= t);
        assert_eq!(b.cond < t, e.cond < t);
    }
}

fn same_marker(e: &CheckedMarker, b: &CheckedMarker, from: f64) {
    assert_eq!(
        (e.p_o, e.corners, e.j_x, e.j_x_inv),
        (b.p_o, b.corners, b.j_x, b.j_x_inv)
    );
    assert_eq!(
        (e.min_depth, e.min_virtual_depth),
        (b.min_depth, b.min_virtual_depth)
    );
    same_decisions(&e.check, &b.check, from);
}

#[test]
fn bound_decides_as_exact_on_the_bench_inputs_and_the_step_is_unchanged() {
    let mut bound_used = 0usize;
    for seed in [7, 8, 9] {
        let inp = bench_inputs::kinematic(1024, seed).unwrap();
        let exact = VccModel::from_setup(&inp.setup).unwrap();
        for from in THRESHOLDS {
            let bounded = exact.with_cond_exact_above(from).unwrap();
            for obs in &inp.obs {
                let f = exact.marker_features(obs).unwrap();
                match (exact.check_marker(&f), bounded.check_marker(&f)) {
                    (Ok(e), Ok(b)) => {
                        bound_used += usize::from(b.check.cond_is_bound);
                        same_marker(&e, &b, from);
                    }
                    (e, b) => assert_eq!(e.err(), b.err()),
                }
            }
        }
        // The law's step: the same twist (the bound changes only the reported cond).
        for m in Method::ALL {
            let Method::Vcc(preset) = m else { continue };
            let cfg = preset.config(bench_inputs::LAMBDA);
            let mut le = VccLaw::new(exact, cfg, &inp.desired).unwrap();
            let mut lb = VccLaw::new(
                exact.with_cond_exact_above(300.0).unwrap(),
                cfg,
                &inp.desired,
            )
            .unwrap();
            for obs in &inp.obs {
                let (te, tb) = (le.step(obs), lb.step(obs));
                match (te, tb) {
                    (Ok(te), Ok(tb)) => {
                        let (a, b) = (te.to_vec6(), tb.to_vec6());
                        assert!((a - b).norm() <= 1e-12 * a.norm(), "{a} vs {b}");
                        let (de, db) = (le.diagnostics(), lb.diagnostics());
                        assert_eq!(de.near_singular, db.near_singular);
                        assert!(db.cond >= de.cond);
                    }
                    (te, tb) => assert_eq!(te.err(), tb.err()),
                }
            }
        }
    }
    // The bound path is actually taken on these inputs (otherwise the test shows nothing).
    assert!(bound_used > 1000, "{bound_used}");
}

#[test]
fn bound_decides_as_exact_across_the_thresholds() {
    // Points of a plane slice through rig O's cameras: cond(J_X) runs from a few to infinity
    // near the singular plane, so every threshold is crossed many times.
    let inp = bench_inputs::kinematic(2, 7).unwrap();
    let exact = VccModel::from_setup(&inp.setup).unwrap();
    let centre = (inp.setup.rig.left.centre + inp.setup.rig.right.centre) / 2.0;
    let mut crossed = [[false; 2]; THRESHOLDS.len()];
    for from in THRESHOLDS {
        let bounded = exact.with_cond_exact_above(from).unwrap();
        for i in -60..=60 {
            for k in 0..=120 {
                let p = centre
                    + Vec3::new(f64::from(i) * 0.02, f64::from(k - 60) * 0.005, 0.0)
                    + inp.setup.rig.left.r_c0.row(2).transpose() * (0.2 + f64::from(k) * 0.01);
                match (
                    exact.jacobian_checked_inverse(&p),
                    bounded.jacobian_checked_inverse(&p),
                ) {
                    (Ok((je, ie, ce)), Ok((jb, ib, cb))) => {
                        assert_eq!((je, ie), (jb, ib));
                        same_decisions(&ce, &cb, from);
                        for (c, t) in crossed.iter_mut().zip(THRESHOLDS) {
                            c[usize::from(ce.cond > t)] = true;
                        }
                    }
                    (e, b) => assert_eq!(e.err(), b.err()),
                }
            }
        }
    }
    // Both sides of the thresholds up to warn_cond were seen.
    for (c, t) in crossed.iter().zip(THRESHOLDS).take(5) {
        assert!(c[0] && c[1], "threshold {t} not crossed: {c:?}");
    }
}

#[test]
fn a_negative_threshold_is_refused() {
    let inp = bench_inputs::kinematic(2, 7).unwrap();
    let m = VccModel::from_setup(&inp.setup).unwrap();
    assert!(m.with_cond_exact_above(-1.0).is_err());
    assert!(m.with_cond_exact_above(f64::NAN).is_err());
}
