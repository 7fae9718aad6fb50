//! The rig, the robot base and the goal of a configuration, resolved in one place ([`resolve`])
//! for every process that takes a vcc-rt configuration file: `vcc-rt` / `vcc rt`,
//! `vcc sim-robot --config`, `vcc sim-camera --config` and `vcc demo`, so that all of them use
//! the same rig and place the robot identically.
//!
//! * **Rig**: the `rig` key, a built-in name or a file (rig TOML, OpenCV YAML, `ros:LEFT,RIGHT`),
//!   relative paths against the configuration file's directory ([`rig_spec`]).
//! * **Base** `T_0b` (frame 0, m): `robot.base = "auto"` is
//!   [`vcc_core::robot::placement::auto_placement`] with this configuration's goal: the rig's
//!   workspace centre if the marker is in view and valid there at the start, at the goal and on
//!   the way, else the first such start on and around the rig's viewing direction between 0.3 and
//!   3 m ([`ConfigError::NoPlacement`] names what failed where if there is none). For the built-in
//!   rigs `o`, `a`, `tripod` this is their workspace centre, the same base as before.
//!   `robot.base = "explicit"` is `base_position` + `base_rotvec_deg`.
//! * **Start**: the marker pose (frame 0) with the arm at [`Q_START`], where the simulated arm
//!   starts.
//! * **Goal**: `[goal]` relative to the marker at `robot.q_ref` ([`crate::controller::goal`]), its
//!   desired corner view and its visual reference.
//!
//! [`effective_toml`] writes a configuration with the rig as an absolute path and the base
//! explicit: what `vcc demo` passes to its three processes.

use std::path::{Path, PathBuf};

use vcc_core::control::{ChainOptions, MarkerMount, VisualChain, VisualReference};
use vcc_core::marker::SquareMarker;
use vcc_core::pose::Pose;
use vcc_core::robot::Chain;
use vcc_core::robot::placement::{
    AutoOptions, Q_START, RelativeGoal, Search, Verdict, auto_placement, check_motion,
};
use vcc_core::so3::{exp, log};
use vcc_core::vcc::VccModel;
use vcc_core::{Vec3, Vec6};
use vcc_rig::{RigDocument, resolve_rig_document};

use crate::config::{BaseMode, Config, ConfigError};
use crate::controller::{Goal, goal};

/// How the base was obtained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BaseSource {
    /// `robot.base = "auto"`: where the placement search found the start.
    Auto {
        /// Distance of the marker start from the midpoint of the camera centres along the rig's
        /// viewing direction, m.
        distance: f64,
        /// True if it is the rig's workspace centre, false if found by the scan.
        preferred: bool,
    },
    /// `robot.base = "explicit"`.
    Explicit,
}

/// A resolved configuration: the rig, the base, the start and the goal.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The rig as written into another configuration file: a built-in name, or the file's
    /// absolute path (`ros:LEFT,RIGHT` with both made absolute).
    pub rig_spec: String,
    /// The rig.
    pub rig: RigDocument,
    /// The base pose `T_0b` (frame 0).
    pub base: Pose,
    /// Where the base came from.
    pub source: BaseSource,
    /// The marker on the flange (`[marker]` mount_xyz_m / mount_rpy_rad).
    pub mount: MarkerMount,
    /// The flange marker's square (`[marker] side_m`).
    pub marker: SquareMarker,
    /// The flange marker's ArUco id (`[marker] aruco_id`).
    pub aruco_id: u32,
    /// The marker's pose (frame 0) with the arm at [`Q_START`] on this base (for an automatic
    /// base exactly the pose the search chose, [`vcc_core::robot::placement::facing_pose`]).
    pub start: Pose,
    /// The controller's visual chain (this rig, the arm model, this base and mount).
    pub chain: VisualChain,
    /// The arm model (`robot.model`, default the built-in UR5 with its assumed armature).
    pub arm: vcc_arm::ArmModel,
    /// `robot.model` as an absolute path (`None`: the built-in UR5).
    pub arm_spec: Option<String>,
    /// The goal marker pose (frame 0).
    pub goal: Pose,
    /// The goal's visual reference (`None` if the VCC model cannot see the goal; only the
    /// classical law can servo there).
    pub reference: Option<VisualReference>,
    /// The goal as the controller takes it (pose, desired corner view, reference).
    pub goal_view: Goal,
    /// The check of the motion from [`Setup::start`] to [`Setup::goal`]
    /// ([`vcc_core::robot::placement::check_motion`]): always accepted for an automatic base;
    /// for an explicit base a refusal is reported by [`Setup::warnings`], not an error.
    pub motion: Verdict,
}

