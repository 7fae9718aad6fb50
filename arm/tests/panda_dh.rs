//! The 7-joint DH table `robots/panda-dh.toml` (Franka's modified-DH parameters plus the flange
//! row `d = 0.107`) is the same arm as `robots/panda.urdf`: both describe the same frames (the
//! URDF's `panda_link{i}` are the modified-DH frames {i}, its tip `panda_link8` the flange), so
//! forward kinematics and the Jacobian must agree to 1e-9 at random configurations with no
//! extra transform, and so must M(q) and g(q) (the table's inertials are the URDF's). The table
//! also goes through the URDF export (the MuJoCo plant's input) and against pinocchio's
//! reference values of the URDF Panda.

mod common;

use common::{nums, reference_doc, rel, root, row_major};
use vcc_arm::ArmModelN;
use vcc_arm::dh::DhTable;
use vcc_core::robot::{Chain, JointVec};

type Q = JointVec<7>;
const TOL: f64 = 1e-9;

fn dh_panda() -> ArmModelN<7> {
    ArmModelN::<7>::load(&root().join("robots/panda-dh.toml"), None)
        .expect("robots/panda-dh.toml loads as 7 joints")
}

fn urdf_panda() -> Chain<7> {
    ArmModelN::<7>::load(&root().join("robots/panda.urdf"), None)
        .expect("robots/panda.urdf loads as 7 joints")
        .chain
}

/// `n` configurations drawn uniformly inside the Panda's joint ranges (a fixed-seed xorshift, so
/// a failure is reproducible).
fn random_states(c: &Chain<7>, n: usize) -> Vec<Q> {
    let mut s: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut u = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let lim = c.position_limits();
    (0..n)
        .map(|_| Q::from_fn(|j, _| lim.min[j] + (lim.max[j] - lim.min[j]) * u()))
        .collect()
}

/// Largest absolute entry difference of two equal-length slices.
fn max_abs(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
}

#[test]
fn panda_dh_table_has_the_urdfs_joints_limits_and_masses() {
    let m = dh_panda();
    assert_eq!(m.name, "panda");
    assert_eq!(m.tip_link, "flange");
    assert_eq!(m.joint_names.len(), 7);
    let (d, u) = (&m.chain, urdf_panda());
    assert_eq!(d.position_limits(), u.position_limits());
    assert_eq!(d.limits(), u.limits());
    let (md, mu): (f64, f64) = (
        d.inertial().iter().map(|b| b.mass()).sum(),
        u.inertial().iter().map(|b| b.mass()).sum(),
    );
    assert!((md - mu).abs() < 1e-12, "{md} vs {mu}");
    // Franka's zero pose: flange at (0.088, 0, 0.926) m
    let f0 = d.flange(&Q::zeros()).unwrap();
    assert!(
        (f0.t - vcc_core::Vec3::new(0.088, 0.0, 0.926)).norm() < 1e-12,
        "{}",
        f0.t
    );
}

#[test]
fn panda_dh_table_agrees_with_the_urdf_chain_at_random_configurations() {
    let d = dh_panda().chain;
    let u = urdf_panda();
    let mut worst = [0.0f64; 4];
    for q in random_states(&u, 200) {
        let (fd, fu) = (d.flange(&q).unwrap(), u.flange(&q).unwrap());
        let e = [
            max_abs(fd.t.as_slice(), fu.t.as_slice())
                .max(max_abs(&row_major(&fd.r), &row_major(&fu.r))),
            max_abs(
                &row_major(&d.jacobian(&q).unwrap()),
                &row_major(&u.jacobian(&q).unwrap()),
            ),
            rel(
                &row_major(&d.mass_matrix(&q).unwrap()),
                &row_major(&u.mass_matrix(&q).unwrap()),
            ),
            rel(
                d.gravity(&q).unwrap().as_slice(),
                u.gravity(&q).unwrap().as_slice(),
            ),
        ];
        for (w, x) in worst.iter_mut().zip(e) {
            *w = w.max(x);
        }
    }
    eprintln!(
        "DH vs URDF Panda, 200 configurations: FK {:.1e} m/-, J {:.1e}, M {:.1e} rel, g {:.1e} rel",
        worst[0], worst[1], worst[2], worst[3]
    );
    for (what, w) in ["flange pose", "Jacobian", "mass matrix", "gravity"]
        .iter()
        .zip(worst)
    {
        assert!(w < TOL, "{what}: {w:e}");
    }
}

