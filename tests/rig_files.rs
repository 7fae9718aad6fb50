//! The rig files in `configs/` against the built-in rigs and the reference numbers of
//! docs/method.md §9, round trips through `rig_to_toml`, and the error messages of bad rig files.

use std::path::PathBuf;

use vcc_core::rigs::{self, RigSetup};
use vcc_core::vcc::VccModel;
use vcc_core::{Mat3, Vec3};
use vcc_rig::file::{load_rig, load_rig_document, parse_rig, resolve_rig, rig_to_toml};

fn config(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("configs")
        .join(format!("{name}.toml"))
}

fn config_text(name: &str) -> String {
    std::fs::read_to_string(config(name)).unwrap()
}

fn builtin(name: &str) -> RigSetup {
    match name {
        "o" => rigs::rig_o().unwrap(),
        "a" => rigs::rig_a().unwrap(),
        "tripod" => rigs::rig_tripod().unwrap(),
        "parallel" => rigs::rig_parallel().unwrap(),
        _ => panic!("no built-in {name}"),
    }
}

fn mat(rows: [[f64; 3]; 3]) -> Mat3 {
    Mat3::from_fn(|i, j| rows[i][j])
}

/// Largest absolute difference between two set-ups over every number they hold.
fn max_diff(a: &RigSetup, b: &RigSetup) -> f64 {
    let mut d: f64 = 0.0;
    for (ca, cb) in [(&a.rig.left, &b.rig.left), (&a.rig.right, &b.rig.right)] {
        assert_eq!((ca.width, ca.height), (cb.width, cb.height));
        let (ka, kb) = (&ca.intrinsics, &cb.intrinsics);
        for (x, y) in [
            (ka.fx, kb.fx),
            (ka.fy, kb.fy),
            (ka.cx, kb.cx),
            (ka.cy, kb.cy),
            (ka.skew, kb.skew),
        ] {
            d = d.max((x - y).abs());
        }
        let (da, db) = (&ca.distortion, &cb.distortion);
        for (x, y) in [
            (da.k1, db.k1),
            (da.k2, db.k2),
            (da.p1, db.p1),
            (da.p2, db.p2),
            (da.k3, db.k3),
        ] {
            d = d.max((x - y).abs());
        }
        d = d.max((ca.r_c0 - cb.r_c0).abs().max());
        d = d.max((ca.centre - cb.centre).abs().max());
    }
    d = d.max((a.r_vl - b.r_vl).abs().max());
    d = d.max((a.world.r - b.world.r).abs().max());
    d.max((a.world.t - b.world.t).abs().max())
}

#[test]
fn config_files_are_the_builtin_rigs() {
    // configs/parallel.toml keeps the default R_vl (the import story of the README); the built-in
    // parallel rig is that file with the tuned R_vl of docs/results/tuned-rigs/parallel-tuned.toml
    let file = load_rig_document(config("parallel")).unwrap();
    let tuned = load_rig(
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("docs/results/tuned-rigs/parallel-tuned.toml"),
    )
    .unwrap();
    let mut expect = file.setup;
    expect.r_vl = tuned.r_vl;
    let d = max_diff(&expect, &builtin("parallel"));
    assert!(d < 1e-9, "built-in parallel differs by {d:e}");
    for name in rigs::BUILTIN_NAMES.into_iter().filter(|n| *n != "parallel") {
        let doc = load_rig_document(config(name)).unwrap();
        assert_eq!(doc.name, name);
        assert!(!doc.description.is_empty());
        let d = max_diff(&doc.setup, &builtin(name));
        assert!(
            d < 1e-9,
            "configs/{name}.toml differs from the built-in by {d:e}"
        );
        // the file path resolves too, and the built-in name gives the built-in
        let path = config(name);
        let via_path = resolve_rig(path.to_str().unwrap()).unwrap();
        assert_eq!(via_path, doc.setup);
        assert_eq!(resolve_rig(name).unwrap(), builtin(name));
    }
}

