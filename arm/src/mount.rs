//! The marker and its mount from the configuration: side length, ArUco id and the
//! flange-to-marker transform `T_fo`.
//!
//! ```toml
//! [marker]
//! side_m = 0.15                  # full side length, m (> 0)
//! aruco_id = 0                   # the marker's id in its dictionary (>= 0)
//! mount_xyz_m = [0.0, 0.0, 0.05] # marker centre o in flange coordinates, m
//! mount_rpy_rad = [3.141592653589793, 0.0, 0.0]  # R_fo = Rz(y) Ry(p) Rx(r), URDF convention
//! ```
//!
//! The defaults are today's built-in marker: a 0.15 m square 5 cm off the flange, facing back
//! along the flange z axis (`R_fo = Rx(pi)`, which is exactly `diag(1, -1, -1)` here).

use crate::error::{Error, Result};
use crate::serial::rpy;
use serde::Deserialize;
use vcc_core::Mat3;
use vcc_core::Vec3;
use vcc_core::control::MarkerMount;
use vcc_core::marker::SquareMarker;

/// `[marker]` (see the module docs).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MarkerConfig {
    /// Full side length, m.
    pub side_m: f64,
    /// ArUco id.
    pub aruco_id: u32,
    /// Marker centre in flange coordinates, m.
    pub mount_xyz_m: [f64; 3],
    /// Marker axes in flange coordinates as URDF roll-pitch-yaw, rad.
    pub mount_rpy_rad: [f64; 3],
}

impl Default for MarkerConfig {
    fn default() -> Self {
        Self {
            side_m: 0.15,
            aruco_id: 0,
            mount_xyz_m: [0.0, 0.0, 0.05],
            mount_rpy_rad: [core::f64::consts::PI, 0.0, 0.0],
        }
    }
}

#[derive(Deserialize)]
struct Wrapper {
    #[serde(default)]
    marker: MarkerConfig,
}

impl MarkerConfig {
    /// Reads the `[marker]` table of a TOML document (other tables are ignored; a missing
    /// `[marker]` gives the defaults).
    pub fn from_toml(text: &str) -> Result<Self> {
        let w: Wrapper = toml::from_str(text).map_err(|e| Error::Toml(e.to_string()))?;
        w.marker.validate()?;
        Ok(w.marker)
    }

    /// [`Error::Invalid`] for a non-positive or non-finite side, a non-finite mount.
    pub fn validate(&self) -> Result<()> {
        if !(self.side_m > 0.0) || !self.side_m.is_finite() {
            return Err(Error::invalid(
                "marker.side_m",
                format!("{} must be finite and > 0 (m)", self.side_m),
            ));
        }
        if self
            .mount_xyz_m
            .iter()
            .chain(self.mount_rpy_rad.iter())
            .any(|x| !x.is_finite())
        {
            return Err(Error::invalid("marker.mount", "non-finite transform"));
        }
        Ok(())
    }

    /// The core's square marker (half side, m).
    pub fn marker(&self) -> SquareMarker {
        SquareMarker {
            half: self.side_m / 2.0,
        }
    }

    /// The core's mount `T_fo`. A roll of exactly pi with zero pitch and yaw gives exactly
    /// `diag(1, -1, -1)` (the built-in mount), not `cos(pi) = -1, sin(pi) = 1.2e-16`.
    pub fn mount(&self) -> MarkerMount {
        let [r, p, y] = self.mount_rpy_rad;
        let rot = if r == core::f64::consts::PI && p == 0.0 && y == 0.0 {
            Mat3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0)
        } else {
            rpy(r, p, y)
        };
        MarkerMount {
            r_fo: Vec3::from(self.mount_xyz_m),
            rot_fo: rot,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_built_in_marker() {
        let c = MarkerConfig::from_toml("").unwrap();
        assert_eq!(c.marker(), SquareMarker::default());
        assert_eq!(c.mount(), MarkerMount::default());
    }

    #[test]
    fn a_configured_marker_is_read() {
        let c = MarkerConfig::from_toml(
            "[marker]\nside_m = 0.1\naruco_id = 7\nmount_xyz_m = [0.01, 0.0, 0.08]\nmount_rpy_rad = [0.0, 0.0, 1.5707963267948966]\n",
        )
        .unwrap();
        assert_eq!(c.aruco_id, 7);
        assert_eq!(c.marker().half, 0.05);
        let m = c.mount();
        assert!((m.rot_fo * Vec3::x() - Vec3::y()).norm() < 1e-15);
        assert_eq!(m.r_fo, Vec3::new(0.01, 0.0, 0.08));
        let e = MarkerConfig::from_toml("[marker]\nside_m = -0.1\n").unwrap_err();
        assert!(e.to_string().contains("marker.side_m"), "{e}");
    }
}
