//! The 7-joint Franka Panda of `robots/panda.urdf` through vcc-arm into the core's `Chain<7>`:
//! its limits, forward kinematics against Franka's modified-DH product written out here, the
//! Jacobian and its derivative against finite differences, the dynamics' internal consistency,
//! and the null space of the redundant law.

use std::path::PathBuf;
use vcc_arm::{ArmModel, ArmModelN, Error};
use vcc_core::control::redundant::{null_projector, pseudo_inverse};
use vcc_core::pose::Pose;
use vcc_core::robot::{Chain, Gravity, JointVec};
use vcc_core::so3::log;
use vcc_core::{Mat3, Vec3};

type Q = JointVec<7>;

fn panda_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../robots/panda.urdf")
}

fn panda() -> Chain<7> {
    ArmModelN::<7>::load_urdf(&panda_path(), None)
        .expect("robots/panda.urdf loads as 7 joints")
        .chain
}

/// Franka's documented modified-DH table (Craig): `T_{i-1,i} = Rx(alpha) Tx(a) Rz(q) Tz(d)`,
/// then the flange `Tz(0.107)`.
fn franka_dh_flange(q: &Q) -> Pose {
    let a = [0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088];
    let d = [0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0];
    let h = std::f64::consts::FRAC_PI_2;
    let alpha = [0.0, -h, h, h, -h, h, h];
    let rx = |t: f64| {
        let (s, c) = t.sin_cos();
        Mat3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
    };
    let rz = |t: f64| {
        let (s, c) = t.sin_cos();
        Mat3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    };
    let mut t = Pose::IDENTITY;
    for i in 0..7 {
        let step = Pose {
            r: rx(alpha[i]),
            t: Vec3::zeros(),
        }
        .compose(&Pose {
            r: Mat3::identity(),
            t: Vec3::new(a[i], 0.0, 0.0),
        })
        .compose(&Pose {
            r: rz(q[i]),
            t: Vec3::zeros(),
        })
        .compose(&Pose {
            r: Mat3::identity(),
            t: Vec3::new(0.0, 0.0, d[i]),
        });
        t = t.compose(&step);
    }
    t.compose(&Pose {
        r: Mat3::identity(),
        t: Vec3::new(0.0, 0.0, 0.107),
    })
}

/// A few configurations inside the Panda's ranges (rad).
fn states() -> Vec<Q> {
    vec![
        Q::from([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]),
        Q::from([0.3, 0.4, -0.5, -1.2, 0.7, 2.0, -1.1]),
        Q::from([-1.9, 1.2, 2.1, -0.4, -2.5, 0.3, 2.6]),
        Q::from([2.5, -1.5, -2.7, -2.9, 1.4, 3.5, 0.1]),
    ]
}

