//! The least-squares VCC presets (docs/method.md §6.1): the Jacobians the law assumes (`J_X` for
//! the all-rays centre's `X_s(p_o)`, `J_w = I` for `log(R_s)`) against central finite differences,
//! the decoupling of the two channels, the weighted Kabsch rotation and the constant-velocity
//! filter.

use proptest::prelude::*;
use vcc_core::features_ls::{LsqLaw, LsqPreset, weighted_kabsch};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::rigs::{RigSetup, rig_a, rig_o, rig_tripod};
use vcc_core::so3::{exp, log, rotation_from_zyz};
use vcc_core::vcc::VccModel;
use vcc_core::{Error, Mat3, Vec3};

/// Monte Carlo boxes of docs/method.md §9 (centre, half-widths), m, frame 0.
fn setup(i: usize) -> (RigSetup, Vec3, Vec3) {
    match i {
        0 => (rig_o().unwrap(), Vec3::zeros(), Vec3::new(0.25, 0.20, 0.25)),
        1 => (
            rig_a().unwrap(),
            Vec3::new(0.4, 0.6, 1.25),
            Vec3::new(0.30, 0.25, 0.35),
        ),
        _ => (
            rig_tripod().unwrap(),
            Vec3::new(0.15, 0.0, 1.5),
            Vec3::new(0.45, 0.35, 0.50),
        ),
    }
}

/// A marker orientation facing the rig's left camera, tilted by `zyz` (rad).
fn facing(s: &RigSetup, zyz: &Vec3) -> Mat3 {
    // object z towards the left camera: R_0o = R_l0^T Rx(pi) tilted
    s.rig.left.r_c0.transpose()
        * rotation_from_zyz(&Vec3::new(0.0, std::f64::consts::PI, 0.0))
        * rotation_from_zyz(zyz)
}

fn observe(s: &RigSetup, p: &Vec3, r: &Mat3) -> Result<StereoObservation, Error> {
    StereoObservation::project(&s.rig, &SquareMarker::default(), p, r)
}

type Case = (RigSetup, VccModel, Vec3, Mat3);

fn case(rig: usize, u: (f64, f64, f64), tilt: (f64, f64, f64)) -> Option<Case> {
    let (s, c, h) = setup(rig);
    let m = VccModel::from_setup(&s).ok()?;
    let p = c + Vec3::new(h.x * u.0, h.y * u.1, h.z * u.2);
    let r = facing(&s, &Vec3::new(tilt.0, tilt.1, tilt.2));
    // the marker must be valid for the model, with margin for the finite differences
    let obs = observe(&s, &p, &r).ok()?;
    let law = LsqLaw::new(m, LsqPreset::Lsq.config(1.0), &obs).ok()?;
    let _ = law;
    m.jacobian_checked(&p).ok()?;
    for c in SquareMarker::default().corners(&p, &r) {
        if m.check_depths(&c).is_err() || m.virtual_depth(&c) < 0.1 || m.left_depth(&c) < 0.2 {
            return None;
        }
    }
    Some((s, m, p, r))
}

/// `X_s(p_o)` of the all-rays centre measured from the projected marker at `(p, r)`.
fn xs_of(law: &LsqLaw, s: &RigSetup, m: &VccModel, p: &Vec3, r: &Mat3) -> Vec3 {
    let (_, p_o) = law.measure(&observe(s, p, r).unwrap()).unwrap();
    m.features_from_point(&p_o).unwrap()
}

/// `e_w = log(R_s)` measured from the projected marker at `(p, r)`.
fn ew_of(law: &LsqLaw, s: &RigSetup, p: &Vec3, r: &Mat3) -> Vec3 {
    let (r_s, _) = law.measure(&observe(s, p, r).unwrap()).unwrap();
    log(&r_s).unwrap()
}

