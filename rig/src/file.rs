//! Rig files: a TOML description of a calibrated stereo rig, its virtual-camera rotation and its
//! task frame W (docs/method.md §1, §2.1, §9).
//!
//! Units are those of docs/method.md §1: m for positions, px for intrinsics, degrees only where a key
//! ends in `_deg`. Matrices are 3x3 arrays of rows (row-major), e.g.
//! `R_c0 = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]`.
//!
//! ```toml
//! name = "o"                       # required
//! description = "free text"        # optional
//!
//! [left]                           # and [right]: one table per camera
//! image_size = [640, 480]          # width, height in px
//! intrinsics = { fx = 602.0, fy = 598.0, cx = 322.0, cy = 241.0 }   # skew = 0 by default
//! # distortion = { k1 = 0.0, k2 = 0.0, p1 = 0.0, p2 = 0.0, k3 = 0.0 } # OpenCV order, default 0
//!
//! [extrinsics]
//! kind = "poses"                   # or "opencv"
//! # units = "m"                    # length unit of centres, look_at and T: "m", "cm" or "mm"
//! left = { centre = [0.0, 0.0, -1.5], zyz_deg = [0.0, 0.0, 0.0] }
//! right = { centre = [1.5, 0.0, 0.0], look_at = [0.0, 0.0, 0.3], roll_deg = 2.0 }
//!
//! [virtual_camera]                 # optional, default R_vl = Ry(90 deg)
//! zyz_deg = [0.0, 90.0, 0.0]       # or R_vl = [[...], [...], [...]]
//! # or, instead of the table: virtual_camera = "auto" (tuned at load over [workspace])
//!
//! [workspace]                      # optional: the box the rig is checked and tuned over
//! centre = [0.0, 0.0, 0.0]         # m, frame 0
//! half_size = [0.25, 0.2, 0.25]    # m; or min = [...] and max = [...]
//!
//! [world]                          # optional, default identity: p_0 = R_0W p_W + t_0W
//! zyz_deg = [0.0, -45.0, 0.0]      # or R_0W = [[...], [...], [...]]
//! t_0W = [0.6010407640085654, -0.6, -1.1667261889578034]
//! ```
//!
//! **Camera poses** (`kind = "poses"`): both `[extrinsics.left]` and `[extrinsics.right]` give the
//! camera centre `centre` (m, frame 0; `center` is accepted too) and exactly one rotation:
//! * `R_c0`: the matrix whose rows are the camera axes in frame 0 (`p_c = R_c0 (p - c_c)`);
//! * `look_at = [x, y, z]`: `R_c0 = Rz(roll_deg) look_at(centre, target)` (docs/method.md §9) with
//!   optional `roll_deg` (default 0);
//! * `zyz_deg = [phi, theta, psi]`: `R_c0 = Rz(phi) Ry(theta) Rz(psi)` (docs/method.md §1).
//!
//! **OpenCV** (`kind = "opencv"`): `R` (3x3) and `T` (m) from `stereoCalibrate`, with
//! `p_r = R p_l + T`. The left pose in frame 0 is `[extrinsics.left]` (same keys as above),
//! default `R_l0 = I`, `c_l = 0` (frame 0 = the left camera frame); then `R_r0 = R R_l0` and
//! `c_r = c_l - R_l0^T R^T T` (docs/method.md §1).
//!
//! **Imported calibration** (`[calibration]` instead of `[left]`, `[right]` and `[extrinsics]`):
//! `file = "stereo.yml"` (one OpenCV `FileStorage` file, YAML or XML), `opencv = ["intrinsics.yml",
//! "extrinsics.yml"]` (the pair of OpenCV's `stereo_calib.cpp`) or `ros = ["left.yaml",
//! "right.yaml"]` (two ROS `camera_info` files), relative to the rig file, with optional
//! `units = "mm"` (the unit of `T`, default `"m"`) and `image_size = [width, height]` (px, for a
//! calibration without one). `[virtual_camera]` and `[world]` apply as usual. See
//! [`crate::import`].
//!
//! **Units** ([`crate::units`]): lengths are in metres unless `[extrinsics]` (or
//! `[calibration]`) says `units = "cm"` or `"mm"`. The baseline must be 1 mm to 5 m and each
//! camera centre within 20 m of frame 0; anything else is refused as implausible, with the unit
//! that would make it plausible named (`units = "mm"` for extrinsics written in millimetres).
//!
//! **Virtual camera.** `[virtual_camera]` gives `R_vl` (docs/method.md §2.1); omitted, it is the
//! default `Ry(90 deg)`. `virtual_camera = "auto"` tunes it when the file is loaded
//! ([`crate::tune::tune`] over the rig's workspace box with the default margin), so the rig
//! carries the rotation that minimises the worst `cond(J_X)` over that box.
//!
//! **Workspace.** `[workspace]` is the frame-0 box (m) over which `vcc rig check` and
//! `vcc rig tune` evaluate `J_X` and from which `vcc montecarlo` draws positions: `centre` and
//! `half_size` (all `> 0`), or `min` and `max` (`min < max` on every axis). Without it the box is
//! [`crate::tune::default_workspace`].
//!
//! Parsing rejects unknown keys and reports every problem with the dotted key path of the field,
//! for example `right.intrinsics.fx: must be > 0, got -3`. Rotations must be orthonormal to
//! 1e-6 with determinant +1, every number finite, focal lengths and image sizes positive, and
//! the rig must be usable by the VCC model ([`VccModel::from_setup`]; a baseline parallel to the
//! virtual y axis is degenerate, docs/method.md §2.4).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use vcc_core::camera::{Camera, Distortion, Intrinsics, StereoRig, look_at};
use vcc_core::pose::Pose;
use vcc_core::rigs::{self, RigSetup, WorkspaceBox, default_virtual_rotation};
use vcc_core::so3::{rotation_from_zyz, rz};
use vcc_core::vcc::VccModel;
use vcc_core::{Mat3, Vec3};

use crate::error::{Error, Result};
use crate::import::{Calibration, Options, Source};
use crate::units::{Declaration, Length, LengthUnit, check_lengths};

/// Tolerance of the orthonormality check of every rotation in a rig file: `max |R^T R - I|`.
pub const ROTATION_TOLERANCE: f64 = 1e-6;

