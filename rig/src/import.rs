//! Rig import from calibration files written by other tools: OpenCV `cv::FileStorage` files
//! (YAML or XML) and pairs of ROS `camera_info` files.
//!
//! # The forms
//!
//! A [`Calibration`] is named by one of these strings ([`Calibration::from_spec`], the `--rig`
//! option, `rig =` of a vcc-rt configuration; the whole list is [`crate::FORMS`]):
//!
//! * `stereo.yml`, `stereo.yaml` or `stereo.xml`: one OpenCV file with both cameras and the
//!   extrinsics, as saved after `stereoCalibrate` (format by the extension: `.xml` is XML);
//! * `opencv:intrinsics.yml,extrinsics.yml`: the two files OpenCV's `stereo_calib.cpp` sample
//!   writes, `M1 D1 M2 D2` in the first and `R T R1 R2 P1 P2 Q` in the second (`R1 ... Q` are
//!   not used). Either may be YAML or XML. Their keys are merged, so the order does not matter;
//!   a key in both must have the same value in both. The sample writes no image size, so this
//!   pair needs `image_size` (below) unless a file has one;
//! * `ros:left.yaml,right.yaml`: two ROS `camera_info` files (left camera first).
//!
//! A TOML rig file imports the same files with a `[calibration]` table ([`crate::file`]), which
//! is also where the length unit and a missing image size are declared. Paths are relative to
//! the rig file; `name` is required, `description`, `[virtual_camera]` and `[world]` are as in
//! any rig file, and `[left]`, `[right]` and `[extrinsics]` are not allowed (the calibration
//! gives them):
//!
//! ```toml
//! name = "bench"
//!
//! [calibration]
//! file = "stereo.yml"          # or opencv = ["intrinsics.yml", "extrinsics.yml"]
//!                              # or ros = ["left.yaml", "right.yaml"]
//! units = "mm"                 # the unit of T (ROS: of the baseline): "m" (default), "cm", "mm"
//! image_size = [1280, 720]     # width, height in px: for a calibration without an image size
//! ```
//!
//! # Units
//!
//! `T` (ROS: the baseline) is read in the declared unit, metres when the calibration is given
//! directly, and must give a plausible rig ([`crate::units`]: a baseline of 1 mm to 5 m).
//! OpenCV calibrations are in the unit of the chessboard square size, often millimetres; such a
//! file read as metres has a baseline of tens of metres and is refused, and the message names
//! the fix, `units = "mm"` in the `[calibration]` table (for a calibration given directly: the
//! two lines of a rig file that imports it with that unit). An `image_size` that the
//! calibration also gives must agree with it.
//!
//! # The rig
//!
//! Every form gives a [`RigSetup`] with frame 0 = the left camera frame (`R_l0 = I`,
//! `c_l = 0`), the default virtual rotation ([`default_virtual_rotation`]) and the identity task
//! frame (a rig file's `[virtual_camera]` and `[world]` replace them), validated like a rig file
//! (rotations orthonormal to [`ROTATION_TOLERANCE`](crate::file::ROTATION_TOLERANCE), positive
//! focal lengths and image sizes, a rig the VCC model accepts). Errors name the field (`M1.data`,
//! `right.projection_matrix`, ...) after the path of the file (`A,B` for a pair).
//!
//! # Parsing
//!
//! YAML and XML are parsed into one value tree (`yaml-rust2`'s `Yaml`: maps, sequences,
//! scalars), from which the rig is built by one function whatever the syntax.
//!
//! **YAML** uses `yaml-rust2` (a maintained YAML 1.2 parser). OpenCV's `FileStorage` output is
//! not quite YAML 1.2, so the text is pre-processed first: every `%YAML` directive line
//! (`%YAML:1.0` is not valid YAML, `%YAML 1.0` is an unsupported version) is dropped, and the
//! `!!opencv-matrix` tag is removed, which leaves a plain map with `rows`, `cols`, `dt`, `data`.
//! Numbers written by OpenCV such as `1.` or `-2.8263e-01` are accepted.
//!
//! **XML** uses `roxmltree`. The root element must be `<opencv_storage>`. An element with child
//! elements is a map (a sequence if the children are all `<_>`), an element with text is a
//! scalar, or a sequence if the text has several whitespace-separated tokens
//! (`<imageSize>1280 720</imageSize>`); the `<data>` of a `type_id="opencv-matrix"` element is
//! always a sequence, and a text in double quotes is one string.
//!
//! # OpenCV fields
//!
//! (`cv::FileStorage` after `stereoCalibrate`):
//! * camera matrices `M1` / `K1` / `cameraMatrix1` and `M2` / `K2` / `cameraMatrix2` (3x3,
//!   `[fx s cx; 0 fy cy; 0 0 1]`);
//! * distortion `D1` / `distCoeffs1` and `D2` / `distCoeffs2`: 4, 5, 8 or more coefficients in
//!   OpenCV order `k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4, tau_x, tau_y`; the first five
//!   are used and any non-zero later term is rejected (the project's model has five);
//! * `R` (3x3) and `T` (3x1 or 1x3) with `p_r = R p_l + T`, `T` in the declared unit;
//! * the image size from `image_width` and `image_height`, or `imageSize` (`[w, h]`, or a 2x1
//!   matrix as Python's `cv2.FileStorage` writes a tuple), else `image_size` of the
//!   `[calibration]` table ([`Options::image_size`]), else an error naming `image_width`. Both
//!   cameras get this size.
//!
//! # ROS `camera_info`
//!
//! One file per camera, as written by `camera_calibration`:
//! `image_width`, `image_height`, `camera_matrix`, `distortion_model` (must be `plumb_bob`),
//! `distortion_coefficients`, `rectification_matrix` and `projection_matrix` (3x4), each matrix a
//! map with `rows`, `cols`, `data`. The extrinsics follow from the rectification: `R_i` rotates
//! camera `i`'s raw frame into its rectified frame (`p_ri = R_i p_i`) and the rectified frames
//! differ by a translation along their common x axis. The projection matrices are
//! `P_i = K' [I | (-B_i, 0, 0)^T]` in the left rectified frame, i.e. `P_i[0][3] = -f' B_i` with
//! `B_l = 0` for the left camera, so a point at `p_rl` in the left rectified frame is at
//! `p_rr = p_rl + (-B, 0, 0)` in the right one, with `B = B_r - B_l` and
//! `B_i = -P_i[0][3] / P_i[0][0]` (in the declared unit). With `p_rl = R_l p_l` and
//! `p_rr = R_r p_r`:
//!
//! ```text
//! p_r = R_r^T R_l p_l + R_r^T (-B, 0, 0)^T,  so  R = R_r^T R_l,  T = R_r^T (-B, 0, 0)^T.
//! ```
//!
//! `B <= 0` (files swapped, or not a rectified stereo pair) and a vertical or depth offset
//! (`P[1][3]`, `P[2][3]` non-zero) are rejected naming `right.projection_matrix`.

use std::path::{Path, PathBuf};

use roxmltree::Node;
use vcc_core::camera::{Distortion, Intrinsics, StereoRig};
use vcc_core::pose::Pose;
use vcc_core::rigs::{RigSetup, default_virtual_rotation};
use vcc_core::{Mat3, Vec3};
use yaml_rust2::{Yaml, YamlLoader};

use crate::error::{Error, Result};
use crate::file::{RigDocument, VirtualCameraSource, check_model, check_rotation, toml_string};
use crate::units::{Declaration, Length, LengthUnit, check_lengths};

/// OpenCV's names of the distortion coefficients, in order.
const DISTORTION_NAMES: [&str; 14] = [
    "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y",
];

/// Key names accepted for each OpenCV field, the first one being the canonical name.
const M1: &[&str] = &["M1", "K1", "cameraMatrix1"];
const M2: &[&str] = &["M2", "K2", "cameraMatrix2"];
const D1: &[&str] = &["D1", "distCoeffs1"];
const D2: &[&str] = &["D2", "distCoeffs2"];