fn unit(k: usize) -> Vec3 {
    let mut e = Vec3::zeros();
    e[k] = 1.0;
    e
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(120))]

    /// `d X_s(p_o) / d p = J_X(p)` (the law's position Jacobian) and `d X_s(p_o) / d w = 0`
    /// (rotation about o leaves the all-rays centre in place).
    #[test]
    fn all_rays_centre_moves_with_j_x_and_ignores_rotation(
        rig in 0usize..3,
        a in -1.0f64..1.0, b in -1.0f64..1.0, c in -1.0f64..1.0,
        t1 in -0.4f64..0.4, t2 in -0.4f64..0.4, t3 in -0.4f64..0.4,
        hybrid in proptest::bool::ANY,
    ) {
        let Some((s, m, p, r)) = case(rig, (a, b, c), (t1, t2, t3)) else { return Ok(()); };
        let pr = if hybrid { LsqPreset::Hybrid } else { LsqPreset::Lsq };
        let law = LsqLaw::new(m, pr.config(1.0), &observe(&s, &p, &r).unwrap()).unwrap();
        let j = m.jacobian(&p).unwrap();
        let h = 1e-5;
        let mut fd = Mat3::zeros();
        let mut fd_w = Mat3::zeros();
        for k in 0..3 {
            let d = unit(k) * h;
            fd.set_column(k, &((xs_of(&law, &s, &m, &(p + d), &r) - xs_of(&law, &s, &m, &(p - d), &r)) / (2.0 * h)));
            fd_w.set_column(k, &((xs_of(&law, &s, &m, &p, &(exp(&d) * r)) - xs_of(&law, &s, &m, &p, &(exp(&-d) * r))) / (2.0 * h)));
        }
        let e = (j - fd).abs().max() / j.abs().max();
        prop_assert!(e < 1e-5, "rig {rig}: |J_X - FD| / |J_X| = {e:e}");
        let ew = fd_w.abs().max() / j.abs().max();
        prop_assert!(ew < 1e-5, "rig {rig}: rotation moved X_s(p_o): {ew:e}");
    }

    /// `d log(R_s) / d w = I` at the taught pose (`J_w = I`) and `d log(R_s) / d p = 0`.
    #[test]
    fn kabsch_orientation_has_identity_jacobian_and_ignores_translation(
        rig in 0usize..3,
        a in -1.0f64..1.0, b in -1.0f64..1.0, c in -1.0f64..1.0,
        t1 in -0.4f64..0.4, t2 in -0.4f64..0.4, t3 in -0.4f64..0.4,
        preset in 0usize..3,
    ) {
        let Some((s, m, p, r)) = case(rig, (a, b, c), (t1, t2, t3)) else { return Ok(()); };
        let pr = [LsqPreset::Kabsch, LsqPreset::Lsq, LsqPreset::Hybrid][preset];
        let law = LsqLaw::new(m, pr.config(1.0), &observe(&s, &p, &r).unwrap()).unwrap();
        let h = 1e-5;
        let mut fd = Mat3::zeros();
        let mut fd_p = Mat3::zeros();
        for k in 0..3 {
            let d = unit(k) * h;
            fd.set_column(k, &((ew_of(&law, &s, &p, &(exp(&d) * r)) - ew_of(&law, &s, &p, &(exp(&-d) * r))) / (2.0 * h)));
            fd_p.set_column(k, &((ew_of(&law, &s, &(p + d), &r) - ew_of(&law, &s, &(p - d), &r)) / (2.0 * h)));
        }
        let e = (fd - Mat3::identity()).abs().max();
        prop_assert!(e < 1e-6, "rig {rig}: |FD - I| = {e:e}");
        // per metre of translation, in rad
        prop_assert!(fd_p.abs().max() < 1e-6, "rig {rig}: translation rotated R_s: {}", fd_p.abs().max());
    }

    /// The weighted Kabsch rotation recovers a known rotation from noise-free points for any
    /// positive weights, and never panics.
    #[test]
    fn weighted_kabsch_recovers_rotations(
        w in proptest::array::uniform3(-3.0f64..3.0),
        t in proptest::array::uniform3(-1.0f64..1.0),
        ws in proptest::array::uniform4(0.01f64..10.0),
        planar in proptest::bool::ANY,
    ) {
        let q = if planar {
            SquareMarker::default().corners_object()
        } else {
            [Vec3::new(0.1, 0.0, 0.0), Vec3::new(0.0, 0.2, 0.0), Vec3::new(0.0, 0.0, 0.3), Vec3::new(-0.1, -0.1, 0.05)]
        };
        let r = exp(&Vec3::from(w));
        let shift = Vec3::from(t);
        let p = q.map(|qi| r * qi + shift);
        let (rr, pbar, qbar) = weighted_kabsch(&p, &q, &ws).unwrap();
        prop_assert!((rr - r).abs().max() < 1e-12);
        prop_assert!((pbar - (r * qbar + shift)).norm() < 1e-12);
        prop_assert!((rr.determinant() - 1.0).abs() < 1e-12);
    }
}

