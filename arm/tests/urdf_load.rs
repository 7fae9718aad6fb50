//! The shipped UR5 descriptions against the built-in `Chain::ur5()`, and bad URDFs giving errors
//! that name the element.

use std::path::PathBuf;
use vcc_arm::{ArmModel, Error};
use vcc_core::Vec6;
use vcc_core::robot::{Chain, JointKind};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn states() -> Vec<(Vec6, Vec6, Vec6, Vec6)> {
    let mut out = Vec::new();
    let mut x = 0.123_f64;
    let mut next = || {
        // a fixed logistic sequence in (-1, 1)
        x = 3.99 * x * (1.0 - x);
        2.0 * x - 1.0
    };
    for _ in 0..20 {
        let mut v = [Vec6::zeros(); 4];
        for (k, vk) in v.iter_mut().enumerate() {
            for e in vk.iter_mut() {
                *e = next() * [3.0, 2.0, 2.0, 4.0][k];
            }
        }
        out.push((v[0], v[1], v[2], v[3]));
    }
    out
}

/// The largest absolute difference of everything the controller uses between two chains.
fn max_difference(a: &Chain, b: &Chain) -> f64 {
    let mut worst = (a.theta() - b.theta()).amax();
    for (q, qd, qdr, qdd) in states() {
        let d = [
            (a.flange(&q).unwrap().r - b.flange(&q).unwrap().r).amax(),
            (a.flange(&q).unwrap().t - b.flange(&q).unwrap().t).amax(),
            (a.jacobian(&q).unwrap() - b.jacobian(&q).unwrap()).amax(),
            (a.jacobian_dot(&q, &qd).unwrap() - b.jacobian_dot(&q, &qd).unwrap()).amax(),
            (a.mass_matrix(&q).unwrap() - b.mass_matrix(&q).unwrap()).amax(),
            (a.inverse_dynamics(&q, &qd, &qdd).unwrap()
                - b.inverse_dynamics(&q, &qd, &qdd).unwrap())
            .amax(),
            (a.regressor(&q, &qd, &qdr, &qdd).unwrap() - b.regressor(&q, &qd, &qdr, &qdd).unwrap())
                .amax(),
        ];
        worst = d.iter().fold(worst, |m, x| m.max(*x));
    }
    worst
}

#[test]
fn the_ur5_dh_table_is_the_built_in_chain_bit_for_bit() {
    let m = ArmModel::load(&root().join("robots/ur5_dh.toml"), None).unwrap();
    let u = Chain::ur5();
    assert_eq!(m.chain.dh(), u.dh());
    assert_eq!(m.chain.theta(), u.theta());
    assert_eq!(m.chain.limits(), u.limits());
    assert_eq!(m.chain.position_limits(), u.position_limits());
    assert_eq!(max_difference(&m.chain, &u), 0.0);
}

#[test]
fn the_ur5_urdf_is_the_built_in_chain_to_rounding() {
    let m = ArmModel::load(&root().join("robots/ur5.urdf"), None).unwrap();
    assert_eq!(m.tip_link, "flange");
    assert_eq!(m.joint_names[0], "shoulder_pan_joint");
    let u = Chain::ur5();
    assert_eq!(m.chain.limits(), u.limits());
    assert_eq!(m.chain.position_limits(), u.position_limits());
    assert_eq!(m.chain.joint_kinds(), [JointKind::Revolute; 6]);
    // the kinematics are bit-identical (same DH numbers through the general joint form) ...
    for (q, qd, _, _) in states() {
        assert_eq!(m.chain.flange(&q).unwrap(), u.flange(&q).unwrap());
        assert_eq!(m.chain.jacobian(&q).unwrap(), u.jacobian(&q).unwrap());
        assert_eq!(
            m.chain.jdot_qdot(&q, &qd).unwrap(),
            u.jdot_qdot(&q, &qd).unwrap()
        );
    }
    // ... the inertials went through the URDF's decimal link frames: rounding only
    let d = max_difference(&m.chain, &u);
    println!("UR5 URDF vs Chain::ur5(): max abs difference {d:e}");
    assert!(d < 1e-12, "{d}");
}

