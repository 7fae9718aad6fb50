//! `vcc jacobian` end to end: the built binary against the test vector of docs/method.md §9, an
//! invalid point, and bad arguments.

use std::process::{Command, Output};

use serde_json::Value;

fn vcc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vcc"))
        .args(args)
        .output()
        .expect("the vcc binary runs")
}

fn json_of(args: &[&str]) -> Value {
    let out = vcc(args);
    assert!(
        out.status.success(),
        "vcc {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("valid JSON on stdout")
}

fn num(v: &Value) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("expected a number, got {v}"))
}

fn assert_vec(v: &Value, expect: &[f64], tol: f64) {
    let a = v
        .as_array()
        .unwrap_or_else(|| panic!("expected an array, got {v}"));
    assert_eq!(a.len(), expect.len());
    for (x, e) in a.iter().zip(expect) {
        assert!((num(x) - e).abs() <= tol, "{v} vs {expect:?}");
    }
}

const XS_REF: [f64; 3] = [310.2939518, 273.8897063, 441.7265615];
const JX_REF: [[f64; 3]; 3] = [
    [331.0970439, 0.0, 6.438269053],
    [0.0, 328.8970635, -18.08917699],
    [80.58496841, 0.0, 388.8350695],
];

#[test]
fn paper_goal_on_rig_o_matches_the_test_vector() {
    for rig in ["o", concat!(env!("CARGO_MANIFEST_DIR"), "/configs/o.toml")] {
        let j = json_of(&[
            "jacobian",
            "--rig",
            rig,
            "--point",
            "-0.0353553391,0.1,0.3181980515",
            "--json",
        ]);
        assert_eq!(j["valid"], Value::Bool(true));
        assert_eq!(j["reason"], Value::Null);
        assert_eq!(j["near_singular"], Value::Bool(false));
        assert_eq!(j["frame"], "0");
        assert_eq!(j["rig"]["name"], "o");
        assert_vec(&j["features"], &XS_REF, 1e-6);
        let rows = j["jacobian"].as_array().unwrap();
        assert_eq!(rows.len(), 3);
        for (row, e) in rows.iter().zip(JX_REF) {
            assert_vec(row, &e, 1e-6);
        }
        assert!((num(&j["left_depth"]) - 1.8181980515).abs() < 1e-9);
        assert!((num(&j["virtual_depth"]) - 1.5353553391).abs() < 1e-9);
        let det_closed = num(&j["det_closed_form"]);
        let det_numeric = num(&j["det_numeric"]);
        assert!((det_closed - det_numeric).abs() < 1e-9 * det_numeric.abs());
        // det of the reference J_X (its zeros are exact): J11 J22 J33 - J13 J22 J31
        let det_ref =
            JX_REF[0][0] * JX_REF[1][1] * JX_REF[2][2] - JX_REF[0][2] * JX_REF[1][1] * JX_REF[2][0];
        assert!((det_numeric - det_ref).abs() < 1e-7 * det_ref.abs());
        let cond = num(&j["cond"]);
        assert!((1.0..10.0).contains(&cond), "cond {cond}");
        let fd = num(&j["finite_difference"]["max_abs_diff"]);
        assert!(fd < 1e-5, "FD disagreement {fd}");
    }
}

#[test]
fn world_frame_gives_j_x_r_0w() {
    // the paper goal in W is (0.6, 0.7, 1.5) m; R_0W = Ry(-45 deg)
    let j = json_of(&[
        "jacobian",
        "--point",
        "0.6,0.7,1.5",
        "--frame",
        "world",
        "--json",
    ]);
    assert_eq!(j["frame"], "world");
    assert_vec(
        &j["point_frame0"],
        &[-0.0353553391, 0.1, 0.3181980515],
        1e-9,
    );
    assert_vec(&j["features"], &XS_REF, 1e-6);
    let (c, s) = ((-45f64).to_radians().cos(), (-45f64).to_radians().sin());
    let r = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]];
    let rows = j["jacobian"].as_array().unwrap();
    for (i, row) in rows.iter().enumerate() {
        let expect: Vec<f64> = (0..3)
            .map(|k| (0..3).map(|m| JX_REF[i][m] * r[m][k]).sum())
            .collect();
        assert_vec(row, &expect, 1e-6);
    }
    assert!(num(&j["finite_difference"]["max_abs_diff"]) < 1e-5);
}

#[test]
fn point_beyond_the_virtual_focal_plane_is_reported_not_failed() {
    // tripod: right centre at x = 0.30 m; x = 0.8 m is 0.5 m to its right, so D = -0.5 m
    let j = json_of(&[
        "jacobian", "--rig", "tripod", "--point", "0.8,0,1", "--json",
    ]);
    assert_eq!(j["valid"], Value::Bool(false));
    let reason = j["reason"].as_str().unwrap();
    assert!(reason.contains("virtual focal plane"), "{reason}");
    assert!((num(&j["virtual_depth"]) + 0.5).abs() < 1e-12);
    assert!((num(&j["left_depth"]) - 1.0).abs() < 1e-12);
    assert_eq!(j["jacobian"], Value::Null);
    assert_eq!(j["features"], Value::Null);

    // the human-readable report says the same and exits 0
    let out = vcc(&["jacobian", "--rig", "tripod", "--point", "0.8,0,1"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("valid        NO: point at or beyond the virtual focal plane"),
        "{text}"
    );

    // behind the left camera
    let j = json_of(&["jacobian", "--rig", "tripod", "--point=0.1,0,-1", "--json"]);
    assert_eq!(j["valid"], Value::Bool(false));
    assert!(j["reason"].as_str().unwrap().contains("left camera"));
}

#[test]
fn bad_arguments_and_missing_rig_files_exit_2() {
    let missing = "/nonexistent/dir/rig_that_is_not_there.toml";
    let out = vcc(&["jacobian", "--rig", missing, "--point", "0,0,1"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(missing), "{err}");
    assert!(out.stdout.is_empty());

    let out = vcc(&["jacobian", "--rig", "nonesuch", "--point", "0,0,1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown rig `nonesuch`"));

    let out = vcc(&["jacobian", "--point", "1,2"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("x,y,z"));

    let out = vcc(&["jacobian", "--point", "0,0,1", "--frame", "left"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn help_explains_units_and_frames() {
    let out = vcc(&["jacobian", "--help"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for word in [
        "px/m",
        "frame 0",
        "J_X R_0W",
        "virtual focal plane",
        "--json",
    ] {
        assert!(text.contains(word), "`{word}` missing from:\n{text}");
    }
    let out = vcc(&["--help"]);
    assert!(out.status.success());
    assert!(String::from_utf8(out.stdout).unwrap().contains("jacobian"));
}