#[test]
fn kabsch_refuses_collinear_points_and_bad_weights() {
    let q = [
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(2.0, 0.0, 0.0),
        Vec3::new(3.0, 0.0, 0.0),
    ];
    assert_eq!(
        weighted_kabsch(&q, &q, &[1.0; 4]).unwrap_err(),
        Error::DegenerateFrame
    );
    let sq = SquareMarker::default().corners_object();
    assert_eq!(
        weighted_kabsch(&sq, &sq, &[0.0; 4]).unwrap_err(),
        Error::InvalidParameter
    );
    assert_eq!(
        weighted_kabsch(&sq, &sq, &[1.0, -1.0, 1.0, 1.0]).unwrap_err(),
        Error::InvalidParameter
    );
    let mut bad = sq;
    bad[2].x = f64::NAN;
    assert_eq!(
        weighted_kabsch(&bad, &sq, &[1.0; 4]).unwrap_err(),
        Error::NonFinite
    );
}

/// On a marker moving at constant velocity (per frame) the constant-velocity filter ends with no
/// lag, and its prediction between frames lands on the true pose; the unfiltered law's estimate
/// is the current measurement.
#[test]
fn the_filter_tracks_constant_velocity_without_lag() {
    let s = rig_o().unwrap();
    let m = VccModel::from_setup(&s).unwrap();
    let p0 = Vec3::new(0.0, 0.0, 0.0);
    let r0 = facing(&s, &Vec3::new(0.1, 0.2, 0.0));
    let desired = observe(&s, &p0, &r0).unwrap();
    let mut law = LsqLaw::new(m, LsqPreset::LsqFiltered.config(5.0), &desired).unwrap();
    assert_eq!(law.step_predict(0.5).unwrap_err(), Error::InvalidParameter);
    let dp = Vec3::new(1e-3, -5e-4, 2e-4); // m per frame
    let dw = Vec3::new(0.0, 1e-3, 2e-3); // rad per frame
    let pose = |k: f64| (p0 + dp * k, exp(&(dw * k)) * r0);
    let mut lag0 = 0.0;
    for k in 0..200 {
        let (p, r) = pose(k as f64);
        law.step(&observe(&s, &p, &r).unwrap()).unwrap();
        let lag = (law.diagnostics().p_o - p).norm();
        if k == 3 {
            lag0 = lag;
        }
    }
    let (p, _) = pose(199.0);
    let lag = (law.diagnostics().p_o - p).norm();
    assert!(lag0 > 1e-4, "early lag {lag0:e}");
    assert!(lag < 1e-9, "lag at the end {lag:e}");
    // half a frame ahead
    law.step_predict(0.5).unwrap();
    let (p_half, _) = pose(199.5);
    assert!((law.diagnostics().p_o - p_half).norm() < 1e-9);
    assert_eq!(law.step_predict(1.5).unwrap_err(), Error::InvalidParameter);
    // orientation too: the error is log(R R_d^T) of the true pose
    let (p, r) = pose(200.0);
    law.step(&observe(&s, &p, &r).unwrap()).unwrap();
    let e_w = law.diagnostics().error.fixed_rows::<3>(3).into_owned();
    let truth = log(&(r * r0.transpose())).unwrap();
    assert!((e_w - truth).norm() < 1e-9, "{e_w} vs {truth}");
}

