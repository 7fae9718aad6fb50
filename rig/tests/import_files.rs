//! Calibration import from files as OpenCV writes them (`tests/data/`, written by OpenCV's own
//! `cv2.FileStorage`, see `tests/data/generate.py`): the YAML, XML and two-file forms of one
//! calibration give the same rig, a calibration in millimetres is refused with the fix named
//! and loads once the fix is applied, and malformed files name the file and the problem.

use std::path::{Path, PathBuf};

use vcc_core::camera::Camera;
use vcc_core::rigs::{RigSetup, default_virtual_rotation};
use vcc_core::so3::ry;
use vcc_core::{Mat3, Vec3};
use vcc_rig::file::{load_rig_document, parse_rig};
use vcc_rig::{Error, LengthUnit, RigDocument, resolve_rig_document};

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn resolve(spec: &str) -> vcc_rig::Result<RigDocument> {
    resolve_rig_document(spec)
}

fn path_str(p: &Path) -> &str {
    p.to_str().expect("test paths are UTF-8")
}

/// A fresh temporary directory for one test.
fn temp_dir(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vcc-rig-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Largest difference between two cameras over intrinsics, distortion, rotation and centre.
fn camera_diff(a: &Camera, b: &Camera) -> f64 {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let (ka, kb) = (&a.intrinsics, &b.intrinsics);
    let (da, db) = (&a.distortion, &b.distortion);
    [
        (ka.fx, kb.fx),
        (ka.fy, kb.fy),
        (ka.cx, kb.cx),
        (ka.cy, kb.cy),
        (ka.skew, kb.skew),
        (da.k1, db.k1),
        (da.k2, db.k2),
        (da.p1, db.p1),
        (da.p2, db.p2),
        (da.k3, db.k3),
    ]
    .iter()
    .map(|(x, y)| (x - y).abs())
    .fold(0.0, f64::max)
    .max((a.r_c0 - b.r_c0).abs().max())
    .max((a.centre - b.centre).abs().max())
}

/// Largest difference between two set-ups (both cameras, virtual rotation, task frame).
fn setup_diff(a: &RigSetup, b: &RigSetup) -> f64 {
    camera_diff(&a.rig.left, &b.rig.left)
        .max(camera_diff(&a.rig.right, &b.rig.right))
        .max((a.r_vl - b.r_vl).abs().max())
        .max((a.world.r - b.world.r).abs().max())
        .max((a.world.t - b.world.t).abs().max())
}

fn error_of(r: vcc_rig::Result<RigDocument>) -> Error {
    match r {
        Ok(d) => panic!("expected an error, got the rig {}", d.name),
        Err(e) => e,
    }
}

/// The calibration of tests/data/generate.py, computed here from its constants: frame 0 = the
/// left camera, so `R_r0 = R` and `c_r = -R^T T`.
#[test]
fn yaml_xml_and_the_two_file_pair_give_the_same_rig() {
    let yaml = resolve(path_str(&data("stereo.yml"))).unwrap();
    let xml = resolve(path_str(&data("stereo.xml"))).unwrap();
    assert_eq!(
        (yaml.name.as_str(), xml.name.as_str()),
        ("stereo", "stereo")
    );
    let d = setup_diff(&yaml.setup, &xml.setup);
    assert!(d <= 1e-9, "XML differs from YAML by {d:e}");

    // Independent of both parsers: the numbers generate.py wrote.
    let s = &yaml.setup;
    let (l, r) = (&s.rig.left, &s.rig.right);
    assert_eq!(
        (l.width, l.height, r.width, r.height),
        (1280, 720, 1280, 720)
    );
    assert_eq!((l.intrinsics.fx, l.intrinsics.cx), (914.0, 640.0));
    assert_eq!((r.intrinsics.fx, r.intrinsics.fy), (916.5, 915.75));
    assert_eq!((r.intrinsics.cx, r.intrinsics.cy), (637.25, 362.5));
    assert_eq!((l.distortion.k1, l.distortion.k3), (-0.05, -0.003));
    assert_eq!((r.distortion.p1, r.distortion.p2), (-0.0003, 0.0001));
    let rot = ry(2f64.to_radians());
    let t = Vec3::new(-0.12, 0.0005, 0.001);
    assert!((l.r_c0 - Mat3::identity()).abs().max() <= 1e-15);
    assert!(l.centre.norm() <= 1e-15);
    assert!((r.r_c0 - rot).abs().max() <= 1e-9, "{}", r.r_c0);
    assert!((r.centre - (-rot.transpose() * t)).abs().max() <= 1e-9);

    // The two files of stereo_calib.cpp, YAML + XML and YAML + YAML, through a rig file that
    // gives the image size (and a task frame of its own).
    let pair = load_rig_document(data("pair.toml")).unwrap();
    assert_eq!(pair.name, "pair");
    assert!(
        camera_diff(&pair.setup.rig.left, l).max(camera_diff(&pair.setup.rig.right, r)) <= 1e-9
    );
    assert!((pair.setup.r_vl - default_virtual_rotation()).abs().max() <= 1e-15);
    assert!((pair.setup.world.t - Vec3::new(0.06, 0.0, 1.0)).norm() <= 1e-15);

    // The pair given directly works when a file has the image size ...
    let dir = temp_dir("pair");
    let intrinsics = std::fs::read_to_string(data("intrinsics.yml")).unwrap();
    std::fs::write(
        dir.join("intrinsics.yml"),
        format!("{intrinsics}image_width: 1280\nimage_height: 720\n"),
    )
    .unwrap();
    for ext in ["yml", "xml"] {
        std::fs::copy(
            data(&format!("extrinsics.{ext}")),
            dir.join(format!("extrinsics.{ext}")),
        )
        .unwrap();
        let spec = format!(
            "opencv:{},{}",
            dir.join("intrinsics.yml").display(),
            dir.join(format!("extrinsics.{ext}")).display()
        );
        let doc = resolve(&spec).unwrap_or_else(|e| panic!("{spec}: {e}"));
        assert_eq!(doc.name, "intrinsics,extrinsics");
        let d = setup_diff(&doc.setup, s);
        assert!(d <= 1e-9, "{spec} differs from the YAML by {d:e}");
    }
    // ... and otherwise says where to give it.
    let spec = format!(
        "opencv:{},{}",
        path_str(&data("intrinsics.yml")),
        path_str(&data("extrinsics.xml"))
    );
    let e = error_of(resolve(&spec)).to_string();
    assert!(e.contains("image_width: missing"), "{e}");
    assert!(
        e.contains(
            "`calibration = { opencv = [\"intrinsics.yml\", \"extrinsics.xml\"], \
             image_size = [WIDTH, HEIGHT] }`"
        ),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The first two `...` spans after `with the two lines` in a message: the rig file it proposes.
fn proposed_rig_file(message: &str) -> String {
    let rest = &message[message
        .find("with the two lines")
        .unwrap_or_else(|| panic!("no rig file proposed: {message}"))..];
    let spans: Vec<&str> = rest.split('`').skip(1).step_by(2).take(2).collect();
    assert_eq!(spans.len(), 2, "{message}");
    format!("{}\n{}\n", spans[0], spans[1])
}

#[test]
fn a_calibration_in_millimetres_is_refused_with_the_fix_named() {
    let metres = resolve(path_str(&data("stereo.yml"))).unwrap().setup;

    // Given directly: refused, naming the file, the baseline and the rig file that fixes it.
    let mm = data("stereo_mm.yml");
    let e = error_of(resolve(path_str(&mm)));
    assert!(
        matches!(
            e.innermost(),
            Error::Units {
                suggested: Some(LengthUnit::Mm),
                ..
            }
        ),
        "{e:?}"
    );
    let m = e.to_string();
    assert!(
        m.starts_with(&format!("{}: T: baseline |T| = ", mm.display())),
        "{m}"
    );
    assert!(m.contains("looks like millimetres"), "{m}");
    assert!(m.contains("units = \"mm\""), "{m}");

    // The fix as the message words it, applied literally, loads the metre rig.
    let dir = temp_dir("mm");
    std::fs::copy(&mm, dir.join("stereo_mm.yml")).unwrap();
    let e = error_of(resolve(path_str(&dir.join("stereo_mm.yml")))).to_string();
    let proposed = proposed_rig_file(&e);
    assert_eq!(
        proposed,
        "name = \"stereo_mm\"\ncalibration = { file = \"stereo_mm.yml\", units = \"mm\" }\n"
    );
    std::fs::write(dir.join("stereo_mm.toml"), &proposed).unwrap();
    let fixed = resolve(path_str(&dir.join("stereo_mm.toml"))).unwrap();
    let d = setup_diff(&fixed.setup, &metres);
    assert!(
        d <= 1e-9,
        "the mm calibration differs from the metre one by {d:e}"
    );

    // The checked-in rig file with units = "mm" too; without the key it is refused again.
    let fixed = load_rig_document(data("stereo_mm.toml")).unwrap();
    let d = setup_diff(&fixed.setup, &metres);
    assert!(
        d <= 1e-9,
        "stereo_mm.toml differs from the metre rig by {d:e}"
    );
    let text = std::fs::read_to_string(data("stereo_mm.toml")).unwrap();
    let without = dir.join("without_units.toml");
    std::fs::write(&without, text.replace("units = \"mm\"\n", "")).unwrap();
    let e = error_of(resolve(path_str(&without))).to_string();
    assert!(e.starts_with(path_str(&without)), "{e}");
    assert!(e.contains("set units = \"mm\" in [calibration]"), "{e}");

    // A metre calibration declared in mm: 0.12 mm is no baseline either.
    std::fs::copy(data("stereo.yml"), dir.join("stereo.yml")).unwrap();
    std::fs::write(
        dir.join("declared_mm.toml"),
        "name = \"x\"\n[calibration]\nfile = \"stereo.yml\"\nunits = \"mm\"\n",
    )
    .unwrap();
    let e = error_of(resolve(path_str(&dir.join("declared_mm.toml")))).to_string();
    assert!(
        e.contains("looks like metres; set units = \"m\" in [calibration]"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_rig_file_with_extrinsics_in_millimetres_needs_units() {
    let config = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/parallel.toml");
    let text = std::fs::read_to_string(config).unwrap();
    let metres = parse_rig(&text).unwrap();
    let mm = text.replace("T = [-0.12, 0.0, 0.0]", "T = [-120.0, 0.0, 0.0]");
    assert_ne!(mm, text);
    let e = parse_rig(&mm).unwrap_err().to_string();
    assert!(e.starts_with("extrinsics.T: baseline |T| = 120 m"), "{e}");
    assert!(e.contains("set units = \"mm\" in [extrinsics]"), "{e}");
    let fixed = mm.replace("kind = \"opencv\"", "units = \"mm\"\nkind = \"opencv\"");
    let d = setup_diff(&parse_rig(&fixed).unwrap(), &metres);
    assert!(d <= 1e-9, "{d:e}");
}

#[test]
fn malformed_xml_names_the_file_and_the_problem() {
    let dir = temp_dir("xml");
    let good = std::fs::read_to_string(data("stereo.xml")).unwrap();
    let cases = [
        // an unclosed element: roxmltree's message with the position
        (
            "unclosed.xml",
            good.replacen("</R>", "", 1),
            "invalid XML: ",
        ),
        (
            "root.xml",
            good.replace("opencv_storage>", "storage>"),
            "invalid XML: the root element is <storage>, not <opencv_storage>",
        ),
        (
            "number.xml",
            good.replacen("914. 0. 640.", "914. zero 640.", 1),
            "cameraMatrix1.data[1]: must be a number, got `zero`",
        ),
        (
            "twice.xml",
            good.replacen("<rms>", "<R>1</R><rms>", 1),
            "invalid XML: <R> at ",
        ),
    ];
    for (name, text, expected) in cases {
        assert_ne!(text, good, "{name}: the edit did not apply");
        let path = dir.join(name);
        std::fs::write(&path, &text).unwrap();
        let e = error_of(resolve(path_str(&path))).to_string();
        assert!(
            e.starts_with(&format!("{}: {expected}", path.display())),
            "{name}: {e}"
        );
    }
    // roxmltree gives the line and column of an unclosed element
    let e = error_of(resolve(path_str(&dir.join("unclosed.xml")))).to_string();
    assert!(
        e.chars()
            .zip(e.chars().skip(1))
            .any(|(a, b)| a == ':' && b.is_ascii_digit()),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