/// The arm of `robot.model` (resolved against `config_dir`, else the working directory) and its
/// absolute path, or the built-in UR5 (armature `vcc_core::robot::ur5::ARMATURE`).
fn arm_model(
    cfg: &Config,
    config_dir: &Path,
) -> Result<(vcc_arm::ArmModel, Option<String>), ConfigError> {
    let Some(m) = &cfg.robot.model else {
        let chain = Chain::ur5();
        return Ok((
            vcc_arm::ArmModel {
                name: "ur5".to_owned(),
                chain,
                joint_names: Vec::new(),
                base_link: "base".to_owned(),
                tip_link: "flange".to_owned(),
                link_to_core: [Pose::IDENTITY; 6],
                armature: Vec6::from(vcc_core::robot::ur5::ARMATURE),
            },
            None,
        ));
    };
    let p = Path::new(m);
    let cand = config_dir.join(p);
    let path = if p.is_absolute() || !cand.exists() {
        p.to_path_buf()
    } else {
        cand
    };
    let path = std::fs::canonicalize(&path).unwrap_or(path);
    let arm = vcc_arm::ArmModel::load(&path, cfg.robot.tip.as_deref())
        .map_err(|e| setup_error("robot.model", e))?;
    Ok((arm, Some(path.display().to_string())))
}

/// The rig `rig` of a configuration in the directory `config_dir`, as an absolute path when it is
/// a file: built-in names and absolute paths unchanged; a relative path against `config_dir`
/// (else against the working directory) if the file exists there; for `ros:LEFT,RIGHT` and
/// `opencv:INTRINSICS,EXTRINSICS` each of the two. A file found nowhere is returned unchanged (the rig loader then names it).
pub fn rig_spec(config_dir: &Path, rig: &str) -> String {
    for prefix in ["ros:", "opencv:"] {
        if let Some((a, b)) = rig.strip_prefix(prefix).and_then(|p| p.split_once(',')) {
            return format!(
                "{prefix}{},{}",
                rig_spec(config_dir, a.trim()),
                rig_spec(config_dir, b.trim())
            );
        }
    }
    if vcc_core::rigs::builtin(rig).is_some() || Path::new(rig).is_absolute() {
        return rig.to_owned();
    }
    let candidate = config_dir.join(rig);
    let found = if candidate.exists() {
        candidate
    } else {
        PathBuf::from(rig)
    };
    if found.exists() {
        std::path::absolute(&found)
            .unwrap_or(found)
            .display()
            .to_string()
    } else {
        rig.to_owned()
    }
}