#[test]
fn filter_gains_are_checked() {
    let s = rig_o().unwrap();
    let m = VccModel::from_setup(&s).unwrap();
    let obs = observe(&s, &Vec3::zeros(), &facing(&s, &Vec3::zeros())).unwrap();
    let mut cfg = LsqPreset::LsqFiltered.config(5.0);
    if let Some(f) = cfg.filter.as_mut() {
        f.alpha = 0.0;
    }
    assert_eq!(
        LsqLaw::new(m, cfg, &obs).unwrap_err(),
        Error::InvalidParameter
    );
    let mut cfg = LsqPreset::Lsq.config(f64::NAN);
    cfg.lambda_w = 1.0;
    assert_eq!(LsqLaw::new(m, cfg, &obs).unwrap_err(), Error::NonFinite);
}

/// The property tests above are not vacuous: most of each rig's box gives a valid case.
#[test]
fn the_cases_exist() {
    for rig in 0..3 {
        let mut n = 0;
        for i in 0..27 {
            let u = |k: usize| ((i / 3usize.pow(k as u32)) % 3) as f64 * 0.5 - 0.5;
            if case(rig, (u(0), u(1), u(2)), (0.1, -0.2, 0.3)).is_some() {
                n += 1;
            }
        }
        // the tripod box is only 57 % valid (docs/method.md §9)
        assert!(n >= 8, "rig {rig}: only {n} of 27 valid");
    }
}

/// With a wrong calibration the taught pixels are still an exact equilibrium of every
/// least-squares preset (the goal is taught in the images).
#[test]
fn the_taught_pixels_give_zero_error_with_a_wrong_calibration() {
    let truth = rig_o().unwrap();
    let mut est = truth;
    est.rig.left.intrinsics.fx *= 1.04;
    est.rig.right.intrinsics.fy *= 0.96;
    est.rig.right.r_c0 *= exp(&Vec3::new(0.0, 1f64.to_radians(), 0.0));
    let m = VccModel::from_setup(&est).unwrap();
    let desired = observe(
        &truth,
        &Vec3::zeros(),
        &facing(&truth, &Vec3::new(0.1, 0.2, 0.0)),
    )
    .unwrap();
    for pr in LsqPreset::ALL {
        let mut law = LsqLaw::new(m, pr.config(5.0), &desired).unwrap();
        let t = law.step(&desired).unwrap();
        assert!(
            t.v.norm() < 1e-9 && t.w.norm() < 1e-9,
            "{}: {t:?}",
            pr.name()
        );
    }
}