fn load(text: &str, tip: &str) -> Result<ArmModel, Error> {
    ArmModel::from_urdf_str(text, Some(tip))
}

const HEAD: &str = r#"<?xml version="1.0"?><robot name="bad">"#;

fn link(name: &str) -> String {
    format!(
        r#"<link name="{name}"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>"#
    )
}

fn joint(name: &str, kind: &str, parent: &str, child: &str) -> String {
    format!(
        r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>"#
    )
}

/// A valid 6-joint arm base, l1..l6, plus `extra` elements.
fn arm(extra: &str) -> String {
    let mut s = String::from(HEAD);
    s += &link("base");
    let mut parent = "base".to_string();
    for i in 1..=6 {
        let l = format!("l{i}");
        s += &link(&l);
        s += &joint(&format!("j{i}"), "revolute", &parent, &l);
        parent = l;
    }
    s += extra;
    s += "</robot>";
    s
}

#[test]
fn a_valid_arm_loads() {
    let m = load(&arm(""), "l6").unwrap();
    assert_eq!(m.joint_names, ["j1", "j2", "j3", "j4", "j5", "j6"]);
}

#[test]
fn a_missing_tip_is_named() {
    let e = load(&arm(""), "tool0").unwrap_err();
    assert!(matches!(e, Error::MissingTip { .. }), "{e}");
    let s = e.to_string();
    assert!(s.contains("`tool0`") && s.contains("l6"), "{s}");
}

#[test]
fn a_loop_is_named() {
    // l3 gets a second parent: a closed kinematic loop
    let e = load(&arm(&joint("close", "revolute", "l5", "l3")), "l6").unwrap_err();
    assert!(matches!(e, Error::Loop(_)), "{e}");
    let s = e.to_string();
    assert!(s.contains("`l3`") && s.contains("`close`"), "{s}");
    // a cycle with no root at all
    let mut t = String::from(HEAD);
    t += &link("a");
    t += &link("b");
    t += &joint("ab", "revolute", "a", "b");
    t += &joint("ba", "revolute", "b", "a");
    t += "</robot>";
    let e = load(&t, "b").unwrap_err();
    assert!(matches!(e, Error::Loop(_)), "{e}");
    assert!(e.to_string().contains("cycle"), "{e}");
}

#[test]
fn a_non_serial_branch_is_named() {
    let extra = link("finger") + &joint("finger_joint", "prismatic", "l4", "finger");
    let e = load(&arm(&extra), "l6").unwrap_err();
    let s = e.to_string();
    assert!(matches!(e, Error::Branch { .. }), "{s}");
    assert!(s.contains("`finger_joint`") && s.contains("`l4`"), "{s}");
    // a fixed attachment is not a branch: its mass is carried by l4
    let extra = link("box") + &joint("box_joint", "fixed", "l4", "box");
    let with_box = load(&arm(&extra), "l6").unwrap();
    let without = load(&arm(""), "l6").unwrap();
    assert_eq!(with_box.chain.theta()[30], without.chain.theta()[30] + 1.0);
}

#[test]
fn zero_mass_with_inertia_is_named() {
    let extra = r#"<link name="ghost"><inertial><mass value="0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>"#
        .to_string()
        + &joint("ghost_joint", "fixed", "l6", "ghost");
    let e = load(&arm(&extra), "l6").unwrap_err();
    assert!(matches!(e, Error::ZeroMassWithInertia { .. }), "{e}");
    assert!(e.to_string().contains("`ghost`"), "{e}");
}

