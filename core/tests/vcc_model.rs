//! Properties of the VCC model (docs/method.md §2) on the three reference rigs: analytic Jacobian
//! against central finite differences, eq (9), measured route = model route, the closed-form
//! inverse, the determinant formula and the §9 test vector.

use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;
use vcc_core::camera::{Camera, Distortion, StereoRig};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::rigs::{RigSetup, rig_a, rig_o, rig_tripod};
use vcc_core::so3::rotation_from_zyz;
use vcc_core::vcc::{JwOption, VccModel, finite_difference_jacobian};
use vcc_core::{Error, Vec2, Vec3};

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

fn point(i: usize, u: (f64, f64, f64)) -> (VccModel, Vec3) {
    let (s, c, h) = setup(i);
    let m = VccModel::from_setup(&s).unwrap();
    (m, c + Vec3::new(h.x * u.0, h.y * u.1, h.z * u.2))
}

fn rel_fd_error(m: &VccModel, p: &Vec3) -> f64 {
    let j = m.jacobian(p).unwrap();
    // step scaled to the distance from the poles Z = 0 and D = 0 (truncation ~ (h/D)^2)
    let h = 1e-4 * m.left_depth(p).min(m.virtual_depth(p));
    let fd = finite_difference_jacobian(|q| m.features_from_point(q), p, h).unwrap();
    (j - fd).abs().max() / j.abs().max()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn jacobian_matches_finite_differences(
        rig in 0usize..3, a in -1.0f64..1.0, b in -1.0f64..1.0, c in -1.0f64..1.0
    ) {
        let (m, p) = point(rig, (a, b, c));
        prop_assume!(m.check_depths(&p).is_ok());
        let e = rel_fd_error(&m, &p);
        prop_assert!(e < 1e-6, "rig {rig} p {p} rel err {e:e}");
    }

    #[test]
    fn triangulation_inverts_the_forward_map(
        rig in 0usize..3, a in -1.0f64..1.0, b in -1.0f64..1.0, c in -1.0f64..1.0
    ) {
        let (m, p) = point(rig, (a, b, c));
        prop_assume!(m.check_depths(&p).is_ok());
        let xs = m.features_from_point(&p).unwrap();
        let back = m.triangulate(&xs).unwrap();
        prop_assert!((back - p).norm() < 1e-9, "{p} -> {back}");
    }

    #[test]
    fn determinant_formula_matches_numeric_det(
        rig in 0usize..3, a in -1.0f64..1.0, b in -1.0f64..1.0, c in -1.0f64..1.0
    ) {
        let (m, p) = point(rig, (a, b, c));
        prop_assume!(m.check_depths(&p).is_ok());
        let d_num = m.jacobian(&p).unwrap().determinant();
        let d = m.determinant(&p);
        prop_assert!((d - d_num).abs() <= 1e-9 * d_num.abs().max(1.0), "{d} vs {d_num}");
    }

    #[test]
    fn measured_route_equals_model_route_with_distortion(
        a in -1.0f64..1.0, b in -1.0f64..1.0, c in -1.0f64..1.0
    ) {
        let (s, ctr, h) = setup(0);
        let dist = Distortion { k1: -0.25, k2: 0.08, p1: 0.001, p2: -0.0007, k3: 0.0 };
        let l = Camera { distortion: dist, ..s.rig.left };
        let r = Camera { distortion: Distortion { k1: 0.1, ..dist }, ..s.rig.right };
        let rig = StereoRig::new(l, r).unwrap();
        let m = VccModel::new(rig, s.r_vl, Default::default()).unwrap();
        let p = ctr + Vec3::new(h.x * a, h.y * b, h.z * c);
        prop_assume!(m.check_depths(&p).is_ok());
        let xs = m.features_from_point(&p).unwrap();
        let meas = m
            .features_from_pixels(&rig.left.project(&p).unwrap(), &rig.right.project(&p).unwrap())
            .unwrap();
        prop_assert!((xs - meas).norm() < 1e-6, "{xs} vs {meas}");
    }
}

#[test]
fn measured_finite_difference_agreement() {
    // Deterministic sweep reported in the closing note: worst relative error per rig.
    for rig in 0..3 {
        let mut worst: f64 = 0.0;
        let mut n = 0;
        for i in 0..11 {
            for j in 0..11 {
                for k in 0..11 {
                    let u = |x: i32| f64::from(x) / 5.0 - 1.0;
                    let (m, p) = point(rig, (u(i), u(j), u(k)));
                    if m.check_depths(&p).is_ok() {
                        worst = worst.max(rel_fd_error(&m, &p));
                        n += 1;
                    }
                }
            }
        }
        eprintln!("rig {rig}: {n} valid grid points, worst relative FD error {worst:e}");
        assert!(n > 100 && worst < 1e-6);
    }
}