#[test]
fn homographies_match_method_section_9() {
    let expect = [
        (
            "o",
            [
                [0.8755830980, 0.0304231554, 143.2906977],
                [-0.1125542903, 0.9966987143, 31.98840721],
                [-0.0003283026, -0.0000114073, 1.087673023],
            ],
        ),
        (
            "a",
            [
                [-0.0474771942, -0.4473260579, 740.9032712],
                [-0.3563809741, 0.8501605853, 244.7019932],
                [-0.0015100889, -0.0002864262, 0.9449468713],
            ],
        ),
        (
            "tripod",
            [
                [-0.3883063728, 0.0, 758.9285097],
                [-0.3914627541, 1.0, -78.66999236],
                [-0.0016587405, 0.0, 0.6666525748],
            ],
        ),
    ];
    for (name, h) in expect {
        let setup = load_rig(config(name)).unwrap();
        let model = VccModel::from_setup(&setup).unwrap();
        let d = (model.homography() - mat(h)).abs().max();
        // the reference is printed to 10 significant digits (7 decimals on the largest entries)
        assert!(
            d < 1e-7,
            "H of {name} differs from docs/method.md §9 by {d:e}"
        );
    }
}

#[test]
// The reference numbers are copied as printed in docs/method.md §9 (0.7071067812 included).
#[allow(clippy::approx_constant)]
fn reference_rotations_match_method_section_9() {
    let o = load_rig(config("o")).unwrap();
    let r_r0 = mat([
        [0.1959966665, -0.0348994967, 0.9799833324],
        [0.0068443544, 0.9993908270, 0.0342217721],
        [-0.9805806757, 0.0, 0.1961161351],
    ]);
    assert!((o.rig.right.r_c0 - r_r0).abs().max() < 1e-9);
    let r_0w = mat([
        [0.7071067812, 0.0, -0.7071067812],
        [0.0, 1.0, 0.0],
        [0.7071067812, 0.0, 0.7071067812],
    ]);
    assert!((o.world.r - r_0w).abs().max() < 1e-9);
    assert!((o.world.t - Vec3::new(0.6010407640, -0.6, -1.1667261890)).norm() < 1e-9);
    let model = VccModel::from_setup(&o).unwrap();
    let pf = model.paper_frame().unwrap();
    assert!((pf.z_l - 1.5).abs() < 1e-12 && (pf.z_rv - 1.5).abs() < 1e-12);
}

#[test]
fn rig_o_test_vector_at_the_paper_goal() {
    let model = VccModel::from_setup(&load_rig(config("o")).unwrap()).unwrap();
    let p_o = Vec3::new(-0.0353553391, 0.1, 0.3181980515);
    let xs = model.features_from_point(&p_o).unwrap();
    let xs_ref = Vec3::new(310.2939518, 273.8897063, 441.7265615);
    assert!((xs - xs_ref).abs().max() < 1e-6, "X_s(o) = {xs}");
    let (j, check) = model.jacobian_checked(&p_o).unwrap();
    let j_ref = mat([
        [331.0970439, 0.0, 6.438269053],
        [0.0, 328.8970635, -18.08917699],
        [80.58496841, 0.0, 388.8350695],
    ]);
    assert!((j - j_ref).abs().max() < 1e-6, "J_X = {j}");
    assert!(!check.near_singular);
    // the same goal given in W: p_W = (0.6, 0.7, 1.5)
    let setup = load_rig(config("o")).unwrap();
    let p_w = setup.world.apply(&Vec3::new(0.6, 0.7, 1.5));
    assert!((p_w - p_o).abs().max() < 1e-10);
}