#[test]
fn wrong_joint_counts_and_types_are_named() {
    // 7 movable joints
    let extra = link("l7") + &joint("j7", "revolute", "l6", "l7");
    let e = load(&arm(&extra), "l7").unwrap_err();
    assert!(matches!(e, Error::JointCount { found: 7, .. }), "{e}");
    assert!(e.to_string().contains("j7"), "{e}");
    let extra = link("l7") + &joint("j7", "floating", "l6", "l7");
    let e = load(&arm(&extra), "l7").unwrap_err();
    assert!(
        e.to_string().contains("`j7`") && e.to_string().contains("floating"),
        "{e}"
    );
    // a bad limit names the joint
    let bad = arm("").replacen(r#"effort="10""#, r#"effort="0""#, 1);
    let e = load(&bad, "l6").unwrap_err();
    assert!(e.to_string().contains("joint `j1` limit"), "{e}");
}

#[test]
fn a_modified_dh_table_is_the_same_arm_as_its_standard_form() {
    // the UR5 in modified DH: row i holds (a_{i-1}, alpha_{i-1}, d_i); the link frames move, so
    // the CoMs are given in the modified frames (computed here from the standard ones)
    let std = ArmModel::load(&root().join("robots/ur5_dh.toml"), None).unwrap();
    let s = &std.chain;
    let d = vcc_core::robot::ur5::D;
    let a = vcc_core::robot::ur5::A;
    let al = vcc_core::robot::ur5::ALPHA;
    let mut t = String::from("name = \"ur5m\"\nconvention = \"modified\"\n");
    for i in 0..6 {
        // standard {i} -> modified {i}: the modified frame i sits at joint i's axis, i.e. the
        // standard frame {i-1} turned with the joint; the standard {i} is modified {i} * Tz(0)
        // Tx(a_i) Rx(alpha_i) -- express the standard-frame body in the modified frame
        let f = vcc_core::pose::Pose {
            r: vcc_core::so3::rx(al[i]),
            t: vcc_core::Vec3::new(a[i], 0.0, 0.0),
        };
        let ip = s.inertial()[i];
        let body = vcc_arm::Body {
            mass: ip.mass(),
            com: ip.com().unwrap(),
            inertia: ip.inertia_com(),
        }
        .transformed(&f);
        let (am, alm) = if i == 0 {
            (0.0, 0.0)
        } else {
            (a[i - 1], al[i - 1])
        };
        let ic = body.inertia;
        t += &format!(
            "[[joint]]\nd = {}\na = {am}\nalpha = {alm}\nlower = -6.283185307179586\nupper = 6.283185307179586\nvelocity = 3.141592653589793\neffort = {}\nmass = {}\ncom = [{}, {}, {}]\ninertia = [{}, {}, {}, {}, {}, {}]\n",
            d[i],
            s.limits().torque[i],
            body.mass,
            body.com.x,
            body.com.y,
            body.com.z,
            ic[(0, 0)],
            ic[(0, 1)],
            ic[(0, 2)],
            ic[(1, 1)],
            ic[(1, 2)],
            ic[(2, 2)]
        );
    }
    let m = ArmModel::from_dh_str(&t).unwrap();
    // the flange: modified {6} is standard {6} without Tx(a_6) Rx(alpha_6) = identity for the UR5
    for (q, qd, qdr, qdd) in states() {
        let (fa, fb) = (m.chain.flange(&q).unwrap(), s.flange(&q).unwrap());
        assert!((fa.t - fb.t).amax() < 1e-14 && (fa.r - fb.r).amax() < 1e-14);
        let ta = m.chain.regressor(&q, &qd, &qdr, &qdd).unwrap() * m.chain.theta();
        let tb = s.regressor(&q, &qd, &qdr, &qdd).unwrap() * s.theta();
        assert!((ta - tb).amax() < 1e-11 * tb.amax().max(1.0), "{ta} {tb}");
        assert!((m.chain.mass_matrix(&q).unwrap() - s.mass_matrix(&q).unwrap()).amax() < 1e-12);
    }
}