/// The syntax of a calibration file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// YAML, as OpenCV's `FileStorage` and ROS write it.
    Yaml,
    /// OpenCV `FileStorage` XML (`<opencv_storage>`).
    Xml,
}

impl Format {
    /// The format of a file by its extension: `.xml` (any case) is XML, anything else YAML.
    pub fn of_path(path: &Path) -> Format {
        match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("xml") => Format::Xml,
            _ => Format::Yaml,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Format::Yaml => "YAML",
            Format::Xml => "XML",
        }
    }
}

/// How to read a calibration: the unit of its translations and the image size if it has none.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Options {
    /// The unit of `T` (ROS: of the baseline); metres by default.
    pub units: LengthUnit,
    /// Image size (width, height, px) of both cameras for an OpenCV calibration that gives none;
    /// if the calibration gives one, the two must agree.
    pub image_size: Option<(u32, u32)>,
}

/// Drops `%YAML` directive lines and the `!!opencv-matrix` tag (see the module documentation).
fn preprocess(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        if line.trim_start().starts_with("%YAML") {
            continue;
        }
        out.push_str(&line.replace("!!opencv-matrix", ""));
        out.push('\n');
    }
    out
}

fn syntax(format: Format, message: impl Into<String>) -> Error {
    Error::Syntax {
        format: format.name(),
        message: message.into(),
    }
}

/// The first YAML document of `text`, which must be a mapping.
fn load_yaml(text: &str) -> Result<Yaml> {
    let docs = YamlLoader::load_from_str(&preprocess(text))
        .map_err(|e| syntax(Format::Yaml, e.to_string()))?;
    match docs.into_iter().next() {
        Some(doc @ Yaml::Hash(_)) => Ok(doc),
        Some(_) => Err(syntax(Format::Yaml, "the top level is not a mapping")),
        None => Err(syntax(Format::Yaml, "empty document")),
    }
}

/// A scalar token of an XML text: an integer, a real or a string.
fn xml_scalar(token: &str) -> Yaml {
    if let Ok(i) = token.parse::<i64>() {
        Yaml::Integer(i)
    } else if token.parse::<f64>().is_ok() {
        Yaml::Real(token.to_owned())
    } else {
        Yaml::String(token.to_owned())
    }
}

/// The value of an XML element without child elements (module documentation).
fn xml_text(text: &str, sequence: bool) -> Yaml {
    let t = text.trim();
    if !sequence && t.len() >= 2 && t.starts_with('"') && t.ends_with('"') {
        return Yaml::String(t[1..t.len() - 1].to_owned());
    }
    let tokens: Vec<&str> = t.split_whitespace().collect();
    match tokens.as_slice() {
        [one] if !sequence => xml_scalar(one),
        [] if !sequence => Yaml::Null,
        many => Yaml::Array(many.iter().map(|s| xml_scalar(s)).collect()),
    }
}

/// The value of an XML element (module documentation); `data` is set for the `<data>` of an
/// `opencv-matrix`.
fn xml_value(doc: &roxmltree::Document<'_>, node: Node<'_, '_>, data: bool) -> Result<Yaml> {
    let children: Vec<Node<'_, '_>> = node.children().filter(Node::is_element).collect();
    if children.is_empty() {
        let text: String = node.children().filter_map(|c| c.text()).collect();
        return Ok(xml_text(&text, data));
    }
    if children.iter().all(|c| c.tag_name().name() == "_") {
        return children
            .iter()
            .map(|c| xml_value(doc, *c, false))
            .collect::<Result<Vec<_>>>()
            .map(Yaml::Array);
    }
    let matrix = node.attribute("type_id") == Some("opencv-matrix");
    let mut map = yaml_rust2::yaml::Hash::new();
    for c in children {
        let name = c.tag_name().name();
        let at = doc.text_pos_at(c.range().start);
        if name == "_" {
            return Err(syntax(
                Format::Xml,
                format!(
                    "<_> at {at} inside <{}>, which has named elements too",
                    node.tag_name().name()
                ),
            ));
        }
        let value = xml_value(doc, c, matrix && name == "data")?;
        if map.insert(Yaml::String(name.to_owned()), value).is_some() {
            return Err(syntax(
                Format::Xml,
                format!(
                    "<{name}> at {at} appears twice in <{}>",
                    node.tag_name().name()
                ),
            ));
        }
    }
    Ok(Yaml::Hash(map))
}

/// An OpenCV `FileStorage` XML text as a value tree (module documentation).
fn load_xml(text: &str) -> Result<Yaml> {
    let doc = roxmltree::Document::parse(text).map_err(|e| syntax(Format::Xml, e.to_string()))?;
    let root = doc.root_element();
    if root.tag_name().name() != "opencv_storage" {
        return Err(syntax(
            Format::Xml,
            format!(
                "the root element is <{}>, not <opencv_storage> (an OpenCV FileStorage file)",
                root.tag_name().name()
            ),
        ));
    }
    match xml_value(&doc, root, false)? {
        map @ Yaml::Hash(_) => Ok(map),
        _ => Err(syntax(Format::Xml, "<opencv_storage> has no elements")),
    }
}

/// Parses a calibration text into the value tree.
fn parse(text: &str, format: Format) -> Result<Yaml> {
    match format {
        Format::Yaml => load_yaml(text),
        Format::Xml => load_xml(text),
    }
}

/// The keys of several files in one map; a key in two files must have the same value in both.
fn merge(parts: Vec<Yaml>) -> Result<Yaml> {
    let mut out = yaml_rust2::yaml::Hash::new();
    for part in parts {
        let Yaml::Hash(map) = part else {
            return Err(Error::invalid("", "the top level is not a mapping"));
        };
        for (k, v) in map {
            match out.get(&k) {
                Some(old) if *old != v => {
                    return Err(Error::invalid(
                        describe_key(&k),
                        "given in both files with different values",
                    ));
                }
                Some(_) => {}
                None => {
                    out.insert(k, v);
                }
            }
        }
    }
    Ok(Yaml::Hash(out))
}

fn describe_key(k: &Yaml) -> String {
    match k {
        Yaml::String(s) => s.clone(),
        other => describe(other),
    }
}

fn key(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_owned()
    } else {
        format!("{prefix}.{name}")
    }
}

/// Short description of a YAML value for error messages.
fn describe(v: &Yaml) -> String {
    match v {
        Yaml::Real(s) | Yaml::String(s) => format!("`{s}`"),
        Yaml::Integer(i) => i.to_string(),
        Yaml::Boolean(b) => b.to_string(),
        Yaml::Array(_) => "a sequence".to_owned(),
        Yaml::Hash(_) => "a mapping".to_owned(),
        Yaml::Alias(_) => "an alias".to_owned(),
        Yaml::Null => "null".to_owned(),
        Yaml::BadValue => "nothing".to_owned(),
    }
}

/// The first of `names` present in `doc`, as `(field, value)`; `None` if none is.
fn lookup<'a>(doc: &'a Yaml, prefix: &str, names: &[&str]) -> Option<(String, &'a Yaml)> {
    names.iter().find_map(|n| {
        let v = &doc[*n];
        (!v.is_badvalue()).then(|| (key(prefix, n), v))
    })
}

/// Like [`lookup`], with an error naming the field (and its accepted aliases) if it is missing.
fn required<'a>(doc: &'a Yaml, prefix: &str, names: &[&str]) -> Result<(String, &'a Yaml)> {
    lookup(doc, prefix, names).ok_or_else(|| {
        let message = if names.len() > 1 {
            format!("missing (also accepted: {})", names[1..].join(", "))
        } else {
            "missing".to_owned()
        };
        Error::invalid(key(prefix, names[0]), message)
    })
}

fn number(field: &str, v: &Yaml) -> Result<f64> {
    let x = match v {
        Yaml::Integer(i) => Some(*i as f64),
        Yaml::Real(s) | Yaml::String(s) => v.as_f64().or_else(|| s.trim().parse().ok()),
        _ => None,
    };
    match x {
        Some(x) if x.is_finite() => Ok(x),
        Some(x) => Err(Error::invalid(field, format!("must be finite, got {x}"))),
        None => Err(Error::invalid(
            field,
            format!("must be a number, got {}", describe(v)),
        )),
    }
}

