//! The built-in reference rigs of docs/method.md §9 (`o`, `a`, `tripod`, `parallel`) and the common set-up
//! type that carries a rig, its virtual-camera rotation and its task frame W.

use crate::camera::{Camera, Distortion, Intrinsics, StereoRig, look_at};
use crate::error::Result;
use crate::pose::Pose;
use crate::so3::{ry, rz};
use crate::{Mat3, Vec3};

/// Everything that defines a stereo set-up for the VCC model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigSetup {
    /// The calibrated stereo pair in frame 0.
    pub rig: StereoRig,
    /// `R_vl`: the virtual camera's rotation relative to the left camera (docs/method.md §2.1, eqs 4-7);
    /// default [`default_virtual_rotation`] = `Ry(pi/2)`.
    pub r_vl: Mat3,
    /// `T_0W`: the task frame W in frame 0 (`p_0 = R_0W p_W + t_0W`, docs/method.md §1).
    pub world: Pose,
}

/// The default virtual rotation `R_vl = Ry(pi/2) = [[0,0,1],[0,1,0],[-1,0,0]]` (docs/method.md §2.1).
pub fn default_virtual_rotation() -> Mat3 {
    Mat3::new(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0)
}

/// Image width of the reference cameras, px.
pub const WIDTH: u32 = 640;
/// Image height of the reference cameras, px.
pub const HEIGHT: u32 = 480;

/// Left intrinsics of the reference rigs: `fx, fy, cx, cy = 602, 598, 322, 241` px (docs/method.md §9).
pub fn left_intrinsics() -> Intrinsics {
    Intrinsics {
        fx: 602.0,
        fy: 598.0,
        cx: 322.0,
        cy: 241.0,
        skew: 0.0,
    }
}

/// Right (and virtual) intrinsics of the reference rigs: `597, 600, 318, 236` px (docs/method.md §9).
pub fn right_intrinsics() -> Intrinsics {
    Intrinsics {
        fx: 597.0,
        fy: 600.0,
        cx: 318.0,
        cy: 236.0,
        skew: 0.0,
    }
}

fn pair(c_l: Vec3, r_l0: Mat3, c_r: Vec3, r_r0: Mat3) -> Result<StereoRig> {
    let l = Camera::new(
        left_intrinsics(),
        Distortion::NONE,
        r_l0,
        c_l,
        WIDTH,
        HEIGHT,
    )?;
    let r = Camera::new(
        right_intrinsics(),
        Distortion::NONE,
        r_r0,
        c_r,
        WIDTH,
        HEIGHT,
    )?;
    StereoRig::new(l, r)
}

/// Rig O (the default, the paper's configuration): left at `(0,0,-1.5)` with `R_l0 = I`, right at
/// `(1.5,0,0)` with `R_r0 = Rz(2 deg) look_at(c_r, (0,0,0.3))`; `z_l = z_rv = 1.5` m;
/// `R_0W = Ry(-45 deg)`, `t_0W = -R_0W (0.4, 0.6, 1.25)`.
pub fn rig_o() -> Result<RigSetup> {
    let c_r = Vec3::new(1.5, 0.0, 0.0);
    let r_r0 = rz(2f64.to_radians()) * look_at(&c_r, &Vec3::new(0.0, 0.0, 0.3))?;
    let rig = pair(Vec3::new(0.0, 0.0, -1.5), Mat3::identity(), c_r, r_r0)?;
    let r_0w = ry(-45f64.to_radians());
    let t_0w = -(r_0w * Vec3::new(0.4, 0.6, 1.25));
    Ok(RigSetup {
        rig,
        r_vl: default_virtual_rotation(),
        world: Pose::new(r_0w, t_0w)?,
    })
}