/// The switching law (LS-6): far from the goal it commands exactly `vcc_kabsch_log`'s twist,
/// near it that of the pixel-space fit (six cold Gauss-Newton steps on the first near frame),
/// it leaves the near mode when the triangulated error grows, and it never re-enters after
/// `max_exits` exits (until `reset`).
#[test]
fn the_switch_uses_the_triangulated_law_far_and_the_fit_near_and_latches() {
    let s = rig_o().unwrap();
    let m = VccModel::from_setup(&s).unwrap();
    let r_goal = facing(&s, &Vec3::new(0.1, 0.2, 0.0));
    let goal = Vec3::new(0.02, -0.01, 0.03);
    let desired = observe(&s, &goal, &r_goal).unwrap();
    let far = observe(&s, &(goal + Vec3::new(0.08, 0.0, -0.05)), &r_goal).unwrap();
    let tilt = exp(&Vec3::new(0.0, 0.3f64.to_radians(), 0.0)) * r_goal;
    let near = observe(&s, &(goal + Vec3::new(0.002, 0.0, 0.0)), &tilt).unwrap();

    // the near-mode filter (LS-6b) off: the twist is that of the fit itself
    let mut cfg = LsqPreset::Hybrid.config(5.0);
    if let Some(w) = cfg.switch.as_mut() {
        w.near_gain = 1.0;
    }
    let mut hyb = LsqLaw::new(m, cfg, &desired).unwrap();
    let mut kabsch = LsqLaw::new(m, LsqPreset::Kabsch.config(5.0), &desired).unwrap();
    let t_h = hyb.step(&far).unwrap();
    let t_k = kabsch.step(&far).unwrap();
    assert!(!hyb.near_mode());
    assert!(
        (t_h.to_vec6() - t_k.to_vec6()).norm() < 1e-12,
        "{t_h:?} {t_k:?}"
    );

    hyb.reset();
    let mut cold = LsqPreset::Lsq.config(5.0);
    cold.gauss_newton_iters = LsqPreset::Hybrid.config(5.0).gauss_newton_iters;
    let mut fit = LsqLaw::new(m, cold, &desired).unwrap();
    let t_h = hyb.step(&near).unwrap();
    let t_f = fit.step(&near).unwrap();
    assert!(hyb.near_mode());
    assert!(
        (t_h.to_vec6() - t_f.to_vec6()).norm() < 1e-9,
        "{t_h:?} {t_f:?}"
    );
    // warm-started frames on the same pixels give the same converged fit
    let t_w = hyb.step(&near).unwrap();
    assert!(hyb.near_mode());
    assert!(
        (t_w.to_vec6() - t_f.to_vec6()).norm() < 1e-9,
        "{t_w:?} {t_f:?}"
    );

    // the filtered triangulated error crosses the hysteresis radius after some far frames
    let mut left = None;
    for k in 0..200 {
        hyb.step(&far).unwrap();
        if !hyb.near_mode() {
            left = Some(k);
            break;
        }
    }
    let k = left.expect("the near mode was never left");
    assert!(
        k > 0,
        "left on the first far frame: the error is not filtered"
    );
    // latched: back at the near pixels it stays in the far mode
    for _ in 0..300 {
        hyb.step(&near).unwrap();
        assert!(
            !hyb.near_mode(),
            "re-entered the near mode after max_exits exits"
        );
    }
    hyb.reset();
    hyb.step(&near).unwrap();
    assert!(hyb.near_mode());
}

/// LS-6b: the near-mode filter predicts with the law's own command, so on a motion that follows
/// the command (the kinematic plant, no noise) it has no lag: the filtered preset commands the
/// twist of the unfiltered one at every frame. On a marker that does not move the prediction is
/// wrong and the filter lags the fit (it is active).
#[test]
fn the_near_mode_filter_has_no_lag_on_the_commanded_motion() {
    let s = rig_o().unwrap();
    let m = VccModel::from_setup(&s).unwrap();
    let r_goal = facing(&s, &Vec3::new(0.1, 0.2, 0.0));
    let goal = Vec3::new(0.02, -0.01, 0.03);
    let desired = observe(&s, &goal, &r_goal).unwrap();
    let filtered = LsqPreset::Hybrid.config(5.0);
    let mut raw = filtered;
    if let Some(w) = raw.switch.as_mut() {
        w.near_gain = 1.0;
    }
    assert!(filtered.switch.unwrap().near_gain < 1.0);
    let dt = filtered.switch.unwrap().frame_period;
    let mut lf = LsqLaw::new(m, filtered, &desired).unwrap();
    let mut lr = LsqLaw::new(m, raw, &desired).unwrap();
    let mut p = goal + Vec3::new(0.004, -0.003, 0.002);
    let mut r = exp(&Vec3::new(0.0, 0.02, 0.03)) * r_goal;
    let start = (p, r);
    for k in 0..100 {
        let o = observe(&s, &p, &r).unwrap();
        let (tf, tr) = (lf.step(&o).unwrap(), lr.step(&o).unwrap());
        assert!(lf.near_mode() && lr.near_mode());
        let diff = (tf.to_vec6() - tr.to_vec6()).norm();
        assert!(
            diff <= 1e-7 * tr.to_vec6().norm() + 1e-12,
            "frame {k}: {tf:?} {tr:?}"
        );
        p += tf.v * dt;
        r = exp(&(tf.w * dt)) * r;
    }
    // a marker that stays put: the prediction (the commanded motion) is wrong every frame
    lf.reset();
    lr.reset();
    let o = observe(&s, &start.0, &start.1).unwrap();
    let mut worst: f64 = 0.0;
    for _ in 0..5 {
        let (tf, tr) = (lf.step(&o).unwrap(), lr.step(&o).unwrap());
        worst = worst.max((tf.to_vec6() - tr.to_vec6()).norm() / tr.to_vec6().norm());
    }
    assert!(worst > 1e-3, "the filter is not active: {worst}");
}

