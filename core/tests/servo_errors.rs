//! Bad inputs to the servo laws return the right error variant and never panic (docs/method.md §2.4).

use vcc_core::ibvs::LhatVariant;
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::rigs::rig_o;
use vcc_core::servo::{ClassicalLaw4, VccLaw, VccPreset};
use vcc_core::vcc::{MarkerFeatures, VccModel};
use vcc_core::{Error, Mat3, Vec2, Vec3};

fn setup() -> (VccModel, StereoObservation) {
    let s = rig_o().unwrap();
    let d = StereoObservation::project(
        &s.rig,
        &SquareMarker::default(),
        &Vec3::new(0.0, 0.05, 0.1),
        &s.world.r,
    )
    .unwrap();
    (VccModel::from_setup(&s).unwrap(), d)
}

/// `X_s` of a point by the formulas of eqs 4-7, without the validity checks (so that points
/// behind the virtual focal plane can be fed in).
fn raw_features(m: &VccModel, p: &Vec3) -> Vec3 {
    let l = m.rig().left.to_camera(p);
    let k = m.rig().left.intrinsics;
    let pv = m.r_v0() * (p - m.rig().right.centre);
    let kv = m.k_v();
    Vec3::new(
        k.fx * l.x / l.z + k.cx,
        k.fy * l.y / l.z + k.cy,
        kv.fx * pv.x / pv.z + kv.cx,
    )
}

fn marker_at(m: &VccModel, p: &Vec3) -> MarkerFeatures {
    let c = SquareMarker::default().corners(p, &Mat3::identity());
    MarkerFeatures {
        corners: c.map(|q| raw_features(m, &q)),
        centre: raw_features(m, p),
    }
}

#[test]
fn nan_and_infinite_pixels_are_rejected() {
    let (m, d) = setup();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for preset in VccPreset::ALL {
            let mut law = VccLaw::new(m, preset.config(5.0), &d).unwrap();
            let mut o = d;
            o.right[1] = Vec2::new(bad, 100.0);
            assert_eq!(law.step(&o), Err(Error::NonFinite), "{}", preset.name());
        }
        let mut c = ClassicalLaw4::from_observation(*m.rig(), 5.0, LhatVariant::Mean, &d).unwrap();
        let mut o = d;
        o.left[3] = Vec2::new(1.0, bad);
        assert_eq!(c.step(&o), Err(Error::NonFinite));
    }
}

#[test]
fn points_beyond_the_virtual_focal_plane_or_behind_the_left_camera_are_refused() {
    let (m, d) = setup();
    let mut law = VccLaw::new(m, VccPreset::TriLog.config(5.0), &d).unwrap();
    // right of the right centre (D < 0) yet in front of the right camera
    let beyond = Vec3::new(1.55, 0.0, 1.0);
    assert!(m.virtual_depth(&beyond) < 0.0);
    assert!(matches!(
        law.step_features(&marker_at(&m, &beyond)),
        Err(Error::BeyondVirtualFocalPlane { .. })
    ));
    // 3 cm in front of the left centre: Z below the 5 cm margin
    let close = m.rig().left.centre + Vec3::new(0.0, 0.0, 0.03);
    assert!(matches!(
        law.step_features(&marker_at(&m, &close)),
        Err(Error::BehindCamera { camera: 0, .. })
    ));
    // within the margin of D = 0 (1 cm): refused before the pole
    let near = Vec3::new(m.rig().right.centre.x - 0.01, 0.0, 0.3);
    assert!(matches!(
        law.step_features(&marker_at(&m, &near)),
        Err(Error::BeyondVirtualFocalPlane { .. })
    ));
    // a valid marker still works afterwards: errors leave the law usable
    assert!(law.step(&d).is_ok());
}

#[test]
fn degenerate_marker_and_bad_gains() {
    let (m, d) = setup();
    let mut law = VccLaw::new(m, VccPreset::Log.config(5.0), &d).unwrap();
    let mut o = d;
    o.left = [o.left[0]; 4];
    o.right = [o.right[0]; 4];
    assert_eq!(law.step(&o), Err(Error::DegenerateFrame));
    assert_eq!(
        VccLaw::new(m, VccPreset::Log.config(-1.0), &d),
        Err(Error::InvalidParameter)
    );
    assert_eq!(
        VccLaw::new(m, VccPreset::Log.config(f64::NAN), &d),
        Err(Error::NonFinite)
    );
}