/// Rig A: left at `(0,0,-1)` with `R_l0 = I`, right at `(1,0,0)` looking at `(0.4,0.6,1.25)`;
/// `z_l = z_rv = 1` m; W = frame 0.
pub fn rig_a() -> Result<RigSetup> {
    let c_r = Vec3::new(1.0, 0.0, 0.0);
    let r_r0 = look_at(&c_r, &Vec3::new(0.4, 0.6, 1.25))?;
    let rig = pair(Vec3::new(0.0, 0.0, -1.0), Mat3::identity(), c_r, r_r0)?;
    Ok(RigSetup {
        rig,
        r_vl: default_virtual_rotation(),
        world: Pose::IDENTITY,
    })
}

/// Tripod rig: a 0.30 m bar with 8 deg toe-in; frame 0 = the left frame, right at `(0.30,0,0)`
/// with `R_r0 = Ry(8 deg)`; `z_l = 0` so there is no paper frame; `R_0W = I`,
/// `t_0W = (-0.5,-0.6,0.25)`.
pub fn rig_tripod() -> Result<RigSetup> {
    let rig = pair(
        Vec3::zeros(),
        Mat3::identity(),
        Vec3::new(0.30, 0.0, 0.0),
        ry(8f64.to_radians()),
    )?;
    Ok(RigSetup {
        rig,
        r_vl: default_virtual_rotation(),
        world: Pose::new(Mat3::identity(), Vec3::new(-0.5, -0.6, 0.25))?,
    })
}

/// An axis-aligned box of frame 0 (m): the workspace over which a rig is checked and its virtual
/// camera tuned, and the box of the Monte Carlo start and goal positions (docs/method.md §9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorkspaceBox {
    /// Centre of the box, m, frame 0.
    pub centre: Vec3,
    /// Half-widths along the frame-0 axes, m (all `> 0`).
    pub half: Vec3,
}

impl WorkspaceBox {
    /// The box with corners `min` and `max` (m, frame 0).
    pub fn from_min_max(min: &Vec3, max: &Vec3) -> Self {
        Self {
            centre: (min + max) * 0.5,
            half: (max - min) * 0.5,
        }
    }

    /// The corner with the smallest coordinates, m.
    pub fn min(&self) -> Vec3 {
        self.centre - self.half
    }

    /// The corner with the largest coordinates, m.
    pub fn max(&self) -> Vec3 {
        self.centre + self.half
    }
}

/// Image width of the parallel rig's cameras, px.
pub const PARALLEL_WIDTH: u32 = 1280;
/// Image height of the parallel rig's cameras, px.
pub const PARALLEL_HEIGHT: u32 = 720;

/// The built-in parallel rig (`configs/parallel.toml` with the tuned virtual camera of
/// `docs/results/tuned-rigs/parallel-tuned.toml`; docs/method.md §9): two 1280x720 cameras with
/// `fx = fy = 914 px` (70 deg horizontal field of view), principal point (640, 360) px, no
/// distortion, side by side with parallel optical axes; frame 0 = the left camera frame, the right
/// camera centre at (0.12, 0, 0) m. `R_vl` = ZYZ (-0.001, 13.927, 0.001) deg, the rotation
/// `vcc rig tune` picks over the box +-0.1 m around (0, 0, 1.5) m (the default `R_vl` leaves 14 % of
/// that box beyond the virtual focal plane). The task frame W is 1 m in front of the left camera:
/// `t_0W = (0.06, 0, 1)` m, `R_0W = I`.
pub fn rig_parallel() -> Result<RigSetup> {
    let k = Intrinsics {
        fx: 914.0,
        fy: 914.0,
        cx: 640.0,
        cy: 360.0,
        skew: 0.0,
    };
    let cam = |c: Vec3| {
        Camera::new(
            k,
            Distortion::NONE,
            Mat3::identity(),
            c,
            PARALLEL_WIDTH,
            PARALLEL_HEIGHT,
        )
    };
    let rig = StereoRig::new(cam(Vec3::zeros())?, cam(Vec3::new(0.12, 0.0, 0.0))?)?;
    let zyz = Vec3::new(-0.001, 13.927, 0.001).map(f64::to_radians);
    Ok(RigSetup {
        rig,
        r_vl: crate::so3::rotation_from_zyz(&zyz),
        world: Pose::new(Mat3::identity(), Vec3::new(0.06, 0.0, 1.0))?,
    })
}