#[test]
fn rig_to_toml_round_trips_exactly() {
    for name in rigs::BUILTIN_NAMES {
        for setup in [builtin(name), load_rig(config(name)).unwrap()] {
            let text = rig_to_toml(&setup, name);
            let back = parse_rig(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
            assert_eq!(back, setup, "{text}");
        }
    }
}

#[test]
fn opencv_form_of_the_tripod_is_the_tripod() {
    let poses = config_text("tripod");
    let start = poses.find("[extrinsics]").unwrap();
    let end = poses.find("# The same rig in OpenCV form").unwrap();
    let opencv = format!(
        "{}[extrinsics]\nkind = \"opencv\"\n\
         R = [[0.9902680687415704, 0.0, 0.13917310096006544], [0.0, 1.0, 0.0], \
         [-0.13917310096006544, 0.0, 0.9902680687415704]]\n\
         T = [-0.2970804206224711, 0.0, 0.04175193028801963]\n\n{}",
        &poses[..start],
        &poses[end..]
    );
    let s = parse_rig(&opencv).unwrap_or_else(|e| panic!("{e}\n{opencv}"));
    let d = max_diff(&s, &builtin("tripod"));
    assert!(d < 1e-12, "{d:e}");
}

/// Parses `text` and returns the error message (the test fails if it parses).
fn error_of(text: &str) -> String {
    match parse_rig(text) {
        Ok(_) => panic!("expected an error for:\n{text}"),
        Err(e) => e.to_string(),
    }
}

fn replace_once(text: &str, from: &str, to: &str) -> String {
    assert_eq!(text.matches(from).count(), 1, "`{from}` must occur once");
    text.replacen(from, to, 1)
}

#[test]
fn bad_files_name_the_field() {
    let o = config_text("o");

    let e = error_of(&replace_once(&o, "fx = 597.0", "fx = -3"));
    assert!(
        e.contains("right.intrinsics.fx: must be > 0, got -3"),
        "{e}"
    );

    let e = error_of(&replace_once(
        &o,
        "R_c0 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
        "R_c0 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.01], [0.0, 0.0, 1.0]]",
    ));
    assert!(
        e.contains("extrinsics.left.R_c0: not an orthonormal matrix"),
        "{e}"
    );

    let e = error_of(&replace_once(
        &o,
        "zyz_deg = [0.0, 90.0, 0.0]",
        "R_vl = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]",
    ));
    assert!(e.contains("virtual_camera.R_vl: determinant"), "{e}");

    // unknown field: toml's own error, with the key and the line
    let e = error_of(&replace_once(&o, "cy = 236.0 }", "cy = 236.0, fz = 1.0 }"));
    assert!(
        e.contains("unknown field `fz`") && e.contains("line 20"),
        "{e}"
    );
    let e = error_of(&replace_once(&o, "roll_deg = 2.0", "rol_deg = 2.0"));
    assert!(e.contains("unknown field `rol_deg`"), "{e}");

    // missing field
    let e = error_of(&replace_once(&o, "fx = 597.0, ", ""));
    assert!(
        e.contains("missing field `fx`") && e.contains("line 20"),
        "{e}"
    );
    let e = error_of(&replace_once(
        &o,
        "image_size = [640, 480]\nintrinsics = { fx = 597.0",
        "intrinsics = { fx = 597.0",
    ));
    assert!(e.contains("missing field `image_size`"), "{e}");

    // vertical baseline: singular everywhere under the default R_vl (docs/method.md §2.4)
    let e = error_of(&replace_once(
        &replace_once(&o, "centre = [1.5, 0.0, 0.0]", "centre = [0.0, 0.8, -1.5]"),
        "look_at = [0.0, 0.0, 0.3]",
        "look_at = [0.0, 0.8, 0.3]",
    ));
    assert!(e.starts_with("extrinsics: degenerate rig"), "{e}");
    assert!(e.contains("baseline parallel to the virtual y axis"), "{e}");

    // non-finite values and empty images
    let e = error_of(&replace_once(
        &o,
        "t_0W = [0.6010407640085653",
        "t_0W = [nan",
    ));
    assert!(e.contains("world.t_0W: element 0 must be finite"), "{e}");
    let e = error_of(&replace_once(
        &o,
        "image_size = [640, 480]                                            # width",
        "image_size = [640, 0] # width",
    ));
    assert!(
        e.contains("left.image_size: width and height must be > 0"),
        "{e}"
    );
}

#[test]
fn load_errors_name_the_file() {
    let dir = std::env::temp_dir().join(format!("vcc-rig-files-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad_fx.toml");
    std::fs::write(
        &path,
        replace_once(&config_text("tripod"), "fx = 602.0", "fx = -3"),
    )
    .unwrap();
    let e = load_rig(&path).unwrap_err().to_string();
    assert!(e.starts_with(path.to_str().unwrap()), "{e}");
    assert!(e.contains("left.intrinsics.fx: must be > 0, got -3"), "{e}");
    let missing = dir.join("missing.toml");
    let e = resolve_rig(missing.to_str().unwrap())
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.toml"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