#[test]
fn panda_loads_with_franka_limits_and_six_joint_loader_refuses_it() {
    let m = ArmModelN::<7>::load_urdf(&panda_path(), None).unwrap();
    assert_eq!(m.tip_link, "panda_link8");
    assert_eq!(m.joint_names.len(), 7);
    let c = &m.chain;
    let lim = c.position_limits();
    let qmin = [
        -2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973,
    ];
    let qmax = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973];
    for i in 0..7 {
        assert_eq!(lim.min[i], qmin[i], "joint {}", i + 1);
        assert_eq!(lim.max[i], qmax[i], "joint {}", i + 1);
    }
    assert_eq!(
        c.limits().speed,
        Q::from([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
    );
    assert_eq!(
        c.limits().torque,
        Q::from([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
    );
    let masses: f64 = c.inertial().iter().map(|b| b.mass()).sum();
    assert!((masses - 16.062_132).abs() < 1e-9, "{masses}");
    // the 6-joint loader names the count
    match ArmModel::load(&panda_path(), None) {
        Err(e @ Error::JointCount { .. }) => {
            let s = e.to_string();
            assert!(s.contains("7 movable joints"), "{s}");
        }
        other => panic!("expected JointCount, got {other:?}"),
    }
}

#[test]
fn panda_forward_kinematics_is_frankas_modified_dh() {
    let c = panda();
    // Franka's zero pose: flange at (0.088, 0, 0.926) m, z pointing down
    let f0 = c.flange(&Q::zeros()).unwrap();
    assert!(
        (f0.t - Vec3::new(0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107)).norm() < 1e-15,
        "{}",
        f0.t
    );
    for q in states() {
        let f = c.flange(&q).unwrap();
        let d = franka_dh_flange(&q);
        assert!((f.t - d.t).norm() < 1e-14, "{q}: {} vs {}", f.t, d.t);
        assert!((f.r - d.r).abs().max() < 1e-14, "{q}");
    }
}

#[test]
fn panda_jacobian_and_its_derivative_match_finite_differences() {
    let c = panda();
    let h = 1e-6;
    for q in states() {
        let j = c.jacobian(&q).unwrap();
        for k in 0..7 {
            let mut e = Q::zeros();
            e[k] = h;
            let fp = c.flange(&(q + e)).unwrap();
            let fm = c.flange(&(q - e)).unwrap();
            let dp = (fp.t - fm.t) / (2.0 * h);
            let dw = log(&(fp.r * fm.r.transpose())).unwrap() / (2.0 * h);
            let col = j.column(k);
            assert!((col.fixed_rows::<3>(0) - dp).norm() < 1e-8, "{q} col {k}");
            assert!((col.fixed_rows::<3>(3) - dw).norm() < 1e-8, "{q} col {k}");
        }
        let qd = Q::from([0.5, -0.8, 1.1, 0.3, -1.4, 0.9, 2.0]);
        let jd = c.jacobian_dot(&q, &qd).unwrap();
        let hh = 1e-6;
        let fd = (c.jacobian(&(q + qd * hh)).unwrap() - c.jacobian(&(q - qd * hh)).unwrap())
            / (2.0 * hh);
        assert!(
            (jd - fd).abs().max() < 1e-7,
            "{q}: {}",
            (jd - fd).abs().max()
        );
        assert!((jd * qd - c.jdot_qdot(&q, &qd).unwrap()).norm() < 1e-12);
    }
}

#[test]
fn panda_dynamics_is_consistent() {
    let c = panda();
    let qd = Q::from([0.5, -0.8, 1.1, 0.3, -1.4, 0.9, 2.0]);
    let qdd = Q::from([1.0, -2.0, 0.5, 3.0, -1.0, 0.7, -0.3]);
    for q in states() {
        let m = c.mass_matrix(&q).unwrap();
        for k in 0..7 {
            let mut e = Q::zeros();
            e[k] = 1.0;
            let col = c.rnea(&q, &Q::zeros(), &e, Gravity::Off).unwrap();
            assert!((col - m.column(k)).norm() < 1e-12, "{q} col {k}");
        }
        assert!(m.cholesky().is_some(), "M(q) SPD at {q}");
        let tau = c.inverse_dynamics(&q, &qd, &qdd).unwrap();
        let back = c.forward_dynamics(&q, &qd, &tau).unwrap();
        assert!((back - qdd).norm() < 1e-9, "{q}: {}", (back - qdd).norm());
        // C(q, qd) qd from the Christoffel matrix equals the RNEA's
        let cm = c.coriolis_matrix(&q, &qd).unwrap();
        let cv = c.coriolis_vector(&q, &qd).unwrap();
        assert!((cm * qd - cv).norm() < 1e-10 * cv.norm().max(1.0));
        // Mdot - 2C skew: qd^T (Mdot - 2C) qd = 0 with Mdot by central differences
        let hh = 1e-6;
        let mdot = (c.mass_matrix(&(q + qd * hh)).unwrap()
            - c.mass_matrix(&(q - qd * hh)).unwrap())
            / (2.0 * hh);
        let n = mdot - cm * 2.0;
        assert!((n + n.transpose()).abs().max() < 1e-6, "{q}");
    }
    // joint 1 is vertical: no gravity torque about it
    let g = c.gravity(&states()[1]).unwrap();
    assert!(g[0].abs() < 1e-12, "{g}");
}

#[test]
fn panda_null_space_term_does_not_disturb_the_task() {
    let c = panda();
    for q in states() {
        let j = c.jacobian(&q).unwrap();
        let p = pseudo_inverse(&j, 0.0).unwrap();
        let z = Q::from([1.0, -2.0, 0.5, 3.0, -1.0, 0.7, -0.3]);
        let n = null_projector(&j, &p) * z;
        let r = (j * n).norm() / z.norm();
        assert!(r < 1e-12, "{q}: |J (I - J+ J) z| / |z| = {r:e}");
        assert!(n.norm() > 1e-3, "the null space is not empty: {}", n.norm());
    }
}