/// The directory against which a configuration file's relative paths are resolved.
pub fn config_dir(config_path: &Path) -> &Path {
    config_path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

fn setup_error(field: &'static str, error: impl std::fmt::Display) -> ConfigError {
    ConfigError::Setup {
        field,
        error: error.to_string(),
    }
}

/// The goal of `cfg` as the placement search takes it.
pub fn relative_goal(cfg: &Config) -> RelativeGoal {
    RelativeGoal {
        q_ref: Vec6::from(cfg.robot.q_ref),
        offset: Vec3::from(cfg.goal.offset_m),
        rotvec: Vec3::from(cfg.goal.rotvec_deg).map(f64::to_radians),
    }
}

/// Resolves the rig, the base, the start and the goal of a validated configuration whose
/// relative paths are relative to `config_dir` (see the module docs).
///
/// Errors ([`ConfigError`], exit code 64 in vcc-rt): [`ConfigError::Setup`] naming `rig`
/// (unreadable or invalid rig), `robot.base_position` (not a pose), `robot` (the visual chain)
/// or `goal` (not in view of the model); [`ConfigError::NoPlacement`] if `robot.base = "auto"`
/// finds no placement.
pub fn resolve(cfg: &Config, config_dir: &Path) -> Result<Setup, ConfigError> {
    let (arm, arm_spec) = arm_model(cfg, config_dir)?;
    let spec = rig_spec(config_dir, &cfg.rig.0);
    let rig = resolve_rig_document(&spec).map_err(|e| setup_error("rig", e))?;
    let setup = rig.setup;
    let mount = cfg.marker.mount();
    let marker = cfg.marker.marker();
    let (base, found) = match cfg.robot.base {
        BaseMode::Auto => {
            match auto_placement(
                &rig.name,
                &setup,
                &marker,
                &mount,
                &relative_goal(cfg),
                &AutoOptions {
                    arm: arm.chain,
                    ..AutoOptions::default()
                },
            )
            .map_err(|e| setup_error("robot.base", format!("{e} (rig `{}`)", rig.name)))?
            {
                Search::Found(p) => (p.base, Some(p)),
                Search::NotFound(report) => {
                    return Err(ConfigError::NoPlacement {
                        rig: rig.name.clone(),
                        report,
                    });
                }
            }
        }
        BaseMode::Explicit => {
            let rv = Vec3::from(cfg.robot.base_rotvec_deg).map(f64::to_radians);
            let base = Pose::new(exp(&rv), Vec3::from(cfg.robot.base_position))
                .map_err(|e| setup_error("robot.base_position", e))?;
            (base, None)
        }
    };
    // The exact cond(J_X) only where a decision needs it: at or above the supervisor's lowest
    // threshold (cond_exit < cond_enter); below it the Frobenius bound decides the same.
    let model = VccModel::from_setup(&setup)
        .and_then(|m| m.with_cond_exact_above(cfg.safety.cond_exit))
        .map_err(|e| setup_error("rig", e))?;
    // the configured limits may tighten the arm model's, never loosen them
    cfg.limits.check_within_model(&arm.chain)?;
    let chain = VisualChain::new(model, arm.chain, base, mount, ChainOptions::default())
        .map_err(|e| setup_error("robot", e))?;
    // The auto start is the facing pose itself (exactly, as before the search); an explicit
    // base's start is where its arm puts the marker.
    let start = match &found {
        Some(p) => p.start,
        None => chain
            .marker_pose(&Vec6::from(Q_START))
            .map_err(|e| setup_error("robot", e))?,
    };
    let goal_view = goal(cfg, &chain)
        .map_err(|e| setup_error("goal", format!("not reachable in view: {e}")))?;
    if cfg.controller.kind.uses_vcc()
        && let Some(e) = goal_view.vcc_error
    {
        return Err(setup_error(
            "goal",
            format!(
                "not valid for the VCC model on rig `{}` ({e}): controller.kind = \"{}\" needs \
                 it; use controller.kind = \"classical\", another goal, or tune the virtual \
                 camera (vcc rig tune)",
                rig.name,
                cfg.controller.kind.name()
            ),
        ));
    }
    let (goal_pose, reference) = (goal_view.pose, goal_view.reference);
    let (source, motion) = match found {
        Some(p) => (
            BaseSource::Auto {
                distance: p.distance,
                preferred: p.preferred,
            },
            Verdict::Accepted(p.check),
        ),
        None => (
            BaseSource::Explicit,
            check_motion(
                chain.model(),
                &marker,
                &start,
                &goal_pose,
                &AutoOptions::default(),
            ),
        ),
    };
    Ok(Setup {
        rig_spec: spec,
        rig,
        base,
        source,
        mount,
        marker,
        aruco_id: cfg.marker.aruco_id,
        start,
        chain,
        arm,
        arm_spec,
        goal: goal_pose,
        reference,
        goal_view,
        motion,
    })
}

fn v3(v: &Vec3) -> String {
    format!("({:.4}, {:.4}, {:.4})", v.x, v.y, v.z)
}

impl Setup {
    /// One line on the base: where it is, how it was found and what the check measured.
    pub fn base_summary(&self) -> String {
        let how = match self.source {
            BaseSource::Auto {
                distance,
                preferred,
            } => format!(
                "auto ({}, marker start {distance:.2} m from the cameras)",
                if preferred {
                    "the rig's workspace centre"
                } else {
                    "found by the scan"
                },
            ),
            BaseSource::Explicit => "explicit".to_owned(),
        };
        let check = match self.motion {
            Verdict::Accepted(c) => format!(
                "start to goal in view: cond(J_X) <= {:.1}, corners >= {:.0} px from the image borders",
                c.worst_cond, c.min_margin_px
            ),
            Verdict::Refused(r) => format!("NOT fully in view: {r}"),
        };
        format!(
            "base {how} at {} m; marker start at {} m; {check}",
            v3(&self.base.t),
            v3(&self.start.t)
        )
    }

    /// What will not work with this set-up though it is valid: an explicit base whose motion is
    /// not in view, conditioning above `safety.cond_enter` (the supervisor will hold).
    pub fn warnings(&self, cfg: &Config) -> Vec<String> {
        let mut w = Vec::new();
        match self.motion {
            Verdict::Refused(r) => w.push(format!(
                "robot.base = \"explicit\": {r}; the controller will not servo there"
            )),
            Verdict::Accepted(c) if c.worst_cond > cfg.safety.cond_enter => w.push(format!(
                "cond(J_X) reaches {:.0} between the start and the goal, above safety.cond_enter \
                 = {}: the supervisor will hold there (set the rig's [virtual_camera] for this \
                 rig, see configs/parallel-tuned.toml)",
                c.worst_cond, cfg.safety.cond_enter
            )),
            Verdict::Accepted(_) => {}
        }
        w
    }
}

/// The configuration text `text` with `rig` set to [`Setup::rig_spec`] and the base made
/// explicit (`robot.base = "explicit"`, `base_position` in m and `base_rotvec_deg` in deg of
/// [`Setup::base`]); every other key as it was (comments are not kept). Errors:
/// [`ConfigError::Parse`] if `text` is not TOML, [`ConfigError::Setup`] if the base rotation has
/// no logarithm.
pub fn effective_toml(text: &str, setup: &Setup) -> Result<String, ConfigError> {
    effective_toml_of(
        text,
        &setup.rig_spec,
        &setup.base,
        setup.arm_spec.as_deref(),
    )
}

/// [`effective_toml`] from its parts: the rig `rig_spec`, the base `T_0b` and `robot.model`
/// (`None`: left as it is), for a set-up of either joint count.
pub fn effective_toml_of(
    text: &str,
    rig_spec: &str,
    base: &Pose,
    arm_spec: Option<&str>,
) -> Result<String, ConfigError> {
    let mut table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| ConfigError::Parse(e.to_string()))?;
    table.insert("rig".to_owned(), toml::Value::String(rig_spec.to_owned()));
    let robot = table
        .entry("robot")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    let Some(robot) = robot.as_table_mut() else {
        return Err(ConfigError::Parse("robot: must be a table".to_owned()));
    };
    let rotvec = log(&base.r).map_err(|e| setup_error("robot.base_rotvec_deg", e))?;
    let array = |v: Vec3| toml::Value::Array(v.iter().map(|x| toml::Value::Float(*x)).collect());
    robot.insert(
        "base".to_owned(),
        toml::Value::String("explicit".to_owned()),
    );
    robot.insert("base_position".to_owned(), array(base.t));
    if let Some(m) = arm_spec {
        robot.insert("model".to_owned(), toml::Value::String(m.to_owned()));
    }
    robot.insert(
        "base_rotvec_deg".to_owned(),
        array(rotvec.map(f64::to_degrees)),
    );
    toml::to_string(&table).map_err(|e| ConfigError::Parse(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use vcc_core::robot::placement::{Refusal, facing_pose, placement};

    fn cfg(text: &str) -> Config {
        Config::from_toml(text).unwrap()
    }

    #[test]
    fn auto_base_of_the_builtin_rigs_is_the_workspace_centre_placement() {
        // The centres of docs/method.md §9 written out: the base must not move.
        for (name, centre) in [
            ("o", Vec3::zeros()),
            ("a", Vec3::new(0.4, 0.6, 1.25)),
            ("tripod", Vec3::new(0.15, 0.0, 1.5)),
        ] {
            let s = resolve(&cfg(&format!("rig = \"{name}\"\n")), Path::new(".")).unwrap();
            let rig = vcc_core::rigs::builtin(name).unwrap();
            let start = facing_pose(&rig, &centre).unwrap();
            let base = placement(&start, &MarkerMount::default()).unwrap();
            assert_eq!(s.base, base, "{name}");
            assert!(
                matches!(
                    s.source,
                    BaseSource::Auto {
                        preferred: true,
                        ..
                    }
                ),
                "{name}"
            );
            assert_eq!(s.start, start, "{name}");
        }
    }

    #[test]
    fn the_marker_section_sets_the_mount_the_square_and_the_start() {
        let auto = resolve(&cfg("rig = \"o\"\n"), Path::new(".")).unwrap();
        assert_eq!(auto.mount, MarkerMount::default());
        assert_eq!(auto.marker, SquareMarker::default());
        let rv = log(&auto.base.r).unwrap().map(f64::to_degrees);
        let p = auto.base.t;
        let text = format!(
            "rig = \"o\"\n[robot]\nbase = \"explicit\"\nbase_position = [{}, {}, {}]\n\
             base_rotvec_deg = [{}, {}, {}]\n[marker]\nside_m = 0.1\naruco_id = 4\n\
             mount_xyz_m = [0.0, 0.03, 0.09]\nmount_rpy_rad = [3.141592653589793, 0.0, 0.0]\n",
            p.x, p.y, p.z, rv.x, rv.y, rv.z
        );
        let s = resolve(&cfg(&text), Path::new(".")).unwrap();
        assert_eq!(s.marker.half, 0.05);
        assert_eq!(s.aruco_id, 4);
        assert_eq!(s.mount.r_fo, Vec3::new(0.0, 0.03, 0.09));
        // same base and flange: the start moves by the flange-frame offset (0, 0.03, 0.04)
        let flange = s
            .base
            .compose(&s.chain.chain().flange(&Vec6::from(Q_START)).unwrap());
        let d = s.start.t - auto.start.t;
        assert!(
            (d - flange.r * Vec3::new(0.0, 0.03, 0.04)).norm() < 1e-12,
            "{d:?}"
        );
        // the ids DICT_4X4_50 cannot draw, and the target marker's, are refused
        for id in [1, 50] {
            let bad = text.replace("aruco_id = 4", &format!("aruco_id = {id}"));
            let e = Config::from_toml(&bad).unwrap_err();
            assert!(e.to_string().contains("marker.aruco_id"), "{e}");
        }
    }

    #[test]
    fn explicit_base_is_used_and_its_motion_checked() {
        let auto = resolve(&cfg("rig = \"o\"\n"), Path::new(".")).unwrap();
        let rv = log(&auto.base.r).unwrap().map(f64::to_degrees);
        let p = auto.base.t + Vec3::new(0.05, -0.03, 0.04);
        let text = format!(
            "rig = \"o\"\n[robot]\nbase = \"explicit\"\nbase_position = [{}, {}, {}]\n\
             base_rotvec_deg = [{}, {}, {}]\n",
            p.x, p.y, p.z, rv.x, rv.y, rv.z
        );
        let s = resolve(&cfg(&text), Path::new(".")).unwrap();
        assert_eq!(s.source, BaseSource::Explicit);
        assert!((s.base.t - p).norm() < 1e-12);
        // The marker start moves with the base.
        assert!((s.start.t - auto.start.t).norm() > 0.05);
        assert!(matches!(s.motion, Verdict::Accepted(_)), "{:?}", s.motion);
        let moved = |d: Vec3| {
            let q = auto.base.t + d;
            text.replace(
                &format!("base_position = [{}, {}, {}]", p.x, p.y, p.z),
                &format!("base_position = [{}, {}, {}]", q.x, q.y, q.z),
            )
        };
        // Half a metre down: the check reports the marker out of view, the set-up still
        // resolves (the user's choice) with a warning.
        let low = moved(Vec3::new(0.0, 0.5, 0.0));
        let s = resolve(&cfg(&low), Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            matches!(s.motion, Verdict::Refused(Refusal::OutsideImage { .. })),
            "{:?}",
            s.motion
        );
        assert_eq!(s.warnings(&cfg(&low)).len(), 1);
        // Five metres away the goal has no features: an error naming `goal`.
        let far = moved(Vec3::new(5.0, 0.0, 0.0));
        let e = resolve(&cfg(&far), Path::new(".")).unwrap_err();
        assert!(
            matches!(e, ConfigError::Setup { field: "goal", .. }),
            "{e:?}"
        );
    }

    #[test]
    fn effective_toml_round_trips_the_base_and_makes_the_rig_absolute() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        let text = "rig = \"parallel-tuned.toml\"\n[goal]\noffset_m = [0.0, 0.0, 0.05]\n";
        let s = resolve(&cfg(text), &dir).unwrap();
        assert!(Path::new(&s.rig_spec).is_absolute(), "{}", s.rig_spec);
        let eff = effective_toml(text, &s).unwrap();
        let c = cfg(&eff);
        assert_eq!(c.robot.base, BaseMode::Explicit);
        assert_eq!(c.goal.offset_m, [0.0, 0.0, 0.05]);
        // Resolved anywhere (the rig is absolute), the same base and goal.
        let again = resolve(&c, Path::new("/")).unwrap();
        assert!((again.base.t - s.base.t).norm() < 1e-12);
        assert!((again.base.r - s.base.r).abs().max() < 1e-12);
        assert!((again.goal.t - s.goal.t).norm() < 1e-12);
    }

    #[test]
    fn no_automatic_placement_is_a_named_configuration_error() {
        // configs/parallel-tuned.toml with a 5000 px lens (7 deg field of view): the marker and
        // a goal 0.5 m to its side never fit in the images together.
        let dir = std::env::temp_dir().join(format!("vcc-rt-noplace-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let rig = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/parallel-tuned.toml"),
        )
        .unwrap()
        .replace("fx = 914.0, fy = 914.0", "fx = 5000.0, fy = 5000.0");
        std::fs::write(dir.join("narrow.toml"), rig).unwrap();
        let text = "rig = \"narrow.toml\"\n[goal]\noffset_m = [0.5, 0.0, 0.0]\n";
        let e = resolve(&cfg(text), &dir).unwrap_err();
        assert!(matches!(e, ConfigError::NoPlacement { .. }), "{e:?}");
        let msg = e.to_string();
        assert!(
            msg.starts_with("robot.base = \"auto\": no placement"),
            "{msg}"
        );
        assert!(
            msg.contains("at 0.30 m") && msg.contains("at 3.00 m"),
            "{msg}"
        );
        assert!(msg.contains("goal") && msg.contains("image"), "{msg}");
        // Near the start the same rig has a placement.
        let near = "rig = \"narrow.toml\"\n[goal]\noffset_m = [0.01, 0.0, 0.0]\nrotvec_deg = [0.0, 0.0, 1.0]\n";
        assert!(resolve(&cfg(near), &dir).is_ok());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn rig_spec_resolves_against_the_config_dir() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        assert_eq!(rig_spec(&dir, "o"), "o");
        let p = rig_spec(&dir, "parallel.toml");
        assert!(
            Path::new(&p).is_absolute() && p.ends_with("parallel.toml"),
            "{p}"
        );
        let ros = rig_spec(&dir, "ros:o.toml, a.toml");
        assert!(ros.starts_with("ros:/") && ros.contains(",/"), "{ros}");
        assert_eq!(rig_spec(&dir, "no-such.toml"), "no-such.toml");
    }
}

#[cfg(test)]
mod rig_spec_tests {
    use super::rig_spec;
    use std::path::Path;

    #[test]
    fn rig_paths_are_relative_to_the_configuration_file() {
        let dir = std::env::temp_dir().join(format!("vcc-rt-rig-path-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for f in ["rig.toml", "i.yml", "e.xml", "l.yaml", "r.yaml"] {
            std::fs::write(dir.join(f), "").unwrap();
        }
        let config = dir.clone();
        let d = dir.display();
        assert_eq!(rig_spec(&config, "o"), "o");
        assert_eq!(rig_spec(&config, "rig.toml"), format!("{d}/rig.toml"));
        assert_eq!(
            rig_spec(&config, "opencv:i.yml, e.xml"),
            format!("opencv:{d}/i.yml,{d}/e.xml")
        );
        assert_eq!(
            rig_spec(&config, "ros:l.yaml,r.yaml"),
            format!("ros:{d}/l.yaml,{d}/r.yaml")
        );
        // a file found nowhere is left as given (the rig loader then names it)
        assert_eq!(rig_spec(&config, "missing.yml"), "missing.yml");
        assert_eq!(rig_spec(Path::new("."), "/abs/x.yml"), "/abs/x.yml");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