#[test]
fn general_jacobian_reduces_to_eq_9_in_the_paper_frame() {
    // Rig O's frame 0 is the paper frame: c_l = (0,0,-z_l), c_r = (z_rv,0,0), R_l0 = I.
    let s = rig_o().unwrap();
    let m = VccModel::from_setup(&s).unwrap();
    let pf = m.paper_frame().unwrap();
    assert!((pf.z_l - 1.5).abs() < 1e-12 && (pf.z_rv - 1.5).abs() < 1e-12);
    let f = Matrix3::from_diagonal(&Vector3::new(602.0, 598.0, 597.0));
    for &(x0, y0, z0) in &[
        (0.1, -0.1, 0.2),
        (-0.2, 0.15, -0.1),
        (0.0, 0.0, 0.0),
        (0.3, 0.2, 0.4),
    ] {
        let zl = z0 + pf.z_l;
        let jv = Matrix3::new(
            1.0 / zl,
            0.0,
            -x0 / (zl * zl),
            0.0,
            1.0 / zl,
            -y0 / (zl * zl),
            z0 / ((x0 - pf.z_rv) * (x0 - pf.z_rv)),
            0.0,
            -1.0 / (x0 - pf.z_rv),
        );
        let j = m.jacobian(&Vec3::new(x0, y0, z0)).unwrap();
        assert!((j - f * jv).abs().max() < 1e-9, "{j} vs {}", f * jv);
    }
}

#[test]
fn left_coordinate_determinant_formula_on_the_tripod() {
    // frame 0 = left frame: det = f_xl f_yl f_xv (b_x z - b_z x) / (z^3 (b_x - x)^2)
    let s = rig_tripod().unwrap();
    let m = VccModel::from_setup(&s).unwrap();
    let b = s.rig.baseline_left();
    for &(x, y, z) in &[(0.1, 0.0, 1.2), (-0.3, 0.2, 1.8), (0.2, -0.2, 0.9)] {
        let d = 602.0 * 598.0 * 597.0 * (b.x * z - b.z * x) / (z * z * z * (b.x - x) * (b.x - x));
        let dn = m.jacobian(&Vec3::new(x, y, z)).unwrap().determinant();
        assert!((d - dn).abs() < 1e-9 * dn.abs(), "{d} vs {dn}");
    }
}

#[test]
fn rank_loss_plane_and_poles() {
    // On the plane through both centres containing r2, det J_X = 0 (docs/method.md §2.4).
    let s = rig_o().unwrap();
    let m = VccModel::from_setup(&s).unwrap();
    let c_l = s.rig.left.centre;
    let c_r = s.rig.right.centre;
    let p = c_l + (c_r - c_l) * 0.3 + m.r_v0().row(1).transpose() * 0.2;
    assert!(m.determinant(&p).abs() < 1e-6);
    // beyond the virtual focal plane: typed error, never a division by ~0
    let beyond = c_r + m.r_v0().row(2).transpose() * -0.01 + Vec3::new(0.0, 0.0, 0.5);
    assert!(matches!(
        m.jacobian_checked(&beyond),
        Err(Error::BeyondVirtualFocalPlane { .. })
    ));
    let behind = c_l - Vec3::new(0.0, 0.0, 0.2);
    assert!(matches!(
        m.jacobian_checked(&behind),
        Err(Error::BehindCamera { camera: 0, .. })
    ));
    let nan = Vec3::new(f64::NAN, 0.0, 0.0);
    assert_eq!(m.jacobian_checked(&nan), Err(Error::NonFinite));
    assert_eq!(
        m.features_from_pixels(&Vec2::new(f64::INFINITY, 1.0), &Vec2::zeros()),
        Err(Error::NonFinite)
    );
    assert_eq!(
        m.triangulate(&Vec3::new(1.0, f64::NAN, 2.0)),
        Err(Error::NonFinite)
    );
}