#[test]
fn panda_dh_table_agrees_with_pinocchios_urdf_panda() {
    let doc = reference_doc("panda_reference.json");
    let c = dh_panda().chain;
    for s in doc["states"].as_array().unwrap() {
        let q = Q::from_row_slice(&nums(s, "q"));
        let f = c.flange(&q).unwrap();
        for (what, ours, theirs) in [
            ("tip_r", row_major(&f.r), nums(s, "tip_r")),
            ("tip_p", f.t.as_slice().to_vec(), nums(s, "tip_p")),
            (
                "jacobian",
                row_major(&c.jacobian(&q).unwrap()),
                nums(s, "jacobian"),
            ),
        ] {
            let r = rel(&ours, &theirs);
            assert!(r < TOL, "{what} at {q}: {r:e}");
        }
    }
}

#[test]
fn panda_dh_table_exported_as_urdf_is_the_same_arm() {
    let text = std::fs::read_to_string(root().join("robots/panda-dh.toml")).unwrap();
    let m = dh_panda();
    let serial = DhTable::from_toml(&text).unwrap().to_serial().unwrap();
    let urdf = vcc_arm::export::to_urdf(&m.name, &serial);
    let back = ArmModelN::<7>::from_urdf_str(&urdf, Some(&m.tip_link)).unwrap();
    for q in random_states(&m.chain, 20) {
        let (a, b) = (m.chain.flange(&q).unwrap(), back.chain.flange(&q).unwrap());
        assert!(max_abs(a.t.as_slice(), b.t.as_slice()) < 1e-12, "{q}");
        assert!(max_abs(&row_major(&a.r), &row_major(&b.r)) < 1e-12, "{q}");
        let r = rel(
            &row_major(&m.chain.mass_matrix(&q).unwrap()),
            &row_major(&back.chain.mass_matrix(&q).unwrap()),
        );
        assert!(r < 1e-12, "{q}: {r:e}");
    }
    assert_eq!(back.chain.position_limits(), m.chain.position_limits());
}

#[test]
fn a_flange_row_moves_only_the_flange_and_the_six_joint_loader_names_seven_rows() {
    let text = std::fs::read_to_string(root().join("robots/panda-dh.toml")).unwrap();
    let no_flange = text.replace("[flange]\nd = 0.107\n", "");
    assert_ne!(
        no_flange, text,
        "the test's edit must remove the flange row"
    );
    let a = dh_panda().chain;
    let b = ArmModelN::<7>::from_dh_str(&no_flange).unwrap().chain;
    for q in random_states(&a, 5) {
        let (fa, fb) = (a.flange(&q).unwrap(), b.flange(&q).unwrap());
        // the flange is 0.107 m further along z_7, same orientation
        let expect = fb.t + fb.r * vcc_core::Vec3::new(0.0, 0.0, 0.107);
        assert!((fa.t - expect).norm() < 1e-12, "{q}");
        assert!((fa.r - fb.r).abs().max() < 1e-15, "{q}");
    }
    match vcc_arm::ArmModel::from_dh_str(&text) {
        Err(e @ vcc_arm::Error::JointCount { .. }) => {
            assert!(e.to_string().contains("7 movable joints"), "{e}");
        }
        other => panic!("expected JointCount, got {other:?}"),
    }
    // an unknown key in the flange row is refused
    let bad = text.replace(
        "[flange]\nd = 0.107\n",
        "[flange]\nd = 0.107\nlength = 1.0\n",
    );
    assert!(DhTable::from_toml(&bad).is_err());
}
