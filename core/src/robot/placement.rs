//! Where the arm stands in the rig's frame 0 (docs/method.md §9): the UR5's start configuration
//! [`Q_START`], a marker pose that faces both cameras ([`facing_pose`]), the workspace centre of
//! a rig ([`workspace_centre`]) and the base pose `T_0b` that puts the marker there at the start
//! ([`placement`]).
//!
//! The start configuration is [`Q_START`] = `(0, -1.5, 1.55, -0.05, pi/2, 0)` rad: flange at
//! `(-0.504, -0.109, 0.399)` m in the base frame with `z_6 = -x_b` (horizontal, away from the
//! base) and `y_6 = z_b` (up), far from the UR5 singularities (`cond J` = 8.4). With a start pose
//! whose `y_o` is "down" (the left camera's y axis) the base `z_b` is exactly vertical and gravity
//! acts along the cameras' y.
//!
//! Used by the simulators and by the real-time process (`robot.base = "auto"`), so that both place
//! the arm the same way. Frames: everything in frame 0 (m) unless stated.

use super::Chain;
use crate::control::MarkerMount;
use crate::error::{Error, Result};
use crate::pose::Pose;
use crate::rigs::RigSetup;
use crate::{Mat3, Vec3, Vec6};
use core::f64::consts::FRAC_PI_2;

/// The start configuration of the UR5, rad (see the module docs).
pub const Q_START: [f64; 6] = [0.0, -1.5, 1.55, -0.05, FRAC_PI_2, 0.0];

/// The flange pose `T_b6` at [`Q_START`] for the nominal UR5.
pub fn start_flange() -> Result<Pose> {
    Chain::ur5().flange(&Vec6::from(Q_START))
}

/// The base pose `T_0b` that puts the marker (mounted by `mount`) at `marker_start` (frame 0)
/// when the arm is at [`Q_START`]: `T_0b = T_0o T_fo^-1 T_b6(q_start)^-1`.
pub fn placement(marker_start: &Pose, mount: &MarkerMount) -> Result<Pose> {
    let t_fo = Pose::new(mount.rot_fo, mount.r_fo)?;
    let t_b6 = start_flange()?;
    Ok(marker_start
        .compose(&t_fo.inverse())
        .compose(&t_b6.inverse()))
}

/// A marker pose at `centre` (frame 0) that faces both cameras of the rig: `z_o` (pointing away
/// from the cameras) along the bisector `n(n(c - c_l) + n(c - c_r))`, `y_o` along the left camera's
/// y axis ("down") made orthogonal to it, `x_o = y_o x z_o`. On rig O at the origin this is
/// `R_0W = Ry(-45 deg)`, the paper's start orientation.
///
/// Errors: [`Error::InvalidParameter`] if `centre` is at a camera centre or the left camera's y
/// axis is along the bisector.
pub fn facing_pose(setup: &RigSetup, centre: &Vec3) -> Result<Pose> {
    let l = &setup.rig.left;
    let r = &setup.rig.right;
    let a = (centre - l.centre).normalize() + (centre - r.centre).normalize();
    let z = a.try_normalize(1e-9).ok_or(Error::InvalidParameter)?;
    let d = l.r_c0.row(1).transpose();
    let y = (d - z * d.dot(&z))
        .try_normalize(1e-9)
        .ok_or(Error::InvalidParameter)?;
    let x = y.cross(&z);
    Pose::new(Mat3::from_columns(&[x, y, z]), *centre)
}

/// The workspace centre of a rig (frame 0, m): for the built-in rigs the centre of the Monte
/// Carlo box of docs/method.md §9 (`o`: `(0, 0, 0)`, `a`: `(0.4, 0.6, 1.25)`, `tripod`:
/// `(0.15, 0, 1.5)`); for other rigs the midpoint of the common perpendicular of the two optical
/// axes (or 1.5 m in front of the left camera if they are parallel).
pub fn workspace_centre(name: &str, setup: &RigSetup) -> Vec3 {
    match name {
        "o" => Vec3::zeros(),
        "a" => Vec3::new(0.4, 0.6, 1.25),
        "tripod" => Vec3::new(0.15, 0.0, 1.5),
        _ => {
            let (l, r) = (&setup.rig.left, &setup.rig.right);
            let (p1, d1) = (l.centre, l.r_c0.row(2).transpose());
            let (p2, d2) = (r.centre, r.r_c0.row(2).transpose());
            let w = p1 - p2;
            let b = d1.dot(&d2);
            let den = 1.0 - b * b;
            if den < 1e-9 {
                return p1 + d1 * 1.5;
            }
            let s = (b * d2.dot(&w) - d1.dot(&w)) / den;
            let t = (d2.dot(&w) - b * d1.dot(&w)) / den;
            ((p1 + d1 * s) + (p2 + d2 * t)) * 0.5
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rigs::rig_o;

    #[test]
    fn start_flange_is_horizontal_and_upright() {
        let f = start_flange().unwrap();
        assert!((f.r.column(2) - Vec3::new(-1.0, 0.0, 0.0)).norm() < 1e-12);
        assert!((f.r.column(1) - Vec3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
        assert!(Chain::ur5().jacobian_cond(&Vec6::from(Q_START)).unwrap() < 10.0);
    }

    #[test]
    fn facing_pose_on_rig_o_is_the_paper_start_orientation_and_the_base_is_vertical() {
        let s = rig_o().unwrap();
        let p = facing_pose(&s, &Vec3::zeros()).unwrap();
        assert!((p.r - s.world.r).abs().max() < 1e-12);
        let base = placement(&p, &MarkerMount::default()).unwrap();
        // base z is up = -y of frame 0 (the left camera's "down")
        assert!((base.r.column(2) - Vec3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
    }
}