/// A positive integer (an image size or a matrix dimension).
fn positive(field: &str, v: &Yaml) -> Result<u32> {
    match v {
        Yaml::Integer(i) if *i > 0 && *i <= i64::from(u32::MAX) => Ok(*i as u32),
        Yaml::BadValue => Err(Error::invalid(field, "missing")),
        _ => Err(Error::invalid(
            field,
            format!("must be a positive integer, got {}", describe(v)),
        )),
    }
}

/// A matrix map `{rows, cols, data}` (row-major data): `(rows, cols, data)`.
fn matrix(field: &str, v: &Yaml) -> Result<(usize, usize, Vec<f64>)> {
    if !matches!(v, Yaml::Hash(_)) {
        return Err(Error::invalid(
            field,
            format!(
                "must be a matrix (a mapping with rows, cols and data), got {}",
                describe(v)
            ),
        ));
    }
    let rows = positive(&key(field, "rows"), &v["rows"])? as usize;
    let cols = positive(&key(field, "cols"), &v["cols"])? as usize;
    let data_field = key(field, "data");
    let data = match &v["data"] {
        Yaml::Array(a) => a
            .iter()
            .enumerate()
            .map(|(i, x)| number(&format!("{data_field}[{i}]"), x))
            .collect::<Result<Vec<f64>>>()?,
        Yaml::BadValue => return Err(Error::invalid(data_field, "missing")),
        other => {
            return Err(Error::invalid(
                data_field,
                format!("must be a sequence of numbers, got {}", describe(other)),
            ));
        }
    };
    if data.len() != rows * cols {
        return Err(Error::invalid(
            data_field,
            format!(
                "has {} elements, but rows x cols = {rows} x {cols} needs {}",
                data.len(),
                rows * cols
            ),
        ));
    }
    Ok((rows, cols, data))
}

fn matrix_of_size(field: &str, v: &Yaml, rows: usize, cols: usize) -> Result<Vec<f64>> {
    let (r, c, data) = matrix(field, v)?;
    if (r, c) != (rows, cols) {
        return Err(Error::invalid(
            field,
            format!("must be {rows}x{cols}, got {r}x{c}"),
        ));
    }
    Ok(data)
}

fn mat3(field: &str, v: &Yaml) -> Result<Mat3> {
    Ok(Mat3::from_row_slice(&matrix_of_size(field, v, 3, 3)?))
}

fn rotation(field: &str, v: &Yaml) -> Result<Mat3> {
    let r = mat3(field, v)?;
    check_rotation(field, &r)?;
    Ok(r)
}

/// A 3-vector given as a 3x1 or 1x3 matrix.
fn vector3(field: &str, v: &Yaml) -> Result<Vec3> {
    let (r, c, data) = matrix(field, v)?;
    if (r, c) != (3, 1) && (r, c) != (1, 3) {
        return Err(Error::invalid(
            field,
            format!("must be 3x1 or 1x3, got {r}x{c}"),
        ));
    }
    Ok(Vec3::new(data[0], data[1], data[2]))
}

/// Intrinsics from a camera matrix `[fx s cx; 0 fy cy; 0 0 1]`.
fn intrinsics(field: &str, v: &Yaml) -> Result<Intrinsics> {
    let k = mat3(field, v)?;
    for (i, j, expected) in [(1, 0, 0.0), (2, 0, 0.0), (2, 1, 0.0), (2, 2, 1.0)] {
        let x: f64 = k[(i, j)];
        if (x - expected).abs() > 1e-9 {
            return Err(Error::invalid(
                field,
                format!("element [{i}][{j}] must be {expected}, got {x}"),
            ));
        }
    }
    for (name, x) in [("fx = [0][0]", k[(0, 0)]), ("fy = [1][1]", k[(1, 1)])] {
        if !(x > 0.0) {
            return Err(Error::invalid(
                field,
                format!("{name} must be > 0, got {x}"),
            ));
        }
    }
    Intrinsics::new(k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)], k[(0, 1)]).map_err(|cause| {
        Error::Rejected {
            field: field.to_owned(),
            message: "invalid camera matrix".to_owned(),
            cause,
        }
    })
}

/// Distortion from a row or column of 4, 5, 8 or more OpenCV coefficients.
fn distortion(field: &str, v: &Yaml) -> Result<Distortion> {
    let (r, c, d) = matrix(field, v)?;
    if r != 1 && c != 1 {
        return Err(Error::invalid(
            field,
            format!("must be a row or column vector, got {r}x{c}"),
        ));
    }
    let n = d.len();
    if !(n == 4 || n == 5 || n >= 8) {
        return Err(Error::invalid(
            field,
            format!(
                "has {n} coefficients; expected 4, 5, 8 or more in OpenCV order \
                 (k1, k2, p1, p2, k3, k4, k5, k6, ...)"
            ),
        ));
    }
    for (i, &x) in d.iter().enumerate().skip(5) {
        if x != 0.0 {
            let name = DISTORTION_NAMES
                .get(i)
                .copied()
                .unwrap_or("higher-order term");
            return Err(Error::invalid(
                format!("{field}.data[{i}]"),
                format!(
                    "{name} = {x} is non-zero: only k1, k2, p1, p2, k3 are supported \
                     (calibrate without the rational, thin-prism and tilt models)"
                ),
            ));
        }
    }
    Ok(Distortion {
        k1: d[0],
        k2: d[1],
        p1: d[2],
        p2: d[3],
        k3: d.get(4).copied().unwrap_or(0.0),
    })
}

/// The rig with frame 0 = the left camera frame from intrinsics, `R` and `T` (m).
fn stereo_from_opencv(
    left: (Intrinsics, Distortion),
    right: (Intrinsics, Distortion),
    r: &Mat3,
    t: &Vec3,
    size: (u32, u32),
) -> Result<StereoRig> {
    StereoRig::from_opencv(
        left.0,
        left.1,
        right.0,
        right.1,
        r,
        t,
        size,
        &Mat3::identity(),
        &Vec3::zeros(),
    )
    .map_err(|cause| Error::Rejected {
        field: "T".to_owned(),
        message: format!(
            "invalid rig (baseline |T| = {:.3} mm, at least 1 mm needed)",
            t.norm() * 1e3
        ),
        cause,
    })
}

/// The set-up of an imported rig with the default virtual rotation and task frame, checked.
fn setup_with_defaults(rig: StereoRig) -> Result<RigSetup> {
    let setup = RigSetup {
        rig,
        r_vl: default_virtual_rotation(),
        world: Pose::IDENTITY,
    };
    check_model(&setup)?;
    Ok(setup)
}

/// The image size given by an OpenCV file, if any: `image_width`/`image_height` or `imageSize`.
fn file_image_size(doc: &Yaml) -> Result<Option<(u32, u32)>> {
    let w = &doc["image_width"];
    let h = &doc["image_height"];
    if !w.is_badvalue() || !h.is_badvalue() {
        return Ok(Some((
            positive("image_width", w)?,
            positive("image_height", h)?,
        )));
    }
    match &doc["imageSize"] {
        Yaml::Array(a) if a.len() == 2 => Ok(Some((
            positive("imageSize[0]", &a[0])?,
            positive("imageSize[1]", &a[1])?,
        ))),
        // Python's cv2.FileStorage writes a tuple as a 2x1 matrix of doubles.
        m @ Yaml::Hash(_) => {
            let (_, _, data) = matrix("imageSize", m)?;
            let px = |i: usize, x: f64| -> Result<u32> {
                if x.fract() == 0.0 && x > 0.0 && x <= f64::from(u32::MAX) {
                    Ok(x as u32)
                } else {
                    Err(Error::invalid(
                        format!("imageSize.data[{i}]"),
                        format!("must be a positive integer, got {x}"),
                    ))
                }
            };
            match data.as_slice() {
                [w, h] => Ok(Some((px(0, *w)?, px(1, *h)?))),
                _ => Err(Error::invalid(
                    "imageSize",
                    format!("must have 2 elements (width, height), got {}", data.len()),
                )),
            }
        }
        Yaml::BadValue => Ok(None),
        other => Err(Error::invalid(
            "imageSize",
            format!("must be [width, height], got {}", describe(other)),
        )),
    }
}

