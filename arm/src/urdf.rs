//! URDF to [`Serial`] (the XML is parsed by the `urdf-rs` crate; this module only walks the tree).
//!
//! The chain is the path from the root link (the one link that is no joint's child) to the named
//! tip link. Fixed joints on the path are folded into the next joint's origin (or the tip pose);
//! links hanging off the path through fixed joints only are rigidly attached and their mass is
//! merged into the moving link that carries them (links fixed to the base are ignored: they do not
//! move). Revolute and continuous joints turn, prismatic joints slide; `<dynamics damping
//! friction>` become viscous and Coulomb friction.
//!
//! Errors name the element: a link with two parents or a cycle ([`Error::Loop`]), no or several
//! roots ([`Error::Root`]), an unknown tip ([`Error::MissingTip`]), a movable joint off the path
//! ([`Error::Branch`]), floating/planar/spherical joints ([`Error::UnsupportedJoint`]), a link with
//! zero mass and a non-zero inertia ([`Error::ZeroMassWithInertia`]).

use crate::error::{Error, Result};
use crate::serial::{Body, Serial, SerialJoint, rpy};
use std::collections::HashMap;
use urdf_rs::{JointType, Robot};
use vcc_core::pose::Pose;
use vcc_core::robot::{JointKind, STANDARD_GRAVITY};
use vcc_core::{Mat3, Vec3};

/// Reads a URDF file and extracts the chain from its root to `tip`.
pub fn read_file(path: &std::path::Path, tip: &str) -> Result<Serial> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
        path: path.display().to_string(),
        source: e,
    })?;
    from_str(&text, tip)
}

/// Parses URDF text and extracts the chain from its root to `tip`.
pub fn from_str(text: &str, tip: &str) -> Result<Serial> {
    let robot = urdf_rs::read_from_string(text).map_err(|e| Error::Urdf(e.to_string()))?;
    from_robot(&robot, tip)
}

fn pose(p: &urdf_rs::Pose) -> Pose {
    let [x, y, z] = p.xyz.0;
    let [r, pi, ya] = p.rpy.0;
    Pose {
        r: rpy(r, pi, ya),
        t: Vec3::new(x, y, z),
    }
}

fn kind_name(t: &JointType) -> &'static str {
    match t {
        JointType::Revolute => "revolute",
        JointType::Continuous => "continuous",
        JointType::Prismatic => "prismatic",
        JointType::Fixed => "fixed",
        JointType::Floating => "floating",
        JointType::Planar => "planar",
        JointType::Spherical => "spherical",
    }
}

/// The link's own body in its frame; [`Error::ZeroMassWithInertia`], or [`Error::Invalid`] for a
/// non-finite or negative mass.
fn link_body(l: &urdf_rs::Link) -> Result<Body> {
    let i = &l.inertial.inertia;
    let m = l.inertial.mass.value;
    let six = [i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz];
    if !m.is_finite() || six.iter().any(|x| !x.is_finite()) || !(m >= 0.0) {
        return Err(Error::invalid(
            format!("link `{}` inertial", l.name),
            format!("mass {m} must be finite and >= 0, inertia finite"),
        ));
    }
    if m == 0.0 && six.iter().any(|x| *x != 0.0) {
        return Err(Error::ZeroMassWithInertia {
            link: l.name.clone(),
            inertia: six,
        });
    }
    let t = pose(&l.inertial.origin);
    let ic = Mat3::new(
        i.ixx, i.ixy, i.ixz, //
        i.ixy, i.iyy, i.iyz, //
        i.ixz, i.iyz, i.izz,
    );
    // the inertial frame in the link frame: CoM at t.t, tensor axes t.r
    Ok(Body {
        mass: m,
        com: t.t,
        inertia: t.r * ic * t.r.transpose(),
    })
}