#[test]
fn vertical_baseline_is_rejected() {
    let s = rig_o().unwrap();
    let right = Camera {
        centre: s.rig.left.centre + Vec3::new(0.0, 0.3, 0.0),
        ..s.rig.right
    };
    let rig = StereoRig::new(s.rig.left, right).unwrap();
    assert_eq!(
        VccModel::new(rig, s.r_vl, Default::default()),
        Err(Error::DegenerateRig)
    );
}

#[test]
fn reference_test_vector_of_rig_o() {
    let s = rig_o().unwrap();
    let m = VccModel::from_setup(&s).unwrap();
    let h = Matrix3::new(
        0.8755830980,
        0.0304231554,
        143.2906977,
        -0.1125542903,
        0.9966987143,
        31.98840721,
        -0.0003283026,
        -0.0000114073,
        1.087673023,
    );
    assert!((m.homography() - h).abs().max() < 1e-6);
    let p_o = Vec3::new(-0.0353553391, 0.1, 0.3181980515);
    let xs = m.features_from_point(&p_o).unwrap();
    assert!((xs - Vec3::new(310.2939518, 273.8897063, 441.7265615)).norm() < 1e-6);
    let j = m.jacobian(&p_o).unwrap();
    let jr = Matrix3::new(
        331.0970439,
        0.0,
        6.438269053,
        0.0,
        328.8970635,
        -18.08917699,
        80.58496841,
        0.0,
        388.8350695,
    );
    assert!((j - jr).abs().max() < 1e-6);
    // corner 1 of the goal pose R = R_0W R_W
    let r_w = rotation_from_zyz(&Vec3::new(-140f64, -30.0, -20.0).map(f64::to_radians));
    let r = s.world.r * r_w;
    let obs = StereoObservation::project(&s.rig, &SquareMarker::default(), &p_o, &r).unwrap();
    assert!((obs.left[0] - Vec2::new(282.5578639, 291.2530493)).norm() < 1e-6);
    assert!((obs.right[0] - Vec2::new(296.8636839, 289.7762235)).norm() < 1e-6);
    let u_rv = m
        .features_from_pixels(&obs.left[0], &obs.right[0])
        .unwrap()
        .z;
    assert!((u_rv - 417.5020569).abs() < 1e-6);
    // the centre's feature by the diagonal intersection equals the direct projection of o
    let f = m.marker_features(&obs).unwrap();
    assert!((f.centre - xs).norm() < 1e-8);
}

#[test]
fn reference_homographies_of_rig_a_and_tripod() {
    let a = VccModel::from_setup(&rig_a().unwrap()).unwrap();
    let ha = Matrix3::new(
        -0.0474771942,
        -0.4473260579,
        740.9032712,
        -0.3563809741,
        0.8501605853,
        244.7019932,
        -0.0015100889,
        -0.0002864262,
        0.9449468713,
    );
    assert!((a.homography() - ha).abs().max() < 1e-6);
    let t = VccModel::from_setup(&rig_tripod().unwrap()).unwrap();
    let ht = Matrix3::new(
        -0.3883063728,
        0.0,
        758.9285097,
        -0.3914627541,
        1.0,
        -78.66999236,
        -0.0016587405,
        0.0,
        0.6666525748,
    );
    assert!((t.homography() - ht).abs().max() < 1e-6);
}

#[test]
fn jw_options() {
    let o = VccModel::from_setup(&rig_o().unwrap()).unwrap();
    // a = (602/1.5, 598/1.5, 597/1.5)
    let pc = o.j_w(JwOption::PaperCorrected).unwrap();
    assert!((pc.m11 - 597.0 / 598.0).abs() < 1e-12);
    assert!((pc.m22 - 597.0 / 602.0).abs() < 1e-12);
    assert!((pc.m33 - 598.0 / 602.0).abs() < 1e-12);
    let pp = o.j_w(JwOption::PaperPrintedJw).unwrap();
    // F_s^-1 F_0: (597/1.5)/(598/2.5)
    assert!((pp.m11 - (597.0 / 1.5) / (598.0 / 2.5)).abs() < 1e-12);
    let ls = o.j_w(JwOption::LsqSkew).unwrap();
    assert!(ls.m11 >= 1.0 && ls.m22 >= 1.0 && ls.m33 >= 1.0);
    let t = VccModel::from_setup(&rig_tripod().unwrap()).unwrap();
    assert_eq!(t.j_w(JwOption::PaperCorrected), Err(Error::NoPaperFrame));
    assert_eq!(t.j_w(JwOption::Identity).unwrap(), Matrix3::identity());
}