/// The image size of an OpenCV calibration: the file's, else `given`; both must agree.
fn image_size(
    doc: &Yaml,
    given: Option<(u32, u32)>,
    declaration: &Declaration,
) -> Result<(u32, u32)> {
    if let Some((w, h)) = given
        && (w == 0 || h == 0)
    {
        return Err(Error::invalid(
            "image_size",
            format!("width and height must be > 0, got [{w}, {h}]"),
        ));
    }
    match (file_image_size(doc)?, given) {
        (Some(f), Some(g)) if f != g => Err(Error::invalid(
            "image_size",
            format!(
                "[{}, {}] differs from the calibration's own image size {}x{}",
                g.0, g.1, f.0, f.1
            ),
        )),
        (Some(f), _) => Ok(f),
        (None, Some(g)) => Ok(g),
        (None, None) => Err(Error::invalid(
            "image_width",
            format!(
                "missing: the calibration gives no image size (image_width and image_height, \
                 or imageSize; the intrinsics.yml of OpenCV's stereo_calib.cpp has none); {}",
                declaration.fix("image_size", "[WIDTH, HEIGHT]")
            ),
        )),
    }
}

/// The rig of an OpenCV calibration's value tree (one file, or the keys of a pair merged).
fn opencv_rig(doc: &Yaml, options: &Options, declaration: &Declaration) -> Result<StereoRig> {
    let camera = |m: &[&str], d: &[&str]| -> Result<(Intrinsics, Distortion)> {
        let (mf, mv) = required(doc, "", m)?;
        let (df, dv) = required(doc, "", d)?;
        Ok((intrinsics(&mf, mv)?, distortion(&df, dv)?))
    };
    let left = camera(M1, D1)?;
    let right = camera(M2, D2)?;
    let (rf, rv) = required(doc, "", &["R"])?;
    let r = rotation(&rf, rv)?;
    let (tf, tv) = required(doc, "", &["T"])?;
    let t = vector3(&tf, tv)?;
    check_lengths(
        &[Length::baseline(&tf, "baseline |T|", t.norm())],
        options.units,
        declaration,
    )?;
    let size = image_size(doc, options.image_size, declaration)?;
    stereo_from_opencv(left, right, &r, &(t * options.units.metres()), size)
}

/// A rig from the texts of OpenCV calibration files: one `stereoCalibrate` file or the
/// `intrinsics` + `extrinsics` pair of `stereo_calib.cpp` (their keys merged), each YAML or XML,
/// read with `options` (see the module documentation). Errors name the field; the fix named
/// by a units error is the `units` of `options`.
pub fn from_opencv(texts: &[(&str, Format)], options: &Options) -> Result<RigSetup> {
    let trees = texts
        .iter()
        .map(|(text, format)| parse(text, *format))
        .collect::<Result<Vec<_>>>()?;
    let doc = merge(trees)?;
    setup_with_defaults(opencv_rig(&doc, options, &Declaration::Options)?)
}

/// A rig from an OpenCV stereo-calibration YAML with `T` in metres (see the module
/// documentation); `image_size` (width, height in px) is used when the file has none.
pub fn from_opencv_yaml(text: &str, image_size: Option<(u32, u32)>) -> Result<RigSetup> {
    let options = Options {
        units: LengthUnit::M,
        image_size,
    };
    from_opencv(&[(text, Format::Yaml)], &options)
}

/// [`from_opencv_yaml`] for OpenCV `FileStorage` XML (`<opencv_storage>`, the same keys).
pub fn from_opencv_xml(text: &str, image_size: Option<(u32, u32)>) -> Result<RigSetup> {
    let options = Options {
        units: LengthUnit::M,
        image_size,
    };
    from_opencv(&[(text, Format::Xml)], &options)
}

/// One camera of a ROS pair.
struct RosCamera {
    intrinsics: Intrinsics,
    distortion: Distortion,
    width: u32,
    height: u32,
    /// `R_i`: raw to rectified.
    rect: Mat3,
    /// `P_i`, row-major 3x4.
    p: Vec<f64>,
}

fn ros_camera(doc: &Yaml, side: &str) -> Result<RosCamera> {
    let width = positive(&key(side, "image_width"), &doc["image_width"])?;
    let height = positive(&key(side, "image_height"), &doc["image_height"])?;
    let (kf, kv) = required(doc, side, &["camera_matrix"])?;
    let intrinsics = intrinsics(&kf, kv)?;
    let (mf, mv) = required(doc, side, &["distortion_model"])?;
    match mv {
        Yaml::String(s) if s == "plumb_bob" => {}
        other => {
            return Err(Error::invalid(
                mf,
                format!(
                    "must be plumb_bob (the five-coefficient model), got {}",
                    describe(other)
                ),
            ));
        }
    }
    let (df, dv) = required(doc, side, &["distortion_coefficients"])?;
    let distortion = distortion(&df, dv)?;
    let (rf, rv) = required(doc, side, &["rectification_matrix"])?;
    let rect = rotation(&rf, rv)?;
    let (pf, pv) = required(doc, side, &["projection_matrix"])?;
    let p = matrix_of_size(&pf, pv, 3, 4)?;
    if !(p[0] > 0.0) {
        return Err(Error::invalid(
            pf,
            format!("f' = P[0][0] must be > 0, got {}", p[0]),
        ));
    }
    for (name, x) in [("P[1][3]", p[7]), ("P[2][3]", p[11])] {
        if x != 0.0 {
            return Err(Error::invalid(
                pf,
                format!(
                    "{name} = {x} is non-zero: only a horizontally rectified pair \
                     (offset along x) is supported"
                ),
            ));
        }
    }
    Ok(RosCamera {
        intrinsics,
        distortion,
        width,
        height,
        rect,
        p,
    })
}

/// The rig of a rectified pair (module documentation: `R = R_r^T R_l`, `T = R_r^T (-B, 0, 0)`),
/// `B` in `units`.
fn ros_rig(
    l: &RosCamera,
    r: &RosCamera,
    units: LengthUnit,
    declaration: &Declaration,
) -> Result<StereoRig> {
    let b_l = -l.p[3] / l.p[0];
    let b_r = -r.p[3] / r.p[0];
    let b = b_r - b_l;
    let u = units.symbol();
    if !(b > 0.0) {
        return Err(Error::invalid(
            "right.projection_matrix",
            format!(
                "P[0][3] = {} gives the baseline B = -P[0][3] / P[0][0] = {b} {u} (relative to \
                 the left camera's {b_l} {u}); it must be > 0 (are left and right swapped?)",
                r.p[3]
            ),
        ));
    }
    check_lengths(
        &[Length::baseline(
            "right.projection_matrix",
            "baseline B = -P[0][3] / P[0][0]",
            b,
        )],
        units,
        declaration,
    )?;
    let rot = r.rect.transpose() * l.rect;
    let t = r.rect.transpose() * Vec3::new(-b * units.metres(), 0.0, 0.0);
    let mut rig = stereo_from_opencv(
        (l.intrinsics, l.distortion),
        (r.intrinsics, r.distortion),
        &rot,
        &t,
        (l.width, l.height),
    )?;
    rig.right.width = r.width;
    rig.right.height = r.height;
    Ok(rig)
}

/// A rig from the texts of two ROS `camera_info` YAML files (left, right), the baseline in
/// metres; see the module documentation for the derivation of the extrinsics. Fields are named
/// `left.…`, `right.…`.
pub fn from_ros_camera_info(left: &str, right: &str) -> Result<RigSetup> {
    let side = |text: &str, side: &str| {
        load_yaml(text)
            .map_err(|e| Error::invalid(side, e.to_string()))
            .and_then(|doc| ros_camera(&doc, side))
    };
    let l = side(left, "left")?;
    let r = side(right, "right")?;
    setup_with_defaults(ros_rig(&l, &r, LengthUnit::M, &Declaration::Options)?)
}

