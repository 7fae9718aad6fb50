//! Rig import from calibration files written by other tools: an OpenCV stereo-calibration YAML
//! ([`from_opencv_yaml`]) and a pair of ROS `camera_info` YAML files ([`from_ros_camera_info`]).
//!
//! Both give a [`RigSetup`] with frame 0 = the left camera frame (`R_l0 = I`, `c_l = 0`), the
//! default virtual rotation ([`default_virtual_rotation`]) and the identity task frame, validated
//! like a rig file (rotations orthonormal to [`ROTATION_TOLERANCE`](crate::file::ROTATION_TOLERANCE),
//! positive focal lengths and image sizes, a rig the VCC model accepts). Errors name the field
//! (`M1.data`, `right.projection_matrix`, ...); the file loaders ([`load_opencv_yaml_document`],
//! [`load_ros_camera_info_document`]) put the file's path in front.
//!
//! **YAML parsing** uses `yaml-rust2` (a maintained YAML 1.2 parser). OpenCV's `FileStorage`
//! output is not quite YAML 1.2, so the text is pre-processed first: every `%YAML` directive line
//! (`%YAML:1.0` is not valid YAML, `%YAML 1.0` is an unsupported version) is dropped, and the
//! `!!opencv-matrix` tag is removed, which leaves a plain map with `rows`, `cols`, `dt`, `data`.
//! Numbers written by OpenCV such as `1.` or `-2.8263e-01` are accepted.
//!
//! **OpenCV** (`cv::FileStorage` after `stereoCalibrate`):
//! * camera matrices `M1` / `K1` / `cameraMatrix1` and `M2` / `K2` / `cameraMatrix2` (3x3,
//!   `[fx s cx; 0 fy cy; 0 0 1]`);
//! * distortion `D1` / `distCoeffs1` and `D2` / `distCoeffs2`: 4, 5, 8 or more coefficients in
//!   OpenCV order `k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4, tau_x, tau_y`; the first five
//!   are used and any non-zero later term is rejected (the project's model has five);
//! * `R` (3x3) and `T` (3x1 or 1x3) with `p_r = R p_l + T`. `T` is taken in metres by
//!   [`from_opencv_yaml`]; a calibration in other units (mm: the chessboard square size was
//!   given in mm) is read with [`from_opencv_yaml_scaled`] and a scale to metres (0.001);
//! * the image size from `image_width` and `image_height`, or `imageSize: [w, h]`, else the
//!   `image_size` argument, else an error naming `image_width`. Both cameras get this size.
//!
//! **ROS `camera_info`** (one file per camera, as written by `camera_calibration`):
//! `image_width`, `image_height`, `camera_matrix`, `distortion_model` (must be `plumb_bob`),
//! `distortion_coefficients`, `rectification_matrix` and `projection_matrix` (3x4), each matrix a
//! map with `rows`, `cols`, `data`. The extrinsics follow from the rectification: `R_i` rotates
//! camera `i`'s raw frame into its rectified frame (`p_ri = R_i p_i`) and the rectified frames
//! differ by a translation along their common x axis. The projection matrices are
//! `P_i = K' [I | (-B_i, 0, 0)^T]` in the left rectified frame, i.e. `P_i[0][3] = -f' B_i` with
//! `B_l = 0` for the left camera, so a point at `p_rl` in the left rectified frame is at
//! `p_rr = p_rl + (-B, 0, 0)` in the right one, with `B = B_r - B_l` and
//! `B_i = -P_i[0][3] / P_i[0][0]` (m). With `p_rl = R_l p_l` and `p_rr = R_r p_r`:
//!
//! ```text
//! p_r = R_r^T R_l p_l + R_r^T (-B, 0, 0)^T,  so  R = R_r^T R_l,  T = R_r^T (-B, 0, 0)^T.
//! ```
//!
//! `B <= 0` (files swapped, or not a rectified stereo pair) and a vertical or depth offset
//! (`P[1][3]`, `P[2][3]` non-zero) are rejected naming `right.projection_matrix`.

use std::path::{Path, PathBuf};

use vcc_core::camera::{Distortion, Intrinsics, StereoRig};
use vcc_core::pose::Pose;
use vcc_core::rigs::{RigSetup, default_virtual_rotation};
use vcc_core::{Mat3, Vec3};
use yaml_rust2::{Yaml, YamlLoader};

use crate::error::{Error, Result};
use crate::file::{RigDocument, VirtualCameraSource, check_model, check_rotation};

/// OpenCV's names of the distortion coefficients, in order.
const DISTORTION_NAMES: [&str; 14] = [
    "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y",
];

/// Key names accepted for each OpenCV field, the first one being the canonical name.
const M1: &[&str] = &["M1", "K1", "cameraMatrix1"];
const M2: &[&str] = &["M2", "K2", "cameraMatrix2"];
const D1: &[&str] = &["D1", "distCoeffs1"];
const D2: &[&str] = &["D2", "distCoeffs2"];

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