/// The Monte Carlo position box of a built-in rig (docs/method.md §9), or `None`: rig O centre
/// `(0, 0, 0)`, half-widths `(0.25, 0.20, 0.25)`; rig A `(0.4, 0.6, 1.25)`, `(0.30, 0.25, 0.35)`;
/// tripod `(0.15, 0, 1.5)`, `(0.45, 0.35, 0.50)`; parallel `(0, 0, 1.5)`, `(0.1, 0.1, 0.1)` (the box
/// of `configs/parallel.toml`) (m, frame 0).
pub fn builtin_workspace(name: &str) -> Option<WorkspaceBox> {
    let (c, h) = match name {
        "o" => ([0.0, 0.0, 0.0], [0.25, 0.20, 0.25]),
        "a" => ([0.4, 0.6, 1.25], [0.30, 0.25, 0.35]),
        "tripod" => ([0.15, 0.0, 1.5], [0.45, 0.35, 0.50]),
        "parallel" => ([0.0, 0.0, 1.5], [0.1, 0.1, 0.1]),
        _ => return None,
    };
    Some(WorkspaceBox {
        centre: Vec3::from(c),
        half: Vec3::from(h),
    })
}

/// Names of the built-in rigs, in the order of docs/method.md §9.
pub const BUILTIN_NAMES: [&str; 4] = ["o", "a", "tripod", "parallel"];

/// A built-in rig by name (`"o"`, `"a"`, `"tripod"` or `"parallel"`), or `None`.
pub fn builtin(name: &str) -> Option<RigSetup> {
    match name {
        "o" => rig_o().ok(),
        "a" => rig_a().ok(),
        "tripod" => rig_tripod().ok(),
        "parallel" => rig_parallel().ok(),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rig_o_matches_the_reference_rotation() {
        let s = rig_o().unwrap();
        let expect = Mat3::new(
            0.1959966665,
            -0.0348994967,
            0.9799833324,
            0.0068443544,
            0.9993908270,
            0.0342217721,
            -0.9805806757,
            0.0,
            0.1961161351,
        );
        assert!((s.rig.right.r_c0 - expect).abs().max() < 1e-9);
        assert!((s.world.t - Vec3::new(0.6010407640, -0.6, -1.1667261890)).norm() < 1e-9);
    }

    #[test]
    fn rig_a_and_tripod_match_reference_rotations() {
        let a = rig_a().unwrap();
        let ea = Mat3::new(
            0.9015230575,
            0.0,
            0.4327310676,
            0.1718556970,
            0.9177571595,
            -0.3580327020,
            -0.3971420354,
            0.3971420354,
            0.8273792404,
        );
        assert!((a.rig.right.r_c0 - ea).abs().max() < 1e-9);
        let t = rig_tripod().unwrap();
        let et = Mat3::new(
            0.9902680687,
            0.0,
            0.1391731010,
            0.0,
            1.0,
            0.0,
            -0.1391731010,
            0.0,
            0.9902680687,
        );
        assert!((t.rig.right.r_c0 - et).abs().max() < 1e-9);
        assert!(builtin("nope").is_none());
        let p = rig_parallel().unwrap();
        assert_eq!(p.rig.right.centre, Vec3::new(0.12, 0.0, 0.0));
        assert_eq!(p.rig.left.width, 1280);
        // R_vl is Ry(13.927 deg) to 2e-5
        assert!(
            (p.r_vl - crate::so3::ry(13.927f64.to_radians()))
                .abs()
                .max()
                < 3e-5
        );
        for n in BUILTIN_NAMES {
            assert!(builtin(n).is_some());
        }
    }
}