/// The files of a calibration.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// OpenCV `FileStorage` files, YAML or XML by extension ([`Format::of_path`]), their keys
    /// merged: one `stereoCalibrate` file, or the `intrinsics` + `extrinsics` pair.
    OpenCv(Vec<PathBuf>),
    /// Two ROS `camera_info` files.
    Ros {
        /// The left camera's file.
        left: PathBuf,
        /// The right camera's file.
        right: PathBuf,
    },
}

/// A calibration to import: its files and how to read them (module documentation).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Calibration {
    /// The files.
    pub source: Source,
    /// The unit and the image size.
    pub options: Options,
}

/// Whether `path` ends in `.yaml`, `.yml` or `.xml` (any case): an OpenCV calibration file.
pub fn is_calibration_path(path: &Path) -> bool {
    path.extension().and_then(|e| e.to_str()).is_some_and(|e| {
        ["yaml", "yml", "xml"]
            .iter()
            .any(|x| e.eq_ignore_ascii_case(x))
    })
}

/// The two paths of the `A,B` part of a `prefix:A,B` rig value.
fn split_pair(prefix: &str, pair: &str, expected: &str) -> Result<(PathBuf, PathBuf)> {
    match pair.split_once(',') {
        Some((l, r)) if !l.trim().is_empty() && !r.trim().is_empty() && !r.contains(',') => {
            Ok((PathBuf::from(l.trim()), PathBuf::from(r.trim())))
        }
        _ => Err(Error::invalid(
            "rig",
            format!("expected {prefix}:{expected}, got `{prefix}:{pair}`"),
        )),
    }
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|cause| Error::Io {
        path: path.to_owned(),
        cause,
    })
}

fn in_file(path: &Path) -> impl FnOnce(Error) -> Error + '_ {
    move |e| Error::InFile {
        path: path.to_owned(),
        inner: Box::new(e),
    }
}

fn stem(path: &Path) -> String {
    path.file_stem().map_or_else(
        || path.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    )
}

impl Calibration {
    /// The calibration named by a rig value, or `None` if `spec` is none of the import forms:
    /// a path ending in `.yml`, `.yaml` or `.xml` (one OpenCV file),
    /// `opencv:INTRINSICS,EXTRINSICS` or `ros:LEFT,RIGHT`. Read in metres, without a given
    /// image size (a rig file's `[calibration]` table declares those).
    pub fn from_spec(spec: &str) -> Option<Result<Calibration>> {
        let source = if let Some(pair) = spec.strip_prefix("ros:") {
            split_pair("ros", pair, "LEFT.yaml,RIGHT.yaml (two camera_info files)")
                .map(|(left, right)| Source::Ros { left, right })
        } else if let Some(pair) = spec.strip_prefix("opencv:") {
            split_pair(
                "opencv",
                pair,
                "INTRINSICS,EXTRINSICS (the two files of OpenCV's stereo_calib.cpp)",
            )
            .map(|(a, b)| Source::OpenCv(vec![a, b]))
        } else if is_calibration_path(Path::new(spec)) {
            Ok(Source::OpenCv(vec![PathBuf::from(spec)]))
        } else {
            return None;
        };
        Some(source.map(|source| Calibration {
            source,
            options: Options::default(),
        }))
    }

    /// The files, in order.
    pub fn paths(&self) -> Vec<&Path> {
        match &self.source {
            Source::OpenCv(v) => v.iter().map(PathBuf::as_path).collect(),
            Source::Ros { left, right } => vec![left.as_path(), right.as_path()],
        }
    }

    /// The same calibration with relative paths taken relative to `dir`.
    pub fn relative_to(&self, dir: &Path) -> Calibration {
        let join = |p: &PathBuf| {
            if p.is_absolute() {
                p.clone()
            } else {
                dir.join(p)
            }
        };
        let source = match &self.source {
            Source::OpenCv(v) => Source::OpenCv(v.iter().map(join).collect()),
            Source::Ros { left, right } => Source::Ros {
                left: join(left),
                right: join(right),
            },
        };
        Calibration {
            source,
            options: self.options,
        }
    }

    /// The file stems joined by `,` (`stereo`, `intrinsics,extrinsics`, `left,right`).
    pub fn name(&self) -> String {
        self.paths()
            .iter()
            .map(|p| stem(p))
            .collect::<Vec<_>>()
            .join(",")
    }

    /// The paths joined by `,`: the "file" of an error of the whole calibration.
    fn joined(&self) -> PathBuf {
        PathBuf::from(
            self.paths()
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(","),
        )
    }

    /// What the calibration is, for a rig's description.
    pub fn describe(&self) -> String {
        let files = self
            .paths()
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(" and ");
        let units = match self.options.units {
            LengthUnit::M => String::new(),
            u => format!(" (in {})", u.symbol()),
        };
        match &self.source {
            Source::OpenCv(v) if v.len() == 1 => {
                format!("the OpenCV stereo calibration {files}{units}")
            }
            Source::OpenCv(_) => format!("the OpenCV calibration files {files}{units}"),
            Source::Ros { .. } => format!("the ROS camera_info files {files}{units}"),
        }
    }

    /// The fix for a calibration given directly: a rig file that imports it (module
    /// documentation of [`crate::units`]).
    fn direct_declaration(&self) -> Declaration {
        let paths = self.paths();
        let parent = paths.first().and_then(|p| p.parent());
        let together = paths.iter().all(|p| p.parent() == parent);
        let (names, dir): (Vec<String>, Option<String>) = if together {
            let dir = match parent {
                Some(d) if !d.as_os_str().is_empty() && d != Path::new(".") => {
                    d.display().to_string()
                }
                _ => "the current directory".to_owned(),
            };
            (
                paths
                    .iter()
                    .map(|p| {
                        p.file_name()
                            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
                    })
                    .collect(),
                Some(dir),
            )
        } else {
            (
                paths
                    .iter()
                    .map(|p| {
                        std::path::absolute(p)
                            .unwrap_or_else(|_| p.to_path_buf())
                            .display()
                            .to_string()
                    })
                    .collect(),
                None,
            )
        };
        let quoted: Vec<String> = names.iter().map(|n| toml_string(n)).collect();
        let entries = match &self.source {
            Source::OpenCv(v) if v.len() == 1 => format!("file = {}", quoted[0]),
            Source::OpenCv(_) => format!("opencv = [{}]", quoted.join(", ")),
            Source::Ros { .. } => format!("ros = [{}]", quoted.join(", ")),
        };
        Declaration::Direct {
            stem: paths.first().map_or_else(|| "rig".to_owned(), |p| stem(p)),
            entries,
            dir,
        }
    }

    /// The stereo rig of the calibration (no virtual rotation or task frame yet), its errors
    /// naming `declaration` as the place of `units` and `image_size`. Errors start with the
    /// path of the file concerned (`A,B` for an error of the pair).
    pub(crate) fn rig(&self, declaration: &Declaration) -> Result<StereoRig> {
        match &self.source {
            Source::OpenCv(paths) => {
                if paths.is_empty() {
                    return Err(Error::invalid("calibration", "no file given"));
                }
                let mut trees = Vec::with_capacity(paths.len());
                for p in paths {
                    trees.push(parse(&read(p)?, Format::of_path(p)).map_err(in_file(p))?);
                }
                let all = self.joined();
                let doc = merge(trees).map_err(in_file(&all))?;
                opencv_rig(&doc, &self.options, declaration).map_err(in_file(&all))
            }
            Source::Ros { left, right } => {
                if let Some((w, h)) = self.options.image_size {
                    return Err(Error::invalid(
                        "image_size",
                        format!(
                            "[{w}, {h}] is not allowed with ROS camera_info files (they give \
                             the image sizes)"
                        ),
                    ));
                }
                let camera = |p: &Path, side: &str| -> Result<RosCamera> {
                    let doc = parse(&read(p)?, Format::of_path(p)).map_err(in_file(p))?;
                    ros_camera(&doc, side).map_err(in_file(p))
                };
                let l = camera(left, "left")?;
                let r = camera(right, "right")?;
                ros_rig(&l, &r, self.options.units, declaration).map_err(in_file(&self.joined()))
            }
        }
    }