/// A parsed and validated rig file: its name, its description and the set-up it defines.
#[derive(Debug, Clone, PartialEq)]
pub struct RigDocument {
    /// The rig's short name (`name` key).
    pub name: String,
    /// Free-text description (`description` key, empty if absent).
    pub description: String,
    /// The validated set-up.
    pub setup: RigSetup,
    /// The declared workspace box (`[workspace]`, m, frame 0), if any.
    pub workspace: Option<WorkspaceBox>,
    /// How `R_vl` was given.
    pub virtual_camera: VirtualCameraSource,
}

/// How a rig's virtual rotation `R_vl` was given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VirtualCameraSource {
    /// Not given: the default `Ry(90 deg)` (built-in rigs, imported calibrations, files without
    /// `[virtual_camera]`).
    Default,
    /// Given in the file's `[virtual_camera]` table.
    File,
    /// `virtual_camera = "auto"`: tuned when the file was loaded.
    Auto,
}

impl VirtualCameraSource {
    /// A short description for reports.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Default => "the default Ry(90 deg), no [virtual_camera] in the rig",
            Self::File => "from the rig file's [virtual_camera]",
            Self::Auto => "virtual_camera = \"auto\", tuned at load over the workspace",
        }
    }
}

type Matrix = [[f64; 3]; 3];

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RigToml {
    name: String,
    #[serde(default)]
    description: String,
    left: Option<CameraToml>,
    right: Option<CameraToml>,
    extrinsics: Option<ExtrinsicsToml>,
    calibration: Option<CalibrationToml>,
    /// A table (`VirtualToml`) or the string `"auto"`; read by hand for a clear message.
    virtual_camera: Option<toml::Value>,
    world: Option<WorldToml>,
    workspace: Option<WorkspaceToml>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorkspaceToml {
    #[serde(alias = "center")]
    centre: Option<[f64; 3]>,
    half_size: Option<[f64; 3]>,
    min: Option<[f64; 3]>,
    max: Option<[f64; 3]>,
}

impl WorkspaceToml {
    fn build(&self) -> Result<WorkspaceBox> {
        let b = match (&self.centre, &self.half_size, &self.min, &self.max) {
            (Some(c), Some(h), None, None) => {
                let h = vec3("workspace.half_size", h)?;
                if !h.iter().all(|x| *x > 0.0) {
                    return Err(Error::invalid(
                        "workspace.half_size",
                        format!(
                            "every half-width must be > 0 m, got [{}, {}, {}]",
                            h.x, h.y, h.z
                        ),
                    ));
                }
                WorkspaceBox {
                    centre: vec3("workspace.centre", c)?,
                    half: h,
                }
            }
            (None, None, Some(lo), Some(hi)) => {
                let (lo, hi) = (vec3("workspace.min", lo)?, vec3("workspace.max", hi)?);
                if !(0..3).all(|i| lo[i] < hi[i]) {
                    return Err(Error::invalid(
                        "workspace.max",
                        format!(
                            "must exceed workspace.min on every axis, got min [{}, {}, {}], max \
                             [{}, {}, {}]",
                            lo.x, lo.y, lo.z, hi.x, hi.y, hi.z
                        ),
                    ));
                }
                WorkspaceBox::from_min_max(&lo, &hi)
            }
            _ => {
                return Err(Error::invalid(
                    "workspace",
                    "give either centre and half_size, or min and max (m, frame 0)",
                ));
            }
        };
        Ok(b)
    }
}

/// `[calibration]`: a calibration file to import (crate::import).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CalibrationToml {
    file: Option<PathBuf>,
    opencv: Option<[PathBuf; 2]>,
    ros: Option<[PathBuf; 2]>,
    #[serde(default)]
    units: LengthUnit,
    image_size: Option<[u32; 2]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraToml {
    image_size: [u32; 2],
    intrinsics: IntrinsicsToml,
    #[serde(default)]
    distortion: DistortionToml,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct IntrinsicsToml {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    #[serde(default)]
    skew: f64,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct DistortionToml {
    k1: f64,
    k2: f64,
    p1: f64,
    p2: f64,
    k3: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
enum ExtrinsicsKind {
    Opencv,
    Poses,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ExtrinsicsToml {
    kind: ExtrinsicsKind,
    #[serde(rename = "R")]
    r: Option<Matrix>,
    #[serde(rename = "T")]
    t: Option<[f64; 3]>,
    left: Option<PoseToml>,
    right: Option<PoseToml>,
    #[serde(default)]
    units: LengthUnit,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PoseToml {
    #[serde(alias = "center")]
    centre: [f64; 3],
    #[serde(rename = "R_c0")]
    r_c0: Option<Matrix>,
    look_at: Option<[f64; 3]>,
    roll_deg: Option<f64>,
    zyz_deg: Option<[f64; 3]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct VirtualToml {
    #[serde(rename = "R_vl")]
    r_vl: Option<Matrix>,
    zyz_deg: Option<[f64; 3]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorldToml {
    #[serde(rename = "R_0W")]
    r_0w: Option<Matrix>,
    zyz_deg: Option<[f64; 3]>,
    #[serde(rename = "t_0W")]
    t_0w: Option<[f64; 3]>,
}

/// Joins a section path and a key into a dotted key path.
fn key(section: &str, name: &str) -> String {
    if section.is_empty() {
        name.to_owned()
    } else {
        format!("{section}.{name}")
    }
}

fn check_finite(field: &str, v: f64) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Error::invalid(field, format!("must be finite, got {v}")))
    }
}

fn vec3(field: &str, v: &[f64; 3]) -> Result<Vec3> {
    for (i, x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(Error::invalid(
                field,
                format!("element {i} must be finite, got {x}"),
            ));
        }
    }
    Ok(Vec3::new(v[0], v[1], v[2]))
}

fn matrix(field: &str, m: &Matrix) -> Result<Mat3> {
    for (i, row) in m.iter().enumerate() {
        for (j, x) in row.iter().enumerate() {
            if !x.is_finite() {
                return Err(Error::invalid(
                    field,
                    format!("element [{i}][{j}] must be finite, got {x}"),
                ));
            }
        }
    }
    Ok(Mat3::from_fn(|i, j| m[i][j]))
}

/// Checks that `r` is a proper rotation to [`ROTATION_TOLERANCE`], naming `field` otherwise.
pub(crate) fn check_rotation(field: &str, r: &Mat3) -> Result<()> {
    let e = (r.transpose() * r - Mat3::identity()).abs().max();
    if !(e <= ROTATION_TOLERANCE) {
        return Err(Error::invalid(
            field,
            format!(
                "not an orthonormal matrix: max |R^T R - I| = {e:.3e} > {ROTATION_TOLERANCE:e}"
            ),
        ));
    }
    let det = r.determinant();
    if !(det > 0.0) {
        return Err(Error::invalid(
            field,
            format!("determinant is {det:.9}, not +1: a reflection, not a rotation"),
        ));
    }
    Ok(())
}

fn rotation_matrix(field: &str, m: &Matrix) -> Result<Mat3> {
    let r = matrix(field, m)?;
    check_rotation(field, &r)?;
    Ok(r)
}

fn zyz(field: &str, a: &[f64; 3]) -> Result<Mat3> {
    let a = vec3(field, a)?;
    Ok(rotation_from_zyz(&a.map(f64::to_radians)))
}

/// A rotation given as either a matrix (key `matrix_key`) or ZYZ degrees (`zyz_deg`), or
/// `default` when neither is present.
fn matrix_or_zyz(
    section: &str,
    matrix_key: &str,
    m: Option<&Matrix>,
    zyz_deg: Option<&[f64; 3]>,
    default: Mat3,
) -> Result<Mat3> {
    match (m, zyz_deg) {
        (Some(_), Some(_)) => Err(Error::invalid(
            section,
            format!("give either {matrix_key} or zyz_deg, not both"),
        )),
        (Some(m), None) => rotation_matrix(&key(section, matrix_key), m),
        (None, Some(a)) => zyz(&key(section, "zyz_deg"), a),
        (None, None) => Ok(default),
    }
}

impl IntrinsicsToml {
    fn build(&self, section: &str) -> Result<Intrinsics> {
        for (name, v) in [("fx", self.fx), ("fy", self.fy)] {
            let field = key(section, name);
            check_finite(&field, v)?;
            if !(v > 0.0) {
                return Err(Error::invalid(field, format!("must be > 0, got {v}")));
            }
        }
        for (name, v) in [("cx", self.cx), ("cy", self.cy), ("skew", self.skew)] {
            check_finite(&key(section, name), v)?;
        }
        Intrinsics::new(self.fx, self.fy, self.cx, self.cy, self.skew).map_err(|cause| {
            Error::Rejected {
                field: section.to_owned(),
                message: "invalid intrinsics".to_owned(),
                cause,
            }
        })
    }
}

impl DistortionToml {
    fn build(&self, section: &str) -> Result<Distortion> {
        Ok(Distortion {
            k1: check_finite(&key(section, "k1"), self.k1)?,
            k2: check_finite(&key(section, "k2"), self.k2)?,
            p1: check_finite(&key(section, "p1"), self.p1)?,
            p2: check_finite(&key(section, "p2"), self.p2)?,
            k3: check_finite(&key(section, "k3"), self.k3)?,
        })
    }
}

/// Intrinsics, distortion and image size of one camera.
struct Optics {
    intrinsics: Intrinsics,
    distortion: Distortion,
    width: u32,
    height: u32,
}

impl CameraToml {
    fn build(&self, section: &str) -> Result<Optics> {
        let [width, height] = self.image_size;
        if width == 0 || height == 0 {
            return Err(Error::invalid(
                key(section, "image_size"),
                format!("width and height must be > 0, got [{width}, {height}]"),
            ));
        }
        Ok(Optics {
            intrinsics: self.intrinsics.build(&key(section, "intrinsics"))?,
            distortion: self.distortion.build(&key(section, "distortion"))?,
            width,
            height,
        })
    }
}

impl PoseToml {
    /// `(R_c0, c_c)` of the camera.
    fn build(&self, section: &str) -> Result<(Mat3, Vec3)> {
        let centre = vec3(&key(section, "centre"), &self.centre)?;
        let given: Vec<&str> = [
            ("R_c0", self.r_c0.is_some()),
            ("look_at", self.look_at.is_some()),
            ("zyz_deg", self.zyz_deg.is_some()),
        ]
        .iter()
        .filter(|(_, present)| *present)
        .map(|(name, _)| *name)
        .collect();
        if given.len() != 1 {
            let got = if given.is_empty() {
                "none".to_owned()
            } else {
                given.join(" and ")
            };
            return Err(Error::invalid(
                section,
                format!(
                    "give exactly one rotation: R_c0 (3x3 matrix), look_at (target point, m) or \
                     zyz_deg (ZYZ angles, deg); got {got}"
                ),
            ));
        }
        if self.roll_deg.is_some() && self.look_at.is_none() {
            return Err(Error::invalid(
                key(section, "roll_deg"),
                "only allowed together with look_at",
            ));
        }
        let r = if let Some(m) = &self.r_c0 {
            rotation_matrix(&key(section, "R_c0"), m)?
        } else if let Some(a) = &self.zyz_deg {
            zyz(&key(section, "zyz_deg"), a)?
        } else if let Some(t) = &self.look_at {
            let field = key(section, "look_at");
            let target = vec3(&field, t)?;
            let roll = match self.roll_deg {
                Some(r) => check_finite(&key(section, "roll_deg"), r)?,
                None => 0.0,
            };
            let base = look_at(&centre, &target).map_err(|cause| Error::Rejected {
                field,
                message: "the target coincides with the centre or the view direction is \
                          vertical"
                    .to_owned(),
                cause,
            })?;
            if roll == 0.0 {
                base
            } else {
                rz(roll.to_radians()) * base
            }
        } else {
            unreachable_rotation()
        };
        Ok((r, centre))
    }
}

/// The branch after an exactly-one check that found one: never taken; identity keeps it total.
fn unreachable_rotation() -> Mat3 {
    Mat3::identity()
}

fn not_allowed(field: &str, kind: &str, why: &str) -> Error {
    Error::invalid(field, format!("not allowed with kind = \"{kind}\" ({why})"))
}

impl CalibrationToml {
    /// The calibration, its relative paths taken relative to `base` (the rig file's directory).
    fn calibration(&self, base: &Path) -> Result<Calibration> {
        let source = match (&self.file, &self.opencv, &self.ros) {
            (Some(f), None, None) => Source::OpenCv(vec![f.clone()]),
            (None, Some([a, b]), None) => Source::OpenCv(vec![a.clone(), b.clone()]),
            (None, None, Some([left, right])) => Source::Ros {
                left: left.clone(),
                right: right.clone(),
            },
            _ => {
                return Err(Error::invalid(
                    "calibration",
                    "give exactly one of file = \"stereo.yml\" (one OpenCV file, YAML or XML), \
                     opencv = [\"intrinsics.yml\", \"extrinsics.yml\"] or ros = \
                     [\"left.yaml\", \"right.yaml\"]",
                ));
            }
        };
        let image_size = match self.image_size {
            Some([w, h]) if w == 0 || h == 0 => {
                return Err(Error::invalid(
                    "calibration.image_size",
                    format!("width and height must be > 0, got [{w}, {h}]"),
                ));
            }
            Some([w, h]) => Some((w, h)),
            None => None,
        };
        let calibration = Calibration {
            source,
            options: Options {
                units: self.units,
                image_size,
            },
        };
        Ok(calibration.relative_to(base))
    }
}

impl ExtrinsicsToml {
    /// `(R_l0, c_l, R_r0, c_r)` with the centres in metres, after the plausibility check of the
    /// lengths in `units` (crate::units).
    fn build(&self) -> Result<(Mat3, Vec3, Mat3, Vec3)> {
        let ex = self;
        let (r_l0, c_l, r_r0, c_r, baseline_field, right_field) = match ex.kind {
            ExtrinsicsKind::Poses => {
                if ex.r.is_some() {
                    return Err(not_allowed(
                        "extrinsics.R",
                        "poses",
                        "use kind = \"opencv\" for R and T",
                    ));
                }
                if ex.t.is_some() {
                    return Err(not_allowed(
                        "extrinsics.T",
                        "poses",
                        "use kind = \"opencv\" for R and T",
                    ));
                }
                let left = ex.left.as_ref().ok_or_else(|| {
                    Error::invalid(
                        "extrinsics.left",
                        "missing (required with kind = \"poses\")",
                    )
                })?;
                let right = ex.right.as_ref().ok_or_else(|| {
                    Error::invalid(
                        "extrinsics.right",
                        "missing (required with kind = \"poses\")",
                    )
                })?;
                let (r_l0, c_l) = left.build("extrinsics.left")?;
                let (r_r0, c_r) = right.build("extrinsics.right")?;
                (
                    r_l0,
                    c_l,
                    r_r0,
                    c_r,
                    ("extrinsics.right.centre", "baseline |c_r - c_l|"),
                    ("extrinsics.right.centre", "|c_r|"),
                )
            }
            ExtrinsicsKind::Opencv => {
                if ex.right.is_some() {
                    return Err(not_allowed(
                        "extrinsics.right",
                        "opencv",
                        "the right pose follows from R and T",
                    ));
                }
                let r = ex.r.as_ref().ok_or_else(|| {
                    Error::invalid("extrinsics.R", "missing (required with kind = \"opencv\")")
                })?;
                let t = ex.t.as_ref().ok_or_else(|| {
                    Error::invalid("extrinsics.T", "missing (required with kind = \"opencv\")")
                })?;
                let r = rotation_matrix("extrinsics.R", r)?;
                let t = vec3("extrinsics.T", t)?;
                let (r_l0, c_l) = match &ex.left {
                    Some(p) => p.build("extrinsics.left")?,
                    None => (Mat3::identity(), Vec3::zeros()),
                };
                // docs/method.md §1: R_r0 = R R_l0, c_r = c_l - R_l0^T R^T T.
                let r_r0 = r * r_l0;
                let c_r = c_l - r_l0.transpose() * r.transpose() * t;
                (
                    r_l0,
                    c_l,
                    r_r0,
                    c_r,
                    ("extrinsics.T", "baseline |T|"),
                    ("extrinsics.T", "|c_r| (the right camera centre)"),
                )
            }
        };
        check_lengths(
            &[
                Length::baseline(baseline_field.0, baseline_field.1, (c_r - c_l).norm()),
                Length::centre("extrinsics.left.centre", "|c_l|", c_l.norm()),
                Length::centre(right_field.0, right_field.1, c_r.norm()),
            ],
            ex.units,
            &Declaration::Table("extrinsics"),
        )?;
        let s = ex.units.metres();
        Ok((r_l0, c_l * s, r_r0, c_r * s))
    }
}

impl RigToml {
    /// The stereo rig of a rig file that describes it (`[left]`, `[right]`, `[extrinsics]`).
    fn described_rig(&self) -> Result<StereoRig> {
        let missing = |section: &str| {
            Error::invalid(
                section,
                "missing: give [left], [right] and [extrinsics], or import a calibration with \
                 [calibration]",
            )
        };
        let lo = self.left.as_ref().ok_or_else(|| missing("left"))?;
        let ro = self.right.as_ref().ok_or_else(|| missing("right"))?;
        let ex = self
            .extrinsics
            .as_ref()
            .ok_or_else(|| missing("extrinsics"))?;
        let lo = lo.build("left")?;
        let ro = ro.build("right")?;
        let (r_l0, c_l, r_r0, c_r) = ex.build()?;
        let l = camera("left", &lo, r_l0, c_l)?;
        let r = camera("right", &ro, r_r0, c_r)?;
        stereo(l, r)
    }

    /// Builds the document; relative calibration paths are taken relative to `base`.
    fn build(&self, base: &Path) -> Result<RigDocument> {
        if self.name.trim().is_empty() {
            return Err(Error::invalid("name", "must not be empty"));
        }
        let mut description = self.description.clone();
        let rig = match &self.calibration {
            Some(c) => {
                for (section, present) in [
                    ("left", self.left.is_some()),
                    ("right", self.right.is_some()),
                    ("extrinsics", self.extrinsics.is_some()),
                ] {
                    if present {
                        return Err(Error::invalid(
                            section,
                            "not allowed with [calibration] (the calibration gives it)",
                        ));
                    }
                }
                let calibration = c.calibration(base)?;
                if description.is_empty() {
                    description = format!("imported from {}", calibration.describe());
                }
                calibration.rig(&Declaration::Table("calibration"))?
            }
            None => self.described_rig()?,
        };
        let (r_vl, virtual_camera) = match &self.virtual_camera {
            None => (default_virtual_rotation(), VirtualCameraSource::Default),
            Some(toml::Value::String(s)) if s == "auto" => {
                (default_virtual_rotation(), VirtualCameraSource::Auto)
            }
            Some(toml::Value::Table(t)) => {
                let v: VirtualToml = t
                    .clone()
                    .try_into()
                    .map_err(|e: toml::de::Error| Error::invalid("virtual_camera", e.message()))?;
                let r = matrix_or_zyz(
                    "virtual_camera",
                    "R_vl",
                    v.r_vl.as_ref(),
                    v.zyz_deg.as_ref(),
                    default_virtual_rotation(),
                )?;
                (r, VirtualCameraSource::File)
            }
            Some(other) => {
                return Err(Error::invalid(
                    "virtual_camera",
                    format!(
                        "must be a table ([virtual_camera] with zyz_deg or R_vl) or the string \
                         \"auto\", got {other}"
                    ),
                ));
            }
        };
        let workspace = self
            .workspace
            .as_ref()
            .map(WorkspaceToml::build)
            .transpose()?;
        let world = match &self.world {
            Some(w) => {
                let r = matrix_or_zyz(
                    "world",
                    "R_0W",
                    w.r_0w.as_ref(),
                    w.zyz_deg.as_ref(),
                    Mat3::identity(),
                )?;
                let t = match &w.t_0w {
                    Some(t) => vec3("world.t_0W", t)?,
                    None => Vec3::zeros(),
                };
                Pose::new(r, t).map_err(|cause| Error::Rejected {
                    field: "world".to_owned(),
                    message: "invalid task-frame transform".to_owned(),
                    cause,
                })?
            }
            None => Pose::IDENTITY,
        };
        let mut setup = RigSetup { rig, r_vl, world };
        if virtual_camera == VirtualCameraSource::Auto {
            let b = match workspace {
                Some(b) => b,
                None => crate::tune::default_workspace(&self.name, &setup).0,
            };
            let t = crate::tune::tune(&setup.rig, &setup.r_vl, &b, crate::tune::DEFAULT_MARGIN)
                .map_err(|e| {
                    Error::invalid(
                        "virtual_camera",
                        format!("\"auto\": cannot tune the virtual camera: {e}"),
                    )
                })?;
            setup.r_vl = t.r_vl;
        }
        check_model(&setup)?;
        Ok(RigDocument {
            name: self.name.clone(),
            description,
            setup,
            workspace,
            virtual_camera,
        })
    }
}

fn camera(section: &str, o: &Optics, r_c0: Mat3, centre: Vec3) -> Result<Camera> {
    Camera::new(o.intrinsics, o.distortion, r_c0, centre, o.width, o.height).map_err(|cause| {
        Error::Rejected {
            field: section.to_owned(),
            message: "invalid camera".to_owned(),
            cause,
        }
    })
}

fn stereo(left: Camera, right: Camera) -> Result<StereoRig> {
    let b = (right.centre - left.centre).norm();
    StereoRig::new(left, right).map_err(|cause| Error::Rejected {
        field: "extrinsics".to_owned(),
        message: format!(
            "the camera centres coincide (baseline {:.3} mm, at least 1 mm needed)",
            b * 1e3
        ),
        cause,
    })
}

/// Checks that the VCC model can be built for the set-up (docs/method.md §2.4).
pub(crate) fn check_model(setup: &RigSetup) -> Result<()> {
    VccModel::from_setup(setup).map(|_| ()).map_err(|cause| {
        let b = setup.rig.baseline_left();
        let message = if cause == vcc_core::Error::DegenerateRig {
            format!(
                "degenerate rig for the VCC model (baseline b = ({:.6}, {:.6}, {:.6}) m in \
                 left coordinates; a vertical pair under the default virtual_camera.R_vl; use \
                 a side-by-side pair or another R_vl)",
                b.x, b.y, b.z
            )
        } else {
            "the VCC model cannot be built for this rig".to_owned()
        };
        Error::Rejected {
            field: "extrinsics".to_owned(),
            message,
            cause,
        }
    })
}

/// Parses and validates a rig file's text, keeping its name and description.
/// Relative paths of a `[calibration]` table are taken relative to the current directory (use
/// [`load_rig_document`] to take them relative to the file).
pub fn parse_rig_document(text: &str) -> Result<RigDocument> {
    parse_rig_document_in(text, Path::new(""))
}

fn parse_rig_document_in(text: &str, base: &Path) -> Result<RigDocument> {
    let raw: RigToml = toml::from_str(text)?;
    raw.build(base)
}

/// Parses and validates a rig file's text into a [`RigSetup`].
pub fn parse_rig(text: &str) -> Result<RigSetup> {
    parse_rig_document(text).map(|d| d.setup)
}

/// Reads, parses and validates a rig file; the paths of its `[calibration]` table are relative
/// to the file's directory. Errors start with the file's path.
pub fn load_rig_document(path: impl AsRef<Path>) -> Result<RigDocument> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|cause| Error::Io {
        path: path.to_owned(),
        cause,
    })?;
    let base = path.parent().unwrap_or(Path::new(""));
    parse_rig_document_in(&text, base).map_err(|e| Error::InFile {
        path: path.to_owned(),
        inner: Box::new(e),
    })
}

/// Reads, parses and validates a rig file into a [`RigSetup`]. Errors start with the file's path.
pub fn load_rig(path: impl AsRef<Path>) -> Result<RigSetup> {
    load_rig_document(path).map(|d| d.setup)
}

/// One-line description of a built-in rig (docs/method.md §9).
fn builtin_description(name: &str) -> &'static str {
    match name {
        "o" => "rig O (default, the paper's): left at (0,0,-1.5) m, right at (1.5,0,0) m",
        "a" => "rig A: left at (0,0,-1) m, right at (1,0,0) m looking at (0.4,0.6,1.25) m",
        "tripod" => "tripod: 0.30 m bar, 8 deg toe-in, frame 0 = the left camera frame",
        "parallel" => {
            "parallel: two 1280x720 cameras, 12 cm baseline, parallel axes, tuned R_vl = Ry(13.9 deg)"
        }
        _ => "",
    }
}

/// A built-in rig (`o`, `a`, `tripod`, see [`rigs::builtin`]), an imported calibration or a
/// rig file, with its name: the forms of [`crate::FORMS`].
///
/// A built-in name wins over a file of the same name; write `./o` for such a file. A path ending
/// in `.yaml`, `.yml` or `.xml`, `opencv:INTRINSICS,EXTRINSICS` and `ros:LEFT.yaml,RIGHT.yaml`
/// are calibrations, read in metres ([`Calibration::from_spec`], [`Calibration::load`]); any
/// other path is a TOML rig file ([`load_rig_document`]), which may import a calibration with
/// its `[calibration]` table.
pub fn resolve_rig_document(name_or_path: &str) -> Result<RigDocument> {
    if let Some(setup) = rigs::builtin(name_or_path) {
        return Ok(RigDocument {
            name: name_or_path.to_owned(),
            description: builtin_description(name_or_path).to_owned(),
            setup,
            workspace: None,
            virtual_camera: VirtualCameraSource::Default,
        });
    }
    if let Some(calibration) = Calibration::from_spec(name_or_path) {
        return calibration?.load();
    }
    let path = Path::new(name_or_path);
    if !path.exists() && path.extension().is_none() && path.components().count() == 1 {
        return Err(Error::UnknownRig {
            name: name_or_path.to_owned(),
        });
    }
    load_rig_document(path)
}

/// A built-in rig (`o`, `a`, `tripod`) or a rig file; see [`resolve_rig_document`].
pub fn resolve_rig(name_or_path: &str) -> Result<RigSetup> {
    resolve_rig_document(name_or_path).map(|d| d.setup)
}

/// A TOML basic string (quoted, with escapes).
pub(crate) fn toml_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            '\r' => out.push_str("\\r"),
            c if c.is_control() => {
                let _ = write!(out, "\\u{:04X}", u32::from(c));
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// `f64` in TOML: shortest round-trip representation, always with a decimal point or exponent.
fn num(x: f64) -> String {
    format!("{x:?}")
}

fn vec_toml(v: &Vec3) -> String {
    format!("[{}, {}, {}]", num(v.x), num(v.y), num(v.z))
}

fn mat_toml(m: &Mat3) -> String {
    let row = |i: usize| {
        format!(
            "[{}, {}, {}]",
            num(m[(i, 0)]),
            num(m[(i, 1)]),
            num(m[(i, 2)])
        )
    };
    format!("[{}, {}, {}]", row(0), row(1), row(2))
}

fn camera_toml(out: &mut String, section: &str, c: &Camera) {
    let k = &c.intrinsics;
    let d = &c.distortion;
    let _ = writeln!(out, "[{section}]");
    let _ = writeln!(out, "image_size = [{}, {}]", c.width, c.height);
    let _ = writeln!(
        out,
        "intrinsics = {{ fx = {}, fy = {}, cx = {}, cy = {}, skew = {} }}",
        num(k.fx),
        num(k.fy),
        num(k.cx),
        num(k.cy),
        num(k.skew)
    );
    let _ = writeln!(
        out,
        "distortion = {{ k1 = {}, k2 = {}, p1 = {}, p2 = {}, k3 = {} }}",
        num(d.k1),
        num(d.k2),
        num(d.p1),
        num(d.p2),
        num(d.k3)
    );
    out.push('\n');
}

/// Writes a set-up as a rig file in the poses form (`kind = "poses"`, rotations as matrices,
/// every number in its shortest round-trip form), so that [`parse_rig`] gives it back exactly.
pub fn rig_to_toml(setup: &RigSetup, name: &str) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# Stereo rig file (vcc-rig rig-file format), generated."
    );
    let _ = writeln!(out, "name = {}", toml_string(name));
    let _ = writeln!(
        out,
        "description = {}",
        toml_string("written by vcc_rig::file::rig_to_toml")
    );
    out.push('\n');
    camera_toml(&mut out, "left", &setup.rig.left);
    camera_toml(&mut out, "right", &setup.rig.right);
    let _ = writeln!(out, "[extrinsics]\nkind = \"poses\"\n");
    for (section, c) in [("left", &setup.rig.left), ("right", &setup.rig.right)] {
        let _ = writeln!(out, "[extrinsics.{section}]");
        let _ = writeln!(out, "centre = {}", vec_toml(&c.centre));
        let _ = writeln!(out, "R_c0 = {}\n", mat_toml(&c.r_c0));
    }
    let _ = writeln!(out, "[virtual_camera]");
    let _ = writeln!(out, "R_vl = {}\n", mat_toml(&setup.r_vl));
    let _ = writeln!(out, "[world]");
    let _ = writeln!(out, "R_0W = {}", mat_toml(&setup.world.r));
    let _ = writeln!(out, "t_0W = {}", vec_toml(&setup.world.t));
    out
}