/// Walks an already parsed URDF (see the module docs).
pub fn from_robot(robot: &Robot, tip: &str) -> Result<Serial> {
    let links: HashMap<&str, &urdf_rs::Link> =
        robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
    // every joint's parent/child must be a link; every link at most one parent
    let mut parent_joint: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
    for j in &robot.joints {
        for end in [&j.parent.link, &j.child.link] {
            if !links.contains_key(end.as_str()) {
                return Err(Error::invalid(
                    format!("joint `{}`", j.name),
                    format!("refers to link `{end}`, which is not defined"),
                ));
            }
        }
        if let Some(other) = parent_joint.insert(j.child.link.as_str(), j) {
            return Err(Error::Loop(format!(
                "link `{}` is the child of joints `{}` and `{}`",
                j.child.link, other.name, j.name
            )));
        }
    }
    let roots: Vec<&str> = robot
        .links
        .iter()
        .map(|l| l.name.as_str())
        .filter(|n| !parent_joint.contains_key(n))
        .collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => {
            let j = robot.joints.first().map_or("", |j| j.name.as_str());
            return Err(Error::Loop(format!(
                "no root link: every link is a joint's child (a cycle through joint `{j}`)"
            )));
        }
        many => {
            return Err(Error::Root(format!(
                "{} root links (links that are no joint's child): {}",
                many.len(),
                many.join(", ")
            )));
        }
    };
    if !links.contains_key(tip) {
        let mut known: Vec<&str> = links.keys().copied().collect();
        known.sort_unstable();
        return Err(Error::MissingTip {
            tip: tip.into(),
            known: known.join(", "),
        });
    }
    // the path tip -> root through the parents (a cycle not through the root is caught here)
    let mut path: Vec<&urdf_rs::Joint> = Vec::new();
    let mut cur = tip;
    while cur != root {
        let Some(j) = parent_joint.get(cur) else {
            break;
        };
        if path.iter().any(|p| p.name == j.name) || path.len() > robot.joints.len() {
            return Err(Error::Loop(format!(
                "the joints form a cycle through joint `{}`",
                j.name
            )));
        }
        path.push(j);
        cur = j.parent.link.as_str();
    }
    if cur != root {
        return Err(Error::Loop(format!(
            "link `{cur}` is not connected to the root `{root}`"
        )));
    }
    path.reverse();
    let on_path: Vec<&str> = std::iter::once(root)
        .chain(path.iter().map(|j| j.child.link.as_str()))
        .collect();
    let path_names: Vec<&str> = path.iter().map(|j| j.name.as_str()).collect();

    // children of each link
    let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    for j in &robot.joints {
        children.entry(j.parent.link.as_str()).or_default().push(j);
    }
    // every link's own body is checked (zero mass with inertia is an error anywhere)
    let mut own = HashMap::new();
    for l in &robot.links {
        own.insert(l.name.as_str(), link_body(l)?);
    }

    let mut serial = Serial {
        base: root.into(),
        tip: tip.into(),
        joints: Vec::new(),
        link_names: Vec::new(),
        bodies: Vec::new(),
        tip_pose: Pose::IDENTITY,
        gravity: STANDARD_GRAVITY,
    };
    // the pose of the current chain link in the current moving link's frame
    let mut acc = Pose::IDENTITY;
    let mut moving: Option<usize> = None;
    for (k, j) in path.iter().enumerate() {
        let parent = j.parent.link.as_str();
        // rigid attachments of the parent link off the path, and movable branches
        attach_off_path(
            parent,
            &acc,
            moving,
            &children,
            &own,
            &path_names,
            &on_path,
            &mut serial,
        )?;
        if let Some(m) = moving
            && let Some(b) = own.get(parent)
        {
            // the parent's own body (a link reached through fixed joints is folded in)
            if k > 0 && !is_moving_link(parent, &serial) {
                let t = b.transformed(&acc);
                serial.bodies[m] = serial.bodies[m].merged(&t);
            }
        }
        let origin = acc.compose(&pose(&j.origin));
        match j.joint_type {
            JointType::Fixed => {
                acc = origin;
            }
            JointType::Revolute | JointType::Continuous | JointType::Prismatic => {
                let kind = if j.joint_type == JointType::Prismatic {
                    JointKind::Prismatic
                } else {
                    JointKind::Revolute
                };
                let [ax, ay, az] = j.axis.xyz.0;
                let axis = Vec3::new(ax, ay, az);
                let n = axis.norm();
                if !(n > 0.0) || !n.is_finite() {
                    return Err(Error::invalid(
                        format!("joint `{}` axis", j.name),
                        "the axis must be a finite non-zero vector",
                    ));
                }
                let (lower, upper) = if j.joint_type == JointType::Continuous {
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    (j.limit.lower, j.limit.upper)
                };
                let (damping, friction) = j
                    .dynamics
                    .as_ref()
                    .map_or((0.0, 0.0), |d| (d.damping, d.friction));
                serial.joints.push(SerialJoint {
                    name: j.name.clone(),
                    kind,
                    origin,
                    axis: if (n - 1.0).abs() < 1e-12 {
                        axis
                    } else {
                        axis / n
                    },
                    lower,
                    upper,
                    effort: j.limit.effort,
                    velocity: j.limit.velocity,
                    damping,
                    friction,
                });
                let child = j.child.link.as_str();
                serial.link_names.push(child.into());
                serial
                    .bodies
                    .push(own.get(child).copied().unwrap_or(Body::ZERO));
                moving = Some(serial.bodies.len() - 1);
                acc = Pose::IDENTITY;
            }
            _ => {
                return Err(Error::UnsupportedJoint {
                    joint: j.name.clone(),
                    kind: kind_name(&j.joint_type).into(),
                });
            }
        }
    }
    // the tip link: its own body (if reached through fixed joints) and everything attached to it
    if let Some(m) = moving {
        if !is_moving_link(tip, &serial)
            && let Some(b) = own.get(tip)
        {
            let t = b.transformed(&acc);
            serial.bodies[m] = serial.bodies[m].merged(&t);
        }
        attach_off_path(
            tip,
            &acc,
            moving,
            &children,
            &own,
            &path_names,
            &on_path,
            &mut serial,
        )?;
    }
    serial.tip_pose = acc;
    Ok(serial)
}