    /// Reads the calibration as a rig given directly (`--rig stereo.yml`): the default virtual
    /// rotation and task frame, the name [`Calibration::name`]. Errors start with the path of the
    /// file concerned; a units or image-size error names the rig file that would fix it.
    pub fn load(&self) -> Result<RigDocument> {
        let rig = self.rig(&self.direct_declaration())?;
        let setup = setup_with_defaults(rig).map_err(in_file(&self.joined()))?;
        Ok(RigDocument {
            name: self.name(),
            description: format!("imported from {}", self.describe()),
            setup,
            workspace: None,
            virtual_camera: VirtualCameraSource::Default,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::file::resolve_rig_document;
    use vcc_core::camera::Camera;
    use vcc_core::rigs::rig_tripod;
    use vcc_core::so3::rotation_from_zyz;

    fn list(v: &[f64]) -> String {
        v.iter()
            .map(|x| format!("{x:?}"))
            .collect::<Vec<_>>()
            .join(", ")
    }

    fn cv_matrix(name: &str, rows: usize, cols: usize, data: &[f64]) -> String {
        format!(
            "{name}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: [ {} ]\n",
            list(data)
        )
    }

    fn k_data(c: &Camera) -> Vec<f64> {
        let k = &c.intrinsics;
        vec![k.fx, k.skew, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0]
    }

    fn d_data(c: &Camera) -> Vec<f64> {
        let d = &c.distortion;
        vec![d.k1, d.k2, d.p1, d.p2, d.k3]
    }

    fn row_major(m: &Mat3) -> Vec<f64> {
        (0..9).map(|i| m[(i / 3, i % 3)]).collect()
    }

    /// The tripod rig (frame 0 = its left camera frame) as OpenCV writes it.
    fn tripod_yaml() -> (StereoRig, String) {
        let rig = rig_tripod().unwrap().rig;
        let (r, t) = rig.to_opencv();
        let mut s = String::from("%YAML:1.0\n---\n");
        s += &format!(
            "image_width: {}\nimage_height: {}\n",
            rig.left.width, rig.left.height
        );
        s += &cv_matrix("M1", 3, 3, &k_data(&rig.left));
        s += &cv_matrix("D1", 1, 5, &d_data(&rig.left));
        s += &cv_matrix("M2", 3, 3, &k_data(&rig.right));
        s += &cv_matrix("D2", 1, 5, &d_data(&rig.right));
        s += &cv_matrix("R", 3, 3, &row_major(&r));
        s += &cv_matrix("T", 3, 1, &[t.x, t.y, t.z]);
        (rig, s)
    }

    fn assert_camera_close(a: &Camera, b: &Camera) {
        let (ka, kb) = (&a.intrinsics, &b.intrinsics);
        for (x, y) in [
            (ka.fx, kb.fx),
            (ka.fy, kb.fy),
            (ka.cx, kb.cx),
            (ka.cy, kb.cy),
            (ka.skew, kb.skew),
        ] {
            assert!((x - y).abs() < 1e-9, "{x} vs {y}");
        }
        assert_eq!(a.distortion, b.distortion);
        assert!((a.r_c0 - b.r_c0).abs().max() < 1e-9);
        assert!((a.centre - b.centre).abs().max() < 1e-9);
        assert_eq!((a.width, a.height), (b.width, b.height));
    }

    fn err<T: std::fmt::Debug>(r: Result<T>) -> String {
        r.expect_err("expected an error").to_string()
    }

    #[test]
    fn opencv_yaml_of_the_tripod_parses_back() {
        let (rig, text) = tripod_yaml();
        let s = from_opencv_yaml(&text, None).unwrap();
        assert_camera_close(&s.rig.left, &rig.left);
        assert_camera_close(&s.rig.right, &rig.right);
        assert_eq!(s.r_vl, default_virtual_rotation());
        assert_eq!(s.world, Pose::IDENTITY);
        // A given size must agree with the file's.
        let s2 = from_opencv_yaml(&text, Some((rig.left.width, rig.left.height))).unwrap();
        assert_eq!(s2, s);
        let e = err(from_opencv_yaml(&text, Some((10, 10))));
        assert!(e.starts_with("image_size: [10, 10] differs"), "{e}");
        // T in mm: refused in metres, read with units = mm.
        let (_, t) = rig.to_opencv();
        let t_mm = t * 1e3;
        let old = cv_matrix("T", 3, 1, &[t.x, t.y, t.z]);
        let mm = text.replace(&old, &cv_matrix("T", 3, 1, &[t_mm.x, t_mm.y, t_mm.z]));
        assert_ne!(mm, text);
        let e = err(from_opencv_yaml(&mm, None));
        assert!(e.starts_with("T: baseline |T| = 300"), "{e}");
        assert!(
            e.contains("set units = \"mm\" in the import options"),
            "{e}"
        );
        let options = Options {
            units: LengthUnit::Mm,
            image_size: None,
        };
        let s3 = from_opencv(&[(&mm, Format::Yaml)], &options).unwrap();
        assert_camera_close(&s3.rig.right, &rig.right);
    }

    /// The tripod as OpenCV's FileStorage writes it in XML (as cv2.FileStorage 5.1 does:
    /// `type_id`, data over several lines, `1.`-style numbers, imageSize as a sequence).
    fn tripod_xml() -> String {
        let rig = rig_tripod().unwrap().rig;
        let (r, t) = rig.to_opencv();
        let m = |name: &str, rows: usize, cols: usize, data: &[f64]| {
            let body: Vec<String> = data.iter().map(|x| format!("{x:e}")).collect();
            format!(
                "<{name} type_id=\"opencv-matrix\">\n  <rows>{rows}</rows>\n  <cols>{cols}</cols>\n  \
                 <dt>d</dt>\n  <data>\n    {}\n    {}</data></{name}>\n",
                body[..data.len() / 2].join(" "),
                body[data.len() / 2..].join(" ")
            )
        };
        let mut s = String::from("<?xml version=\"1.0\"?>\n<opencv_storage>\n");
        s += &format!(
            "<imageSize>\n  {} {}</imageSize>\n",
            rig.left.width, rig.left.height
        );
        s += "<calibration_time>\"Mon Jan  1 10:00:00 2026\"</calibration_time>\n";
        s += &m("cameraMatrix1", 3, 3, &k_data(&rig.left));
        s += &m("distCoeffs1", 1, 5, &d_data(&rig.left));
        s += &m("cameraMatrix2", 3, 3, &k_data(&rig.right));
        s += &m("distCoeffs2", 1, 5, &d_data(&rig.right));
        s += &m("R", 3, 3, &row_major(&r));
        s += &m("T", 3, 1, &[t.x, t.y, t.z]);
        s += "<!-- a comment -->\n<rms>2.3e-01</rms>\n</opencv_storage>\n";
        s
    }

    #[test]
    fn opencv_xml_of_the_tripod_is_the_yaml_rig() {
        let (rig, yaml) = tripod_yaml();
        let xml = tripod_xml();
        let a = from_opencv_xml(&xml, None).unwrap_or_else(|e| panic!("{e}\n{xml}"));
        let b = from_opencv_yaml(&yaml, None).unwrap();
        assert_camera_close(&a.rig.left, &b.rig.left);
        assert_camera_close(&a.rig.right, &b.rig.right);
        assert_camera_close(&a.rig.right, &rig.right);
        assert_eq!(a.r_vl, b.r_vl);
    }

    #[test]
    fn xml_values_become_the_yaml_tree() {
        let doc = load_xml(
            "<opencv_storage><a>3</a><b>1. -2.5e-01</b><c>\"x y\"</c><d>plumb_bob</d>\
             <e><_>1</_><_>2</_></e><f type_id=\"opencv-matrix\"><rows>1</rows><cols>1</cols>\
             <dt>d</dt><data>7.</data></f><g></g></opencv_storage>",
        )
        .unwrap();
        assert_eq!(doc["a"], Yaml::Integer(3));
        assert_eq!(
            doc["b"],
            Yaml::Array(vec![Yaml::Real("1.".into()), Yaml::Real("-2.5e-01".into())])
        );
        assert_eq!(doc["c"], Yaml::String("x y".into()));
        assert_eq!(doc["d"], Yaml::String("plumb_bob".into()));
        assert_eq!(
            doc["e"],
            Yaml::Array(vec![Yaml::Integer(1), Yaml::Integer(2)])
        );
        // the data of a 1x1 matrix is still a sequence
        assert_eq!(matrix("f", &doc["f"]).unwrap(), (1, 1, vec![7.0]));
        assert_eq!(doc["g"], Yaml::Null);
        let e = load_xml("<opencv_storage><a><_>1</_><b>2</b></a></opencv_storage>")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("invalid XML: <_> at 1:"), "{e}");
        let e = load_xml("<opencv_storage><a>1</a>")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("invalid XML: "), "{e}");
    }

    #[test]
    fn python_image_size_matrix_and_pair_conflicts() {
        let (_, yaml) = tripod_yaml();
        let sized = yaml.replace(
            "image_width: 640\nimage_height: 480\n",
            "imageSize: !!opencv-matrix\n   rows: 2\n   cols: 1\n   dt: d\n   data: [ 640., 480. ]\n",
        );
        assert_ne!(sized, yaml);
        let s = from_opencv_yaml(&sized, None).unwrap();
        assert_eq!((s.rig.right.width, s.rig.right.height), (640, 480));
        let bad = sized.replace("[ 640., 480. ]", "[ 640.5, 480. ]");
        let e = err(from_opencv_yaml(&bad, None));
        assert!(
            e.starts_with("imageSize.data[0]: must be a positive integer"),
            "{e}"
        );
        // two files with the same key and different values
        let t2 = yaml.replace("image_width: 640", "image_width: 641");
        let e = err(from_opencv(
            &[(&yaml, Format::Yaml), (&t2, Format::Yaml)],
            &Options::default(),
        ));
        assert!(
            e.starts_with("image_width: given in both files with different values"),
            "{e}"
        );
        // the file split in two (as stereo_calib.cpp writes it) in either order is the same
        // rig; a key in both with the same value is fine
        let at = yaml.find("R: ").unwrap();
        let (intrinsics, extrinsics) = (&yaml[..at], format!("%YAML:1.0\n{}", &yaml[at..]));
        let one = from_opencv_yaml(&yaml, None).unwrap();
        for pair in [
            [(intrinsics, Format::Yaml), (&extrinsics, Format::Yaml)],
            [(&extrinsics, Format::Yaml), (intrinsics, Format::Yaml)],
            [(&yaml, Format::Yaml), (&extrinsics, Format::Yaml)],
        ] {
            assert_eq!(from_opencv(&pair, &Options::default()).unwrap(), one);
        }
        let e = err(from_opencv(
            &[(intrinsics, Format::Yaml)],
            &Options::default(),
        ));
        assert!(e.starts_with("R: missing"), "{e}");
    }

    /// As written by OpenCV: `%YAML 1.0`, `1.`-style numbers, data over several lines, the
    /// `K1`/`distCoeffs1` names, eight coefficients, `imageSize` absent.
    const OPENCV_SAMPLE: &str = "%YAML 1.0\n---\n\
K1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 6.02e+02, 0., 3.22e+02, 0.,\n       5.98e+02, 2.41e+02, 0., 0., 1. ]\n\
distCoeffs1: !!opencv-matrix\n   rows: 1\n   cols: 8\n   dt: d\n   data: [ -1.0e-01, 1.e-02, 0., 0., 0., 0., 0., 0. ]\n\
cameraMatrix2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 600., 0., 320., 0., 600., 240., 0., 0., 1. ]\n\
D2: !!opencv-matrix\n   rows: 4\n   cols: 1\n   dt: d\n   data: [ 0., 0., 1.e-03, 0. ]\n\
R: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1., 0., 0., 0., 1., 0., 0., 0., 1. ]\n\
T: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -3.0e-01, 0., 0. ]\n";

    #[test]
    fn opencv_sample_with_aliases_and_size_argument() {
        let s = from_opencv_yaml(OPENCV_SAMPLE, Some((640, 480))).unwrap();
        let l = &s.rig.left;
        assert_eq!((l.intrinsics.fx, l.intrinsics.cy), (602.0, 241.0));
        assert_eq!(l.distortion.k1, -0.1);
        assert_eq!(l.distortion.k2, 0.01);
        assert_eq!(s.rig.right.distortion.p1, 1e-3);
        assert_eq!(s.rig.right.distortion.k3, 0.0);
        assert!((s.rig.right.centre - Vec3::new(0.3, 0.0, 0.0)).norm() < 1e-12);
        assert_eq!((s.rig.right.width, s.rig.right.height), (640, 480));
        let with_size = format!("{OPENCV_SAMPLE}imageSize: [ 800, 600 ]\n");
        let s = from_opencv_yaml(&with_size, None).unwrap();
        assert_eq!((s.rig.left.width, s.rig.left.height), (800, 600));
        assert!(err(from_opencv_yaml(OPENCV_SAMPLE, None)).starts_with("image_width: missing"));
    }

    #[test]
    fn opencv_errors_name_the_field() {
        let (_, text) = tripod_yaml();
        let without_m2 = text.replace("M2:", "X2:"); // other keys are ignored
        let e = err(from_opencv_yaml(&without_m2, None));
        assert!(e.starts_with("M2: missing"), "{e}");
        assert!(e.contains("cameraMatrix2"), "{e}");

        let bad = OPENCV_SAMPLE.replace(
            "K1: !!opencv-matrix\n   rows: 3",
            "K1: !!opencv-matrix\n   rows: 2",
        );
        let e = err(from_opencv_yaml(&bad, Some((640, 480))));
        assert!(e.starts_with("K1.data: has 9 elements"), "{e}");

        let bad = OPENCV_SAMPLE.replace(
            "data: [ -3.0e-01, 0., 0. ]",
            "data: [ -3.0e-01, 0., 0., 0. ]",
        );
        let bad = bad.replace(
            "T: !!opencv-matrix\n   rows: 3",
            "T: !!opencv-matrix\n   rows: 4",
        );
        let e = err(from_opencv_yaml(&bad, Some((640, 480))));
        assert!(e.starts_with("T: must be 3x1 or 1x3, got 4x1"), "{e}");

        let bad = OPENCV_SAMPLE.replace("0., 0., 0., 0., 0., 0. ]", "0., 0., 0., 1.e-04, 0., 0. ]");
        let e = err(from_opencv_yaml(&bad, Some((640, 480))));
        assert!(
            e.starts_with("distCoeffs1.data[5]: k4 = 0.0001 is non-zero"),
            "{e}"
        );

        let bad = OPENCV_SAMPLE
            .replace("rows: 1\n   cols: 8", "rows: 1\n   cols: 6")
            .replace(
                "[ -1.0e-01, 1.e-02, 0., 0., 0., 0., 0., 0. ]",
                "[ -1.0e-01, 1.e-02, 0., 0., 0., 0. ]",
            );
        let e = err(from_opencv_yaml(&bad, Some((640, 480))));
        assert!(e.starts_with("distCoeffs1: has 6 coefficients"), "{e}");

        let bad = OPENCV_SAMPLE.replace(
            "data: [ 1., 0., 0., 0., 1., 0., 0., 0., 1. ]",
            "data: [ 1., 0., 0., 0., 1., 0., 0., 0., 2. ]",
        );
        let e = err(from_opencv_yaml(&bad, Some((640, 480))));
        assert!(e.starts_with("R: not an orthonormal matrix"), "{e}");

        let bad = OPENCV_SAMPLE.replace("6.02e+02", "x");
        let e = err(from_opencv_yaml(&bad, Some((640, 480))));
        assert!(e.starts_with("K1.data[0]: must be a number"), "{e}");

        assert!(err(from_opencv_yaml("a: [", None)).starts_with("invalid YAML"));
    }

    fn ros_yaml(w: u32, h: u32, k: &[f64], d: &[f64], model: &str, r: &Mat3, p: &[f64]) -> String {
        format!(
            "image_width: {w}\nimage_height: {h}\ncamera_name: cam\n\
             camera_matrix:\n  rows: 3\n  cols: 3\n  data: [{}]\n\
             distortion_model: {model}\n\
             distortion_coefficients:\n  rows: 1\n  cols: {}\n  data: [{}]\n\
             rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [{}]\n\
             projection_matrix:\n  rows: 3\n  cols: 4\n  data: [{}]\n",
            list(k),
            d.len(),
            list(d),
            list(&row_major(r)),
            list(p)
        )
    }

    const B: f64 = 0.12;
    const F: f64 = 500.0;

    fn rect_l() -> Mat3 {
        rotation_from_zyz(&Vec3::new(0.02, 0.05, -0.01))
    }

    fn rect_r() -> Mat3 {
        rotation_from_zyz(&Vec3::new(-0.03, -0.04, 0.015))
    }

    fn p_rect(tx: f64) -> Vec<f64> {
        vec![F, 0.0, 330.0, tx, 0.0, F, 238.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    }

    fn ros_pair(model: &str) -> (String, String) {
        let k_l = [610.0, 0.0, 320.0, 0.0, 605.0, 240.0, 0.0, 0.0, 1.0];
        let k_r = [590.0, 0.0, 318.0, 0.0, 592.0, 236.0, 0.0, 0.0, 1.0];
        let left = ros_yaml(
            640,
            480,
            &k_l,
            &[-0.1, 0.02, 0.0, 0.0, 0.0],
            "plumb_bob",
            &rect_l(),
            &p_rect(0.0),
        );
        let right = ros_yaml(
            640,
            480,
            &k_r,
            &[-0.05, 0.0, 0.001, 0.0, 0.0],
            model,
            &rect_r(),
            &p_rect(-F * B),
        );
        (left, right)
    }

    #[test]
    fn ros_pair_gives_the_rectified_extrinsics() {
        let (l, r) = ros_pair("plumb_bob");
        let s = from_ros_camera_info(&l, &r).unwrap();
        let (rot, t) = s.rig.to_opencv();
        let rot_expected = rect_r().transpose() * rect_l();
        let t_expected = rect_r().transpose() * Vec3::new(-B, 0.0, 0.0);
        assert!((rot - rot_expected).abs().max() < 1e-9);
        assert!((t - t_expected).abs().max() < 1e-9);
        assert_eq!(s.rig.left.intrinsics.fx, 610.0);
        assert_eq!(s.rig.right.distortion.p1, 0.001);
        // Independent check: a point in the left rectified frame projects through P_r to the
        // same pixel as through the rig's right camera, rotated into its rectified frame.
        let p_rl = Vec3::new(0.3, -0.2, 2.5);
        let p_l = rect_l().transpose() * p_rl;
        let p_r = s.rig.right.to_camera(&p_l); // frame 0 = the left camera frame
        let q = rect_r() * p_r;
        let u_rig = F * q.x / q.z + 330.0;
        let u_ros = (F * p_rl.x + 330.0 * p_rl.z - F * B) / p_rl.z;
        assert!((u_rig - u_ros).abs() < 1e-9, "{u_rig} vs {u_ros}");
    }

    #[test]
    fn ros_errors_name_the_field() {
        let (l, r) = ros_pair("equidistant");
        let e = err(from_ros_camera_info(&l, &r));
        assert!(
            e.starts_with("right.distortion_model: must be plumb_bob"),
            "{e}"
        );

        let (l, r) = ros_pair("plumb_bob");
        let e = err(from_ros_camera_info(&r, &l));
        assert!(e.starts_with("right.projection_matrix: P[0][3] = 0"), "{e}");

        let no_k: String = l.replace("camera_matrix:", "camera_matrx:").to_string();
        let e = err(from_ros_camera_info(&no_k, &r));
        assert!(e.starts_with("left.camera_matrix: missing"), "{e}");

        let bad = r.replace("rows: 3\n  cols: 4", "rows: 4\n  cols: 3");
        let e = err(from_ros_camera_info(&l, &bad));
        assert!(
            e.starts_with("right.projection_matrix: must be 3x4, got 4x3"),
            "{e}"
        );

        let bad = l.replace("image_width: 640", "image_width: 0");
        let e = err(from_ros_camera_info(&bad, &r));
        assert!(
            e.starts_with("left.image_width: must be a positive integer"),
            "{e}"
        );
    }

    #[test]
    fn a_ros_pair_in_millimetres_is_refused_and_imported_with_units() {
        let dir = std::env::temp_dir().join(format!("vcc-rig-ros-mm-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (l, r) = ros_pair("plumb_bob");
        let metres = from_ros_camera_info(&l, &r).unwrap();
        let tx = list(&[-F * B]);
        let r_mm = r.replace(&tx, &list(&[-F * B * 1e3]));
        assert_ne!(r_mm, r);
        std::fs::write(dir.join("left.yaml"), &l).unwrap();
        std::fs::write(dir.join("right.yaml"), &r_mm).unwrap();
        let spec = format!(
            "ros:{},{}",
            dir.join("left.yaml").display(),
            dir.join("right.yaml").display()
        );
        let e = err(resolve_rig_document(&spec));
        assert!(
            e.contains("right.projection_matrix: baseline B = -P[0][3] / P[0][0] = 120"),
            "{e}"
        );
        assert!(
            e.contains("`calibration = { ros = [\"left.yaml\", \"right.yaml\"], units = \"mm\" }`"),
            "{e}"
        );
        let rig_file = dir.join("pair.toml");
        std::fs::write(
            &rig_file,
            "name = \"p\"\n[calibration]\nros = [\"left.yaml\", \"right.yaml\"]\nunits = \"mm\"\n",
        )
        .unwrap();
        let d = resolve_rig_document(rig_file.to_str().unwrap()).unwrap();
        assert_camera_close(&d.setup.rig.right, &metres.rig.right);
        assert_camera_close(&d.setup.rig.left, &metres.rig.left);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn resolver_reads_yaml_and_ros_pairs() {
        let dir = std::env::temp_dir().join(format!("vcc-rig-import-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (_, cv) = tripod_yaml();
        let cv_path = dir.join("stereo.yml");
        std::fs::write(&cv_path, &cv).unwrap();
        let (l, r) = ros_pair("plumb_bob");
        let (lp, rp) = (dir.join("left.yaml"), dir.join("right.yaml"));
        std::fs::write(&lp, &l).unwrap();
        std::fs::write(&rp, &r).unwrap();

        let d = resolve_rig_document(cv_path.to_str().unwrap()).unwrap();
        assert_eq!(d.name, "stereo");
        let spec = format!("ros:{},{}", lp.display(), rp.display());
        let d = resolve_rig_document(&spec).unwrap();
        assert_eq!(d.name, "left,right");

        let swapped = format!("ros:{},{}", rp.display(), lp.display());
        let e = err(resolve_rig_document(&swapped));
        assert!(e.contains("right.projection_matrix"), "{e}");
        assert!(
            e.starts_with(&format!("{},{}", rp.display(), lp.display())),
            "{e}"
        );

        std::fs::write(&lp, l.replace("plumb_bob", "fisheye")).unwrap();
        let e = err(resolve_rig_document(&spec));
        assert!(
            e.starts_with(&format!("{}: left.distortion_model", lp.display())),
            "{e}"
        );

        let e = err(resolve_rig_document("ros:only-one.yaml"));
        assert!(
            e.starts_with("rig: expected ros:LEFT.yaml,RIGHT.yaml"),
            "{e}"
        );
        let missing = dir.join("missing.yaml");
        let e = err(resolve_rig_document(missing.to_str().unwrap()));
        assert!(e.starts_with("cannot read"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