/// The first document of `text`, which must be a mapping.
fn load(text: &str) -> Result<Yaml> {
    let docs = YamlLoader::load_from_str(&preprocess(text)).map_err(|e| Error::Syntax {
        format: "YAML",
        message: e.to_string(),
    })?;
    match docs.into_iter().next() {
        Some(doc @ Yaml::Hash(_)) => Ok(doc),
        Some(_) => Err(Error::Syntax {
            format: "YAML",
            message: "the top level is not a mapping".to_owned(),
        }),
        None => Err(Error::Syntax {
            format: "YAML",
            message: "empty document".to_owned(),
        }),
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

/// The set-up for a rig with frame 0 = the left camera frame, after the shared checks.
fn setup_from_opencv(
    left: (Intrinsics, Distortion),
    right: (Intrinsics, Distortion),
    r: &Mat3,
    t: &Vec3,
    size: (u32, u32),
) -> Result<RigSetup> {
    let rig = StereoRig::from_opencv(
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
    })?;
    let setup = RigSetup {
        rig,
        r_vl: default_virtual_rotation(),
        world: Pose::IDENTITY,
    };
    check_model(&setup)?;
    Ok(setup)
}

/// The image size of an OpenCV file: `image_width`/`image_height`, `imageSize`, or `fallback`.
fn opencv_image_size(doc: &Yaml, fallback: Option<(u32, u32)>) -> Result<(u32, u32)> {
    let w = &doc["image_width"];
    let h = &doc["image_height"];
    if !w.is_badvalue() || !h.is_badvalue() {
        return Ok((positive("image_width", w)?, positive("image_height", h)?));
    }
    match &doc["imageSize"] {
        Yaml::Array(a) if a.len() == 2 => Ok((
            positive("imageSize[0]", &a[0])?,
            positive("imageSize[1]", &a[1])?,
        )),
        Yaml::BadValue => match fallback {
            Some((w, h)) if w > 0 && h > 0 => Ok((w, h)),
            Some((w, h)) => Err(Error::invalid(
                "image_width",
                format!("the given image size must be > 0, got {w}x{h}"),
            )),
            None => Err(Error::invalid(
                "image_width",
                "missing: give image_width and image_height, or imageSize, in the file \
                 (or pass the image size)",
            )),
        },
        other => Err(Error::invalid(
            "imageSize",
            format!("must be [width, height], got {}", describe(other)),
        )),
    }
}

/// A rig from an OpenCV stereo-calibration YAML with `T` in metres (see the module
/// documentation); `image_size` (width, height in px) is used when the file has none.
pub fn from_opencv_yaml(text: &str, image_size: Option<(u32, u32)>) -> Result<RigSetup> {
    from_opencv_yaml_scaled(text, image_size, 1.0)
}

/// [`from_opencv_yaml`] for a calibration whose `T` is in another length unit: the rig uses
/// `t_scale * T` (m), e.g. `t_scale = 0.001` for a calibration in mm.
pub fn from_opencv_yaml_scaled(
    text: &str,
    image_size: Option<(u32, u32)>,
    t_scale: f64,
) -> Result<RigSetup> {
    if !(t_scale.is_finite() && t_scale > 0.0) {
        return Err(Error::invalid(
            "T",
            format!("the scale to metres must be finite and > 0, got {t_scale}"),
        ));
    }
    let doc = load(text)?;
    let camera = |m: &[&str], d: &[&str]| -> Result<(Intrinsics, Distortion)> {
        let (mf, mv) = required(&doc, "", m)?;
        let (df, dv) = required(&doc, "", d)?;
        Ok((intrinsics(&mf, mv)?, distortion(&df, dv)?))
    };
    let left = camera(M1, D1)?;
    let right = camera(M2, D2)?;
    let (rf, rv) = required(&doc, "", &["R"])?;
    let r = rotation(&rf, rv)?;
    let (tf, tv) = required(&doc, "", &["T"])?;
    let t = vector3(&tf, tv)? * t_scale;
    let size = opencv_image_size(&doc, image_size)?;
    setup_from_opencv(left, right, &r, &t, size)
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

fn ros_camera(text: &str, side: &str) -> Result<RosCamera> {
    let doc = load(text).map_err(|e| Error::invalid(side, e.to_string()))?;
    let width = positive(&key(side, "image_width"), &doc["image_width"])?;
    let height = positive(&key(side, "image_height"), &doc["image_height"])?;
    let (kf, kv) = required(&doc, side, &["camera_matrix"])?;
    let intrinsics = intrinsics(&kf, kv)?;
    let (mf, mv) = required(&doc, side, &["distortion_model"])?;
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
    let (df, dv) = required(&doc, side, &["distortion_coefficients"])?;
    let distortion = distortion(&df, dv)?;
    let (rf, rv) = required(&doc, side, &["rectification_matrix"])?;
    let rect = rotation(&rf, rv)?;
    let (pf, pv) = required(&doc, side, &["projection_matrix"])?;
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

/// The rig of a rectified pair (module documentation: `R = R_r^T R_l`, `T = R_r^T (-B, 0, 0)`).
fn ros_setup(l: &RosCamera, r: &RosCamera) -> Result<RigSetup> {
    let b_l = -l.p[3] / l.p[0];
    let b_r = -r.p[3] / r.p[0];
    let b = b_r - b_l;
    if !(b > 0.0) {
        return Err(Error::invalid(
            "right.projection_matrix",
            format!(
                "P[0][3] = {} gives the baseline B = -P[0][3] / P[0][0] = {b} m (relative to \
                 the left camera's {b_l} m); it must be > 0 (are left and right swapped?)",
                r.p[3]
            ),
        ));
    }
    let rot = r.rect.transpose() * l.rect;
    let t = r.rect.transpose() * Vec3::new(-b, 0.0, 0.0);
    let mut setup = setup_from_opencv(
        (l.intrinsics, l.distortion),
        (r.intrinsics, r.distortion),
        &rot,
        &t,
        (l.width, l.height),
    )?;
    setup.rig.right.width = r.width;
    setup.rig.right.height = r.height;
    Ok(setup)
}

/// A rig from the texts of two ROS `camera_info` YAML files (left, right); see the module
/// documentation for the derivation of the extrinsics. Fields are named `left.…`, `right.…`.
pub fn from_ros_camera_info(left: &str, right: &str) -> Result<RigSetup> {
    let l = ros_camera(left, "left")?;
    let r = ros_camera(right, "right")?;
    ros_setup(&l, &r)
}

/// Whether `path` ends in `.yaml` or `.yml` (any case): read as an OpenCV stereo YAML.
pub fn is_yaml_path(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("yaml") || e.eq_ignore_ascii_case("yml"))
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

/// Reads an OpenCV stereo-calibration YAML (`T` in metres, the image size from the file).
/// The document's name is the file stem. Errors start with the file's path.
pub fn load_opencv_yaml_document(path: impl AsRef<Path>) -> Result<RigDocument> {
    let path = path.as_ref();
    let setup = from_opencv_yaml(&read(path)?, None).map_err(in_file(path))?;
    Ok(RigDocument {
        name: stem(path),
        description: format!(
            "imported from the OpenCV stereo calibration {}",
            path.display()
        ),
        setup,
        workspace: None,
        virtual_camera: VirtualCameraSource::Default,
    })
}

/// Reads two ROS `camera_info` YAML files. Errors start with the path of the file concerned
/// (`LEFT,RIGHT` for an error of the pair, such as the baseline).
pub fn load_ros_camera_info_document(
    left: impl AsRef<Path>,
    right: impl AsRef<Path>,
) -> Result<RigDocument> {
    let (lp, rp) = (left.as_ref(), right.as_ref());
    let l = ros_camera(&read(lp)?, "left").map_err(in_file(lp))?;
    let r = ros_camera(&read(rp)?, "right").map_err(in_file(rp))?;
    let pair = PathBuf::from(format!("{},{}", lp.display(), rp.display()));
    let setup = ros_setup(&l, &r).map_err(in_file(&pair))?;
    Ok(RigDocument {
        name: format!("{},{}", stem(lp), stem(rp)),
        description: format!(
            "imported from the ROS camera_info files {} and {}",
            lp.display(),
            rp.display()
        ),
        setup,
        workspace: None,
        virtual_camera: VirtualCameraSource::Default,
    })
}

/// Splits the `LEFT,RIGHT` part of a `ros:LEFT,RIGHT` rig value into the two paths.
pub fn split_ros_pair(pair: &str) -> Result<(PathBuf, PathBuf)> {
    match pair.split_once(',') {
        Some((l, r)) if !l.trim().is_empty() && !r.trim().is_empty() && !r.contains(',') => {
            Ok((PathBuf::from(l.trim()), PathBuf::from(r.trim())))
        }
        _ => Err(Error::invalid(
            "rig",
            format!("expected ros:LEFT.yaml,RIGHT.yaml (two camera_info files), got `ros:{pair}`"),
        )),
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
        // The file's size wins over the argument.
        let s2 = from_opencv_yaml(&text, Some((10, 10))).unwrap();
        assert_eq!(s2.rig.left.width, rig.left.width);
        // T in mm with a scale to metres.
        let (_, t) = rig.to_opencv();
        let t_mm = t * 1e3;
        let old = cv_matrix("T", 3, 1, &[t.x, t.y, t.z]);
        let mm = text.replace(&old, &cv_matrix("T", 3, 1, &[t_mm.x, t_mm.y, t_mm.z]));
        let s3 = from_opencv_yaml_scaled(&mm, None, 1e-3).unwrap();
        assert_camera_close(&s3.rig.right, &rig.right);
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
