//! # vcc-arm
//!
//! The user's arm from the files they have, turned once at start-up into vcc-core's fixed-size,
//! allocation-free [`Chain`]:
//!
//! * [`urdf`]: URDF (parsed by the `urdf-rs` crate), the serial chain from the root link to a
//!   named tip link — revolute, continuous and prismatic joints, fixed joints folded in, joint
//!   limits (position, velocity, effort), `<dynamics>` damping/friction and link inertials.
//! * [`dh`]: DH tables in TOML, standard or modified convention.
//! * [`serial`]: the file-independent form both produce and its conversion to the core chain.
//! * [`export`]: a [`Serial`] arm written back as URDF (DH tables for URDF-only programs).
//! * [`mount`]: the marker (side length, ArUco id) and the flange-to-marker transform.
//! * [`limits`]: joint limits from the model, which a configuration may tighten but not loosen.
//!
//! `std` only at this edge; depends on vcc-core, urdf-rs, serde/toml, nothing else. Units: m, rad,
//! kg, s, N, N m; frames as in vcc-core's `robot` module (base frame b is the URDF root link).

pub mod dh;
pub mod error;
pub mod export;
pub mod limits;
pub mod mount;
pub mod serial;
pub mod urdf;

pub use error::{Error, Result};
pub use serial::{Body, Converted, ConvertedN, Serial, SerialJoint};

use std::path::Path;
use vcc_core::pose::Pose;
use vcc_core::robot::{Chain, JOINTS, JointVec};

/// A loaded `N`-joint arm: the core chain plus what the file said about it. [`ArmModel`] is the
/// 6-joint one (the controllers and processes); `ArmModelN<7>` loads the Franka Panda.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmModelN<const N: usize> {
    /// The arm's name (URDF `robot name`, or the DH table's `name`).
    pub name: String,
    /// The core chain (base frame b = the file's base link; flange {N} = the tip link).
    pub chain: Chain<N>,
    /// The joint names, base to tip.
    pub joint_names: Vec<String>,
    /// The base link's name.
    pub base_link: String,
    /// The tip link's name.
    pub tip_link: String,
    /// `T_{L_i {i}}`: each moving link's file frame to the core frame {i}.
    pub link_to_core: [Pose; N],
    /// Reflected rotor inertia per joint, kg m^2 (not in URDF: see [`default_armature`]).
    pub armature: JointVec<N>,
}

/// A loaded 6-joint arm (the UR5, the UR10e, any 6-joint URDF or DH table).
pub type ArmModel = ArmModelN<JOINTS>;

/// The armature assumed when a file gives none: `0.002 s^2 x` the joint's effort limit (kg m^2
/// per N m), the ratio of the UR5's assumed values (`vcc_core::robot::ur5::ARMATURE`: 0.30 for
/// 150 N m, 0.05 for 28 N m). An assumption, stated so: URDF has no armature.
pub fn default_armature<const N: usize>(chain: &Chain<N>) -> JointVec<N> {
    chain.limits().torque * 0.002
}

/// Tip links tried, in order, when none is named: `flange`, `tool0`, then the single leaf link.
pub const DEFAULT_TIPS: [&str; 2] = ["flange", "tool0"];

impl<const N: usize> ArmModelN<N> {
    /// Builds the model from a [`Serial`] (named `name`); [`Error::JointCount`] unless it has
    /// `N` movable joints.
    pub fn from_serial(name: &str, s: &Serial) -> Result<Self> {
        let c = s.to_chain_n::<N>()?;
        Ok(Self::assemble(name, s, c))
    }

    fn assemble(name: &str, s: &Serial, c: ConvertedN<N>) -> Self {
        let armature = default_armature(&c.chain);
        Self {
            name: name.into(),
            chain: c.chain,
            joint_names: s.joints.iter().map(|j| j.name.clone()).collect(),
            base_link: s.base.clone(),
            tip_link: s.tip.clone(),
            link_to_core: c.link_to_core,
            armature,
        }
    }

    /// Reads a URDF text; `tip` names the tip link (default: [`DEFAULT_TIPS`], then the single
    /// leaf link).
    pub fn from_urdf_str(text: &str, tip: Option<&str>) -> Result<Self> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| Error::Urdf(e.to_string()))?;
        let tip = match tip {
            Some(t) => t.to_string(),
            None => default_tip(&robot)?,
        };
        let s = urdf::from_robot(&robot, &tip)?;
        Self::from_serial(&robot.name, &s)
    }

    /// Reads `path` as a URDF (any extension; `tip` as in [`ArmModelN::from_urdf_str`]).
    pub fn load_urdf(path: &Path, tip: Option<&str>) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        Self::from_urdf_str(&text, tip)
    }
}

impl<const N: usize> ArmModelN<N> {
    /// Reads a DH table in TOML ([`dh`]) of `N` rows ([`Error::JointCount`] otherwise).
    pub fn from_dh_str(text: &str) -> Result<Self> {
        let t = dh::DhTable::from_toml(text)?;
        let s = t.to_serial()?;
        let c = t.to_chain_n::<N>()?;
        Ok(Self::assemble(&t.name, &s, c))
    }

    /// Reads `path`: `.toml` as a DH table ([`ArmModelN::from_dh_str`], `tip` unused), anything
    /// else as URDF ([`ArmModelN::from_urdf_str`]).
    pub fn load(path: &Path, tip: Option<&str>) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        match path.extension().and_then(|e| e.to_str()) {
            Some("toml") => Self::from_dh_str(&text),
            _ => Self::from_urdf_str(&text, tip),
        }
    }
}

/// The default tip of a URDF (see [`ArmModel::from_urdf_str`]).
fn default_tip(robot: &urdf_rs::Robot) -> Result<String> {
    for t in DEFAULT_TIPS {
        if robot.links.iter().any(|l| l.name == t) {
            return Ok(t.into());
        }
    }
    let leaves: Vec<&str> = robot
        .links
        .iter()
        .map(|l| l.name.as_str())
        .filter(|n| !robot.joints.iter().any(|j| j.parent.link == *n))
        .collect();
    match leaves.as_slice() {
        [one] => Ok((*one).into()),
        _ => Err(Error::MissingTip {
            tip: "(none named)".into(),
            known: format!(
                "no `flange` or `tool0`, and the leaves are: {}",
                leaves.join(", ")
            ),
        }),
    }
}