/// The switch's settings are checked.
#[test]
fn switch_settings_are_checked() {
    let s = rig_o().unwrap();
    let m = VccModel::from_setup(&s).unwrap();
    let obs = observe(&s, &Vec3::zeros(), &facing(&s, &Vec3::new(0.1, 0.2, 0.0))).unwrap();
    let base = LsqPreset::Hybrid.config(5.0);
    assert!(LsqLaw::new(m, base, &obs).is_ok());
    let sw = base.switch.unwrap();
    let bad = [
        vcc_core::features_ls::SwitchConfig {
            hysteresis: 1.0,
            ..sw
        },
        vcc_core::features_ls::SwitchConfig { r_pos: 0.0, ..sw },
        vcc_core::features_ls::SwitchConfig {
            r_ang: f64::NAN,
            ..sw
        },
        vcc_core::features_ls::SwitchConfig {
            smoothing: 1.5,
            ..sw
        },
        vcc_core::features_ls::SwitchConfig {
            warm_iters: 0,
            ..sw
        },
        vcc_core::features_ls::SwitchConfig { ratio: 1.0, ..sw },
        vcc_core::features_ls::SwitchConfig { persist: 0, ..sw },
        vcc_core::features_ls::SwitchConfig {
            stall_floor: 0.0,
            ..sw
        },
        vcc_core::features_ls::SwitchConfig {
            stall_ratio: 1.0,
            ..sw
        },
        vcc_core::features_ls::SwitchConfig {
            stall_frames: 0,
            ..sw
        },
        vcc_core::features_ls::SwitchConfig {
            stall_noise: -1.0,
            ..sw
        },
        vcc_core::features_ls::SwitchConfig {
            stall_decay: 1.0,
            ..sw
        },
        vcc_core::features_ls::SwitchConfig {
            near_gain: 0.0,
            ..sw
        },
        vcc_core::features_ls::SwitchConfig {
            near_gain: 1.5,
            ..sw
        },
        vcc_core::features_ls::SwitchConfig {
            frame_period: 0.0,
            ..sw
        },
        vcc_core::features_ls::SwitchConfig {
            frame_period: f64::INFINITY,
            ..sw
        },
    ];
    for b in bad {
        let mut cfg = base;
        cfg.switch = Some(b);
        assert_eq!(
            LsqLaw::new(m, cfg, &obs).unwrap_err(),
            Error::InvalidParameter,
            "{b:?}"
        );
    }
    let mut law = LsqLaw::new(m, base, &obs).unwrap();
    assert_eq!(law.set_frame_period(0.0), Err(Error::InvalidParameter));
    assert_eq!(law.set_frame_period(f64::NAN), Err(Error::InvalidParameter));
    assert_eq!(law.set_frame_period(1.0 / 30.0), Ok(()));
    assert_eq!(law.config().switch.unwrap().frame_period, 1.0 / 30.0);
    let mut plain = LsqLaw::new(m, LsqPreset::Lsq.config(5.0), &obs).unwrap();
    assert_eq!(plain.set_frame_period(0.01), Err(Error::InvalidParameter));
    let mut cfg = base;
    cfg.centre = vcc_core::features_ls::CentreSource::Diagonals;
    assert_eq!(
        LsqLaw::new(m, cfg, &obs).unwrap_err(),
        Error::InvalidParameter
    );
}
