//! Closed-loop behaviour of every kinematic law on the paper scenario (docs/method.md §9, Sec IV-A)
//! on rig O, with the kinematic plant `p += v dt`, `R = exp(S(w) dt) R` (explicit Euler, dt = 1 ms,
//! T = 4 s, lambda = 5 1/s). The assertions are the outcomes measured with this code; see the
//! closing notes of the core issue for the numbers.

use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::rigs::{RigSetup, rig_o};
use vcc_core::servo::{Law, Method};
use vcc_core::so3::{angle, exp, orthonormalize, rotation_from_zyz};
use vcc_core::{Error, Mat3, Vec3};

struct Outcome {
    pos_err: f64,
    ang_err_deg: f64,
    conv_time: Option<f64>,
    error: Option<(f64, Error)>,
}

fn paper_poses(s: &RigSetup) -> ((Vec3, Mat3), (Vec3, Mat3)) {
    let start = (Vec3::new(0.0353553391, -0.1, -0.3181980515), s.world.r);
    let r_w = rotation_from_zyz(&Vec3::new(-140f64, -30.0, -20.0).map(f64::to_radians));
    let goal = (Vec3::new(-0.0353553391, 0.1, 0.3181980515), s.world.r * r_w);
    (start, goal)
}

fn build(name: &str, s: &RigSetup, desired: &StereoObservation) -> Law {
    Method::from_name(name)
        .unwrap()
        .build(s, 5.0, desired)
        .unwrap()
}

fn run(name: &str, dt: f64, t_end: f64) -> Outcome {
    let s = rig_o().unwrap();
    let marker = SquareMarker::default();
    let ((mut p, mut r), (pd, rd)) = paper_poses(&s);
    let desired = StereoObservation::project(&s.rig, &marker, &pd, &rd).unwrap();
    let mut law = build(name, &s, &desired);
    let steps = (t_end / dt).round() as usize;
    let mut conv_time = None;
    let mut error = None;
    for k in 0..=steps {
        let t = k as f64 * dt;
        let pe = (p - pd).norm();
        let ae = angle(&(r * rd.transpose())).to_degrees();
        if pe < 1e-3 && ae < 0.5 {
            conv_time.get_or_insert(t);
        } else {
            conv_time = None;
        }
        if k == steps {
            break;
        }
        let obs = match StereoObservation::project(&s.rig, &marker, &p, &r) {
            Ok(o) => o,
            Err(e) => {
                error = Some((t, e));
                break;
            }
        };
        match law.step(&obs) {
            Ok(u) => {
                p += u.v * dt;
                r = orthonormalize(&(exp(&(u.w * dt)) * r));
            }
            Err(e) => {
                error = Some((t, e));
                break;
            }
        }
    }
    let out = Outcome {
        pos_err: (p - pd).norm(),
        ang_err_deg: angle(&(r * rd.transpose())).to_degrees(),
        conv_time,
        error,
    };
    eprintln!(
        "{name:20} final |dp| = {:.3e} m, angle = {:.3e} deg, converged at {:?} s, error {:?}",
        out.pos_err, out.ang_err_deg, out.conv_time, out.error
    );
    out
}

#[test]
fn vcc_presets_converge_on_the_paper_scenario() {
    // Measured: every corrected preset converges (1 mm, 0.5 deg) at 1.32-1.58 s; the position
    // channel alone would take ln(|e0|/1mm)/lambda, about 1.3 s.
    for name in [
        "vcc_log",
        "vcc_undist_log",
        "vcc_tri_eulerT",
        "vcc_tri_log",
        "vcc_paper_T",
    ] {
        let o = run(name, 1e-3, 4.0);
        assert!(o.error.is_none(), "{name}: {:?}", o.error);
        assert!(o.pos_err < 1e-6 && o.ang_err_deg < 1e-2, "{name}");
        let t = o.conv_time.unwrap_or(f64::INFINITY);
        assert!((1.2..1.7).contains(&t), "{name}: converged at {t}");
    }
}

#[test]
fn printed_paper_law_reaches_the_position_but_not_the_orientation() {
    // docs/method.md §3 items 7-9 predict that the printed B (applied to (phi, theta, psi)) and the raw
    // eq (15) frame need not converge. Measured: the position converges exactly (it is decoupled,
    // eq 13) but the orientation settles 179 deg from the goal.
    let o = run("vcc_paper_printed", 1e-3, 4.0);
    assert!(o.error.is_none(), "{:?}", o.error);
    assert!(o.pos_err < 1e-6);
    assert!(o.ang_err_deg > 170.0, "angle {}", o.ang_err_deg);
    assert!(o.conv_time.is_none());
}

#[test]
fn classical_ibvs_with_the_corrected_interaction_matrix_converges() {
    // The paper (Fig. 3) reports classical stereo IBVS stuck in a local minimum on this scenario.
    // With the corrected eq (1) (docs/method.md §3 item 5) and the exact stereo geometry it is not:
    // measured convergence at 1.30 s (mean), 1.69 s (current), 1.44 s (desired).
    for (name, lo, hi) in [
        ("classical", 1.2, 1.4),
        ("classical_current", 1.6, 1.8),
        ("classical_desired", 1.35, 1.55),
    ] {
        let o = run(name, 1e-3, 4.0);
        assert!(o.error.is_none(), "{name}: {:?}", o.error);
        let t = o.conv_time.unwrap_or(f64::INFINITY);
        assert!((lo..hi).contains(&t), "{name}: converged at {t}");
    }
}