fn toml_array(v: &[f64]) -> toml_edit::Item {
    toml_edit::value(v.iter().copied().collect::<toml_edit::Array>())
}

/// The text of a rig file with its virtual camera set to `R_vl = Rz(phi) Ry(theta) Rz(psi)`
/// (`zyz_deg = [phi, theta, psi]`, deg) and, if `workspace` is given, its `[workspace]` table set
/// to that box (`centre`, `half_size`, m, frame 0). Every other key, comment and the layout of
/// `text` are kept. `comment` lines (without `#`) are written above the new `[virtual_camera]`.
/// The result is parsed again and must give that rotation.
///
/// Errors: [`Error::Toml`]-like errors if `text` is not TOML ([`Error::Syntax`]) and any error of
/// [`parse_rig_document`] on the result.
pub fn with_virtual_camera(
    text: &str,
    zyz_deg: [f64; 3],
    workspace: Option<&WorkspaceBox>,
    comment: &[String],
) -> Result<String> {
    let mut doc: toml_edit::DocumentMut =
        text.parse()
            .map_err(|e: toml_edit::TomlError| Error::Syntax {
                format: "TOML",
                message: e.to_string(),
            })?;
    doc.remove("virtual_camera");
    let mut t = toml_edit::Table::new();
    t["zyz_deg"] = toml_array(&zyz_deg);
    let mut prefix = String::from("\n");
    for line in comment {
        prefix.push_str("# ");
        prefix.push_str(line);
        prefix.push('\n');
    }
    t.decor_mut().set_prefix(prefix);
    doc.insert("virtual_camera", toml_edit::Item::Table(t));
    if let Some(b) = workspace {
        doc.remove("workspace");
        let mut w = toml_edit::Table::new();
        w["centre"] = toml_array(b.centre.as_slice());
        w["half_size"] = toml_array(b.half.as_slice());
        w.decor_mut()
            .set_prefix("\n# The box (m, frame 0) the virtual camera was tuned over.\n");
        doc.insert("workspace", toml_edit::Item::Table(w));
    }
    let out = doc.to_string();
    let parsed = parse_rig_document(&out)?;
    let want = zyz("virtual_camera.zyz_deg", &zyz_deg)?;
    if parsed.setup.r_vl != want {
        return Err(Error::invalid(
            "virtual_camera",
            "the rewritten file does not give the tuned rotation",
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
name = "test"
description = "a side-by-side pair"

[left]
image_size = [640, 480]
intrinsics = { fx = 600, fy = 600, cx = 320, cy = 240 }

[right]
image_size = [640, 480]
intrinsics = { fx = 600.0, fy = 600.0, cx = 320.0, cy = 240.0, skew = 0.0 }
distortion = { k1 = -0.1 }

[extrinsics]
kind = "poses"
left = { centre = [0, 0, 0], zyz_deg = [0, 0, 0] }
right = { centre = [0.3, 0, 0], R_c0 = [[1, 0, 0], [0, 1, 0], [0, 0, 1]] }
"#;

    fn err(text: &str) -> String {
        match parse_rig(text) {
            Ok(_) => panic!("expected an error for\n{text}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn parses_a_minimal_file_with_defaults() {
        let d = parse_rig_document(GOOD).unwrap();
        assert_eq!(d.name, "test");
        assert_eq!(d.setup.r_vl, default_virtual_rotation());
        assert_eq!(d.setup.world, Pose::IDENTITY);
        assert_eq!(d.setup.rig.right.distortion.k1, -0.1);
        assert_eq!(d.setup.rig.left.distortion, Distortion::NONE);
        assert_eq!(d.setup.rig.right.centre, Vec3::new(0.3, 0.0, 0.0));
    }

    #[test]
    fn round_trips_through_rig_to_toml() {
        let s = parse_rig(GOOD).unwrap();
        let text = rig_to_toml(&s, "with \"quotes\"");
        let d = parse_rig_document(&text).unwrap();
        assert_eq!(d.setup, s);
        assert_eq!(d.name, "with \"quotes\"");
    }

    #[test]
    fn opencv_form_matches_the_convention() {
        let text = GOOD.replace(
            "kind = \"poses\"\nleft = { centre = [0, 0, 0], zyz_deg = [0, 0, 0] }\nright = { \
             centre = [0.3, 0, 0], R_c0 = [[1, 0, 0], [0, 1, 0], [0, 0, 1]] }",
            "kind = \"opencv\"\nR = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\nT = [-0.3, 0, 0]\n\
             left = { centre = [0, 0, -1], zyz_deg = [0, 0, 0] }",
        );
        assert!(text.contains("opencv"));
        let s = parse_rig(&text).unwrap();
        assert!((s.rig.right.centre - Vec3::new(0.3, 0.0, -1.0)).norm() < 1e-15);
        let (r, t) = s.rig.to_opencv();
        assert!((r - Mat3::identity()).abs().max() < 1e-15);
        assert!((t - Vec3::new(-0.3, 0.0, 0.0)).norm() < 1e-15);
    }

    #[test]
    fn bad_values_name_the_field() {
        let e = err(&GOOD.replace("intrinsics = { fx = 600.0", "intrinsics = { fx = -3.0"));
        assert!(
            e.contains("right.intrinsics.fx: must be > 0, got -3"),
            "{e}"
        );
        let e = err(&GOOD.replace("cy = 240 }", "cy = nan }"));
        assert!(e.contains("left.intrinsics.cy: must be finite"), "{e}");
        let e = err(&GOOD.replace(
            "[640, 480]\nintrinsics = { fx = 600,",
            "[0, 480]\nintrinsics = { fx = 600,",
        ));
        assert!(e.contains("left.image_size"), "{e}");
        let e = err(&GOOD.replace("[0, 1, 0], [0, 0, 1]] }", "[0, 1, 0.01], [0, 0, 1]] }"));
        assert!(
            e.contains("extrinsics.right.R_c0: not an orthonormal matrix"),
            "{e}"
        );
        let e = err(&GOOD.replace("[0, 1, 0], [0, 0, 1]] }", "[0, 1, 0], [0, 0, -1]] }"));
        assert!(e.contains("extrinsics.right.R_c0: determinant"), "{e}");
        let e = err(&GOOD.replace(
            "zyz_deg = [0, 0, 0] }",
            "zyz_deg = [0, 0, 0], look_at = [0, 0, 1] }",
        ));
        assert!(
            e.contains("extrinsics.left: give exactly one rotation"),
            "{e}"
        );
        let e = err(&GOOD.replace(
            "zyz_deg = [0, 0, 0] }",
            "zyz_deg = [0, 0, 0], roll_deg = 3 }",
        ));
        assert!(e.contains("extrinsics.left.roll_deg"), "{e}");
        let e = err(&GOOD.replace("kind = \"poses\"", "kind = \"poses\"\nT = [1, 2, 3]"));
        assert!(e.contains("extrinsics.T: not allowed"), "{e}");
        let e = err(&GOOD.replace("name = \"test\"", "name = \" \""));
        assert!(e.starts_with("name:"), "{e}");
        let e = err(&format!(
            "{GOOD}\n[world]\nzyz_deg = [0, 0, 0]\nR_0W = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n"
        ));
        assert!(e.contains("world: give either R_0W or zyz_deg"), "{e}");
        let e = err(&format!(
            "{GOOD}\n[virtual_camera]\nR_vl = [[2, 0, 0], [0, 1, 0], [0, 0, 1]]\n"
        ));
        assert!(e.contains("virtual_camera.R_vl: not an orthonormal"), "{e}");
    }

    #[test]
    fn schema_errors_come_from_toml_with_the_key() {
        let e = err(&GOOD.replace("skew = 0.0", "skew = 0.0, fz = 1.0"));
        assert!(e.contains("fz"), "{e}");
        let e = err(&GOOD.replace("fx = 600, ", ""));
        assert!(e.contains("missing field `fx`"), "{e}");
        let e = err(&GOOD.replace("kind = \"poses\"", "kind = \"euler\""));
        assert!(e.contains("euler"), "{e}");
        let e = err("name = ");
        assert!(e.contains("line 1"), "{e}");
    }

    #[test]
    fn degenerate_and_coincident_rigs_are_refused() {
        let e = err(&GOOD.replace("centre = [0.3, 0, 0]", "centre = [0, 0.3, 0]"));
        assert!(e.starts_with("extrinsics: degenerate rig"), "{e}");
        let e = err(&GOOD.replace("centre = [0.3, 0, 0]", "centre = [0.0001, 0, 0]"));
        assert!(
            e.starts_with(
                "extrinsics.right.centre: baseline |c_r - c_l| = 0.0001 m is implausible"
            ),
            "{e}"
        );
        // the same baseline declared in cm is 1 mm: plausible, and the rig is built
        let s = parse_rig(
            &GOOD
                .replace("centre = [0.3, 0, 0]", "centre = [0.1, 0, 0]")
                .replace("kind = \"poses\"", "kind = \"poses\"\nunits = \"cm\""),
        )
        .unwrap();
        assert!((s.rig.right.centre - Vec3::new(1e-3, 0.0, 0.0)).norm() < 1e-15);
    }

    #[test]
    fn workspace_tables_parse_in_both_forms_and_bad_ones_name_the_field() {
        let d = parse_rig_document(GOOD).unwrap();
        assert_eq!(d.workspace, None);
        assert_eq!(d.virtual_camera, VirtualCameraSource::Default);
        let d = parse_rig_document(&format!(
            "{GOOD}\n[workspace]\ncentre = [0.1, 0, 1.5]\nhalf_size = [0.2, 0.1, 0.3]\n"
        ))
        .unwrap();
        let b = d.workspace.unwrap();
        assert_eq!(b.centre, Vec3::new(0.1, 0.0, 1.5));
        assert_eq!(b.half, Vec3::new(0.2, 0.1, 0.3));
        let d = parse_rig_document(&format!(
            "{GOOD}\n[workspace]\nmin = [-0.1, -0.1, 1.2]\nmax = [0.3, 0.1, 1.8]\n"
        ))
        .unwrap();
        let b = d.workspace.unwrap();
        assert!((b.centre - Vec3::new(0.1, 0.0, 1.5)).norm() < 1e-15);
        assert!((b.half - Vec3::new(0.2, 0.1, 0.3)).norm() < 1e-15);
        let e = err(&format!(
            "{GOOD}\n[workspace]\ncentre = [0, 0, 1]\nhalf_size = [0.1, 0, 0.1]\n"
        ));
        assert!(
            e.starts_with("workspace.half_size: every half-width"),
            "{e}"
        );
        let e = err(&format!(
            "{GOOD}\n[workspace]\nmin = [0, 0, 1]\nmax = [0.1, 0.1, 1]\n"
        ));
        assert!(e.starts_with("workspace.max: must exceed"), "{e}");
        let e = err(&format!(
            "{GOOD}\n[workspace]\ncentre = [0, 0, 1]\nmax = [0.1, 0.1, 1]\n"
        ));
        assert!(e.starts_with("workspace: give either"), "{e}");
    }

    #[test]
    fn virtual_camera_auto_is_tuned_at_load_and_bad_values_are_named() {
        let auto = GOOD.replacen(
            "description = \"a side-by-side pair\"",
            "description = \"a side-by-side pair\"\nvirtual_camera = \"auto\"",
            1,
        );
        let d = parse_rig_document(&auto).unwrap();
        assert_eq!(d.virtual_camera, VirtualCameraSource::Auto);
        let (b, _) = crate::tune::default_workspace(&d.name, &d.setup);
        let t = crate::tune::tune(
            &d.setup.rig,
            &default_virtual_rotation(),
            &b,
            crate::tune::DEFAULT_MARGIN,
        )
        .unwrap();
        assert_eq!(d.setup.r_vl, t.r_vl);
        assert_ne!(d.setup.r_vl, default_virtual_rotation());
        let e = err(&auto.replace("\"auto\"", "\"automatic\""));
        assert!(e.starts_with("virtual_camera: must be a table"), "{e}");
        let e = err(&format!("{GOOD}\n[virtual_camera]\nzyz = [0, 0, 0]\n"));
        assert!(e.starts_with("virtual_camera: unknown field `zyz`"), "{e}");
    }

    #[test]
    fn with_virtual_camera_replaces_only_that_entry_and_keeps_comments() {
        let text = GOOD
            .replacen(
                "description = \"a side-by-side pair\"",
                "description = \"a side-by-side pair\"\nvirtual_camera = \"auto\"",
                1,
            )
            .replace("[right]", "# the right camera, as calibrated\n[right]");
        let out = with_virtual_camera(
            &text,
            [1.5, 12.25, -3.0],
            None,
            &["tuned for a test".to_owned()],
        )
        .unwrap();
        assert!(
            out.contains("# the right camera, as calibrated\n[right]"),
            "{out}"
        );
        assert!(
            out.contains("# tuned for a test\n[virtual_camera]\nzyz_deg = [1.5, 12.25, -3.0]"),
            "{out}"
        );
        assert!(!out.contains("auto"), "{out}");
        let d = parse_rig_document(&out).unwrap();
        let want = rotation_from_zyz(&Vec3::new(1.5, 12.25, -3.0).map(f64::to_radians));
        assert_eq!(d.setup.r_vl, want);
        assert_eq!(d.virtual_camera, VirtualCameraSource::File);
        let base = parse_rig_document(GOOD).unwrap();
        assert_eq!(d.setup.rig, base.setup.rig);
        assert_eq!(d.setup.world, base.setup.world);
        assert_eq!(d.workspace, None);
        // A second rewrite replaces the table, and a box is written when given.
        let b = WorkspaceBox {
            centre: Vec3::new(0.0, 0.0, 1.0),
            half: Vec3::new(0.1, 0.2, 0.3),
        };
        let out2 = with_virtual_camera(&out, [0.0, 10.0, 0.0], Some(&b), &[]).unwrap();
        assert_eq!(out2.matches("[virtual_camera]").count(), 1, "{out2}");
        let d2 = parse_rig_document(&out2).unwrap();
        assert_eq!(d2.workspace, Some(b));
        // A rig the rewrite would break is refused.
        let e = with_virtual_camera(
            &GOOD.replace("centre = [0.3, 0, 0]", "centre = [0, 0.3, 0]"),
            [0.0, 0.0, 0.0],
            None,
            &[],
        )
        .unwrap_err();
        assert!(e.to_string().contains("degenerate"), "{e}");
    }

    #[test]
    fn resolves_builtins_files_and_unknown_names() {
        for n in rigs::BUILTIN_NAMES {
            assert_eq!(resolve_rig(n).unwrap(), rigs::builtin(n).unwrap());
        }
        let e = resolve_rig("nonesuch").unwrap_err();
        assert!(matches!(e, Error::UnknownRig { .. }), "{e}");
        assert!(e.to_string().contains("o, a, tripod"), "{e}");
        let e = resolve_rig("/no/such/dir/rig.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("/no/such/dir/rig.toml"), "{e}");
    }
}