fn is_moving_link(name: &str, s: &Serial) -> bool {
    s.link_names.last().is_some_and(|l| l == name)
}

/// Merges the rigid subtrees hanging off chain link `link` (at `at` in moving link `moving`'s
/// frame) into that moving link; a movable joint off the path is [`Error::Branch`].
#[allow(clippy::too_many_arguments)]
fn attach_off_path(
    link: &str,
    at: &Pose,
    moving: Option<usize>,
    children: &HashMap<&str, Vec<&urdf_rs::Joint>>,
    own: &HashMap<&str, Body>,
    path: &[&str],
    on_path: &[&str],
    s: &mut Serial,
) -> Result<()> {
    let mut stack: Vec<(&str, Pose)> = vec![(link, *at)];
    let mut seen = 0usize;
    while let Some((l, t)) = stack.pop() {
        seen += 1;
        if seen > own.len() + 1 {
            return Err(Error::Loop(format!("a cycle below link `{link}`")));
        }
        for j in children.get(l).map_or(&[][..], |v| v.as_slice()) {
            if path.contains(&j.name.as_str()) {
                continue;
            }
            let child = j.child.link.as_str();
            if j.joint_type != JointType::Fixed {
                // a movable joint hanging off the chain (or past the tip)
                return Err(Error::Branch {
                    joint: j.name.clone(),
                    kind: kind_name(&j.joint_type).into(),
                    link: l.into(),
                });
            }
            if on_path.contains(&child) {
                continue;
            }
            let tc = t.compose(&pose(&j.origin));
            if let (Some(m), Some(b)) = (moving, own.get(child)) {
                let tb = b.transformed(&tc);
                s.bodies[m] = s.bodies[m].merged(&tb);
            }
            stack.push((child, tc));
        }
    }
    Ok(())
}
