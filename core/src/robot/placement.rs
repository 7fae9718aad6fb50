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
//! **Automatic placement for any rig** ([`auto_placement`]): the workspace centre is tried first
//! (so the built-in rigs keep their bases exactly); if the marker is not fully in view and valid
//! there, start poses facing the cameras are scanned along the rig's viewing direction (the
//! bisector of the two optical axes, from the midpoint of the camera centres), then on two rings
//! around it, until the marker at the start, at the goal ([`RelativeGoal`]) and on the way between
//! them passes [`check_motion`]: every corner inside both images with a margin, the VCC model's
//! checks of a frame (the controller's [`VccModel::marker_features`] and
//! [`VccModel::check_marker`]: depths, virtual depth, `cond(J_X) <= 1e6`), optionally a lower
//! `cond(J_X)` limit. For parallel or diverging optical axes the workspace centre is on that
//! bisector where the marker spans 30 % of the image ([`framing_distance`]), no longer
//! behind the cameras or far away.
//!
//! Used by the simulators and by the real-time process (`robot.base = "auto"`), so that both place
//! the arm the same way. Frames: everything in frame 0 (m) unless stated.

use super::Chain;
use crate::camera::Camera;
use crate::control::MarkerMount;
use crate::error::{Error, Result};
use crate::marker::{SquareMarker, StereoObservation};
use crate::pose::Pose;
use crate::rigs::RigSetup;
use crate::so3::{exp, log};
use crate::vcc::VccModel;
use crate::{Mat3, Vec3, Vec6};
use core::f64::consts::{FRAC_PI_2, FRAC_PI_4};
use core::fmt;

/// The start configuration of the UR5, rad (see the module docs).
pub const Q_START: [f64; 6] = [0.0, -1.5, 1.55, -0.05, FRAC_PI_2, 0.0];

/// The flange pose `T_b6` at [`Q_START`] for the nominal UR5.
pub fn start_flange() -> Result<Pose> {
    Chain::ur5().flange(&Vec6::from(Q_START))
}

/// The base pose `T_0b` that puts the marker (mounted by `mount`) at `marker_start` (frame 0)
/// when the arm is at [`Q_START`]: `T_0b = T_0o T_fo^-1 T_b6(q_start)^-1`.
pub fn placement(marker_start: &Pose, mount: &MarkerMount) -> Result<Pose> {
    placement_for(&Chain::ur5(), marker_start, mount)
}

/// [`placement`] for another arm `arm` (its flange at [`Q_START`]).
pub fn placement_for(arm: &Chain, marker_start: &Pose, mount: &MarkerMount) -> Result<Pose> {
    let t_fo = Pose::new(mount.rot_fo, mount.r_fo)?;
    let t_b6 = arm.flange(&Vec6::from(Q_START))?;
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

/// Depths (m, along each camera's optical axis) between which the common perpendicular of the
/// optical axes is taken as a rig's workspace centre ([`workspace_centre`]).
pub const CONVERGENCE_DEPTHS: (f64, f64) = (0.3, 3.0);

/// The fraction of the smaller image side that the reference marker (0.15 m,
/// [`SquareMarker::default`]) spans at the workspace centre of a rig with parallel optical axes.
/// Near enough for the depth resolution of a short baseline (the depth noise grows as `Z^2`: on
/// configs/parallel-tuned.toml `vcc demo` converges in about 3 s at 0.63 m, and only after about
/// 20 s at 0.95 m, a fifth, where the orientation noise keeps it near 1 deg), far enough for the
/// default goal's motion to stay well inside the images (150 px there).
pub const FRAMING: f64 = 0.3;

/// The midpoint of the camera centres and the rig's viewing direction, the normalised sum of
/// the two optical axes (frame 0). [`Error::InvalidParameter`] if the cameras face each other.
pub fn viewing_axis(setup: &RigSetup) -> Result<(Vec3, Vec3)> {
    let (l, r) = (&setup.rig.left, &setup.rig.right);
    let v = (l.r_c0.row(2).transpose() + r.r_c0.row(2).transpose())
        .try_normalize(1e-9)
        .ok_or(Error::InvalidParameter)?;
    Ok(((l.centre + r.centre) * 0.5, v))
}

/// The distance (m) at which the reference marker spans [`FRAMING`] of the smaller image side
/// in both cameras: `max over the cameras of min(f_x, f_y) 0.15 / (FRAMING min(w, h))`
/// (0.63 m for configs/parallel.toml: f = 914 px, 1280 x 720).
pub fn framing_distance(setup: &RigSetup) -> f64 {
    let side = 2.0 * SquareMarker::default().half;
    [&setup.rig.left, &setup.rig.right]
        .iter()
        .map(|c| {
            let f = c.intrinsics.fx.min(c.intrinsics.fy);
            f * side / (FRAMING * f64::from(c.width.min(c.height)))
        })
        .fold(0.0, f64::max)
}

/// The workspace centre of a rig (frame 0, m): for the built-in rigs the centre of the Monte
/// Carlo box of docs/method.md §9 (`o`: `(0, 0, 0)`, `a`: `(0.4, 0.6, 1.25)`, `tripod`:
/// `(0.15, 0, 1.5)`); for other rigs the midpoint of the common perpendicular of the two optical
/// axes if its depth in both cameras is within [`CONVERGENCE_DEPTHS`] (converging axes), else
/// (parallel, nearly parallel or diverging axes: that point is far away or behind the cameras)
/// the point on the [`viewing_axis`] at the [`framing_distance`].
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
            if den >= 1e-9 {
                let s = (b * d2.dot(&w) - d1.dot(&w)) / den;
                let t = (d2.dot(&w) - b * d1.dot(&w)) / den;
                let c = ((p1 + d1 * s) + (p2 + d2 * t)) * 0.5;
                let (lo, hi) = CONVERGENCE_DEPTHS;
                if [l.depth(&c), r.depth(&c)]
                    .iter()
                    .all(|z| (lo..=hi).contains(z))
                {
                    return c;
                }
            }
            let d = framing_distance(setup);
            match viewing_axis(setup) {
                Ok((m, v)) => m + v * d,
                Err(_) => p1 + d1 * d,
            }
        }
    }
}

/// The regulation goal relative to the marker pose at a reference configuration `q_ref`, in that
/// marker's axes (vcc-rt's `[goal]` and `robot.q_ref`): with `T_ref = T_0b T_b6(q_ref) T_fo`,
/// `p_goal = p_ref + R_ref offset`, `R_goal = R_ref exp(S(rotvec))`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelativeGoal {
    /// The reference configuration, rad.
    pub q_ref: Vec6,
    /// Translation, m, in the reference marker's axes.
    pub offset: Vec3,
    /// Rotation vector, rad, in the reference marker's axes.
    pub rotvec: Vec3,
}

impl RelativeGoal {
    /// The goal marker pose (frame 0) for the base `T_0b` and the mount, with the nominal UR5.
    pub fn pose(&self, base: &Pose, mount: &MarkerMount) -> Result<Pose> {
        self.pose_for(&Chain::ur5(), base, mount)
    }

    /// [`RelativeGoal::pose`] for another arm `arm`.
    pub fn pose_for(&self, arm: &Chain, base: &Pose, mount: &MarkerMount) -> Result<Pose> {
        let t_fo = Pose::new(mount.rot_fo, mount.r_fo)?;
        let flange = arm.flange(&self.q_ref)?;
        let r = base.compose(&flange).compose(&t_fo);
        Pose::new(r.r * exp(&self.rotvec), r.t + r.r * self.offset)
    }
}

/// Settings of [`auto_placement`] and [`check_motion`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutoOptions {
    /// Margin of every corner to every image border, as a fraction of that image's smaller side
    /// (default 0.05: 24 px on 640 x 480, 36 px on 1280 x 720), in [0, 0.4).
    pub margin: f64,
    /// Largest accepted `cond(J_X)` at the marker centre, > 1 (default infinity: only the VCC
    /// model's own limit, [`crate::vcc::Limits::max_cond`] = 1e6, applies; the conditioning found
    /// is reported in [`MotionCheck::worst_cond`] so that a caller can compare it with its
    /// supervisor's threshold).
    pub max_cond: f64,
    /// Nearest start distance scanned, m (default 0.3), > 0.
    pub min_distance: f64,
    /// Farthest start distance scanned, m (default 3), > `min_distance`.
    pub max_distance: f64,
    /// Step of the distance scan, m (default 0.05), > 0, at most 10000 steps.
    pub step: f64,
    /// Poses checked between the start and the goal (linear in position, geodesic in rotation;
    /// default 3), at most 100.
    pub between: usize,
    /// The arm whose flange at [`Q_START`] places the base (default the built-in UR5).
    pub arm: Chain,
}

impl Default for AutoOptions {
    fn default() -> Self {
        Self {
            margin: 0.05,
            max_cond: f64::INFINITY,
            min_distance: 0.3,
            max_distance: 3.0,
            step: 0.05,
            between: 3,
            arm: Chain::ur5(),
        }
    }
}

impl AutoOptions {
    /// [`Error::InvalidParameter`] unless every setting is in its documented range.
    pub fn validate(&self) -> Result<()> {
        let ok = (0.0..0.4).contains(&self.margin)
            && self.max_cond > 1.0
            && self.min_distance > 0.0
            && self.max_distance > self.min_distance
            && self.max_distance.is_finite()
            && self.step > 0.0
            && (self.max_distance - self.min_distance) / self.step <= 10_000.0
            && self.between <= 100;
        if ok {
            Ok(())
        } else {
            Err(Error::InvalidParameter)
        }
    }

    /// The number of scanned distances (`min_distance + i step`, `i = 0..n`).
    fn distances(&self) -> usize {
        // Validated: the quotient is in [0, 10000].
        ((self.max_distance - self.min_distance) / self.step + 1e-9) as usize + 1
    }
}

/// Which marker pose of the motion from the start to the goal a check refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionPose {
    /// The start (the arm at [`Q_START`]).
    Start,
    /// A pose between the start and the goal.
    Between,
    /// The goal.
    Goal,
}

impl MotionPose {
    /// `start`, `on the way` or `goal`.
    pub fn name(self) -> &'static str {
        match self {
            MotionPose::Start => "start",
            MotionPose::Between => "on the way",
            MotionPose::Goal => "goal",
        }
    }
}

/// Why [`check_motion`] refused a start pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refusal {
    /// A marker corner is behind `camera` (0 left, 1 right) or outside its image less the margin.
    OutsideImage {
        /// Where on the motion.
        pose: MotionPose,
        /// 0 = left, 1 = right.
        camera: u8,
    },
    /// The VCC model refused the frame (docs/method.md §2.4: e.g. [`Error::BehindCamera`] below the
    /// depth margin, [`Error::BeyondVirtualFocalPlane`]), or the pose could not be built.
    Invalid {
        /// Where on the motion.
        pose: MotionPose,
        /// The model's error.
        error: Error,
    },
    /// `cond(J_X)` at the marker centre above [`AutoOptions::max_cond`].
    IllConditioned {
        /// Where on the motion.
        pose: MotionPose,
        /// `cond(J_X)` there.
        cond: f64,
    },
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Refusal::OutsideImage { pose, camera } => write!(
                f,
                "the marker at the {} is not inside the {} image (with the margin)",
                pose.name(),
                if camera == 0 { "left" } else { "right" }
            ),
            Refusal::Invalid { pose, error } => {
                write!(f, "the marker at the {} is not valid: {error}", pose.name())
            }
            Refusal::IllConditioned { pose, cond } => {
                write!(f, "cond(J_X) = {cond:.0} at the {}", pose.name())
            }
        }
    }
}

/// What [`check_motion`] measured on an accepted motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionCheck {
    /// The largest `cond(J_X)` at the marker centre over the checked poses.
    pub worst_cond: f64,
    /// The smallest distance of a corner to an image border over the checked poses, px.
    pub min_margin_px: f64,
}

/// The verdict of [`check_motion`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Every checked pose is in view and valid.
    Accepted(MotionCheck),
    /// The first check that failed.
    Refused(Refusal),
}

fn margin_px(cam: &Camera, margin: f64) -> f64 {
    f64::from(cam.width.min(cam.height)) * margin
}

/// Checks one marker pose as the controller would see it (noise-free): the corners projected
/// through the rig (with distortion), inside both images less the margin, then the controller's
/// [`VccModel::marker_features`] and [`VccModel::check_marker`], then `cond(J_X) <= max_cond`.
fn check_pose(
    model: &VccModel,
    marker: &SquareMarker,
    pose: &Pose,
    which: MotionPose,
    opts: &AutoOptions,
    acc: &mut MotionCheck,
) -> core::result::Result<(), Refusal> {
    let rig = model.rig();
    let obs = StereoObservation::project(rig, marker, &pose.t, &pose.r).map_err(|e| match e {
        Error::BehindCamera { camera, .. } => Refusal::OutsideImage {
            pose: which,
            camera,
        },
        error => Refusal::Invalid { pose: which, error },
    })?;
    for (camera, cam, pixels) in [(0u8, &rig.left, &obs.left), (1u8, &rig.right, &obs.right)] {
        let m = margin_px(cam, opts.margin);
        for px in pixels {
            if !cam.in_image(px, m) {
                return Err(Refusal::OutsideImage {
                    pose: which,
                    camera,
                });
            }
            let border =
                px.x.min(px.y)
                    .min(f64::from(cam.width) - px.x)
                    .min(f64::from(cam.height) - px.y);
            acc.min_margin_px = acc.min_margin_px.min(border);
        }
    }
    let invalid = |error| Refusal::Invalid { pose: which, error };
    let features = model.marker_features(&obs).map_err(invalid)?;
    let checked = model.check_marker(&features).map_err(|e| match e {
        Error::IllConditioned { cond } => Refusal::IllConditioned { pose: which, cond },
        error => invalid(error),
    })?;
    let cond = checked.check.cond;
    if !(cond <= opts.max_cond) {
        return Err(Refusal::IllConditioned { pose: which, cond });
    }
    acc.worst_cond = acc.worst_cond.max(cond);
    Ok(())
}

/// Checks the motion of the marker from `start` to `goal` (frame 0): the start, `opts.between`
/// poses on the way (linear in position, geodesic in rotation) and the goal must each have all
/// four corners inside both images with the margin, pass the VCC model's checks of a frame and
/// have `cond(J_X) <= opts.max_cond`. The first failure is the verdict.
pub fn check_motion(
    model: &VccModel,
    marker: &SquareMarker,
    start: &Pose,
    goal: &Pose,
    opts: &AutoOptions,
) -> Verdict {
    let mut acc = MotionCheck {
        worst_cond: 0.0,
        min_margin_px: f64::INFINITY,
    };
    if let Err(r) = check_pose(model, marker, start, MotionPose::Start, opts, &mut acc) {
        return Verdict::Refused(r);
    }
    if let Err(r) = check_pose(model, marker, goal, MotionPose::Goal, opts, &mut acc) {
        return Verdict::Refused(r);
    }
    let rel = match log(&(start.r.transpose() * goal.r)) {
        Ok(w) => w,
        Err(error) => {
            return Verdict::Refused(Refusal::Invalid {
                pose: MotionPose::Between,
                error,
            });
        }
    };
    for i in 1..=opts.between {
        let s = i as f64 / (opts.between + 1) as f64;
        let pose = Pose {
            r: start.r * exp(&(rel * s)),
            t: start.t + (goal.t - start.t) * s,
        };
        if let Err(r) = check_pose(model, marker, &pose, MotionPose::Between, opts, &mut acc) {
            return Verdict::Refused(r);
        }
    }
    Verdict::Accepted(acc)
}

/// A placement found by [`auto_placement`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutoPlacement {
    /// The marker's start pose (frame 0), facing the cameras.
    pub start: Pose,
    /// The base pose `T_0b` that puts the marker there at [`Q_START`].
    pub base: Pose,
    /// Distance of the start from the midpoint of the camera centres along the viewing
    /// direction, m.
    pub distance: f64,
    /// True if it is the rig's workspace centre ([`workspace_centre`]), false if found by the scan.
    pub preferred: bool,
    /// What the check measured.
    pub check: MotionCheck,
}

/// A start that [`auto_placement`] refused: where and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refused {
    /// Distance of the start from the midpoint of the camera centres along the viewing
    /// direction, m.
    pub distance: f64,
    /// Why.
    pub refusal: Refusal,
}

impl fmt::Display for Refused {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "at {:.2} m: {}", self.distance, self.refusal)
    }
}

/// Why no placement exists: the refusal at the workspace centre and at the nearest and the
/// farthest distance of the scan on the viewing direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoPlacement {
    /// At the workspace centre ([`workspace_centre`]).
    pub centre: Refused,
    /// On the viewing direction at [`AutoOptions::min_distance`].
    pub near: Refused,
    /// On the viewing direction at the farthest scanned distance.
    pub far: Refused,
}

impl fmt::Display for NoPlacement {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "workspace centre {}; nearest {}; farthest {}",
            self.centre, self.near, self.far
        )
    }
}

/// The result of [`auto_placement`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Search {
    /// A start pose and base that pass [`check_motion`].
    Found(AutoPlacement),
    /// None passed.
    NotFound(NoPlacement),
}

/// The automatic base placement for any rig (see the module docs): the first start pose facing
/// the cameras ([`facing_pose`]) whose motion to `goal` passes [`check_motion`], tried in this
/// order: the workspace centre ([`workspace_centre`] of `name`); the viewing direction `v` (the
/// normalised sum of the two optical axes) from the midpoint `m` of the camera centres at the
/// distances `opts.min_distance + i opts.step`, nearest to the workspace centre's distance first
/// (the [`framing_distance`] if that is outside the scan), nearer before farther; then the same distances on two
/// rings of 8 directions around `v`, at radii 0.15 and 0.3 times the distance. The base is
/// [`placement`] of that start.
///
/// Errors: [`Error::InvalidParameter`] for bad options, a degenerate rig or cameras facing each
/// other; the VCC model's construction errors ([`VccModel::from_setup`]).
pub fn auto_placement(
    name: &str,
    setup: &RigSetup,
    marker: &SquareMarker,
    mount: &MarkerMount,
    goal: &RelativeGoal,
    opts: &AutoOptions,
) -> Result<Search> {
    opts.validate()?;
    let model = VccModel::from_setup(setup)?;
    let (l, r) = (&setup.rig.left, &setup.rig.right);
    let (m, v) = viewing_axis(setup)?;
    let b = r.centre - l.centre;
    let e1 = (b - v * b.dot(&v))
        .try_normalize(1e-9)
        .or_else(|| {
            let x = l.r_c0.row(0).transpose();
            (x - v * x.dot(&v)).try_normalize(1e-9)
        })
        .ok_or(Error::InvalidParameter)?;
    let e2 = v.cross(&e1);

    let evaluate = |centre: &Vec3| -> core::result::Result<AutoPlacement, Refused> {
        let distance = (centre - m).dot(&v);
        let refused = |refusal| Refused { distance, refusal };
        let start = facing_pose(setup, centre).map_err(|error| {
            refused(Refusal::Invalid {
                pose: MotionPose::Start,
                error,
            })
        })?;
        let base = placement_for(&opts.arm, &start, mount).map_err(|error| {
            refused(Refusal::Invalid {
                pose: MotionPose::Start,
                error,
            })
        })?;
        let goal_pose = goal.pose_for(&opts.arm, &base, mount).map_err(|error| {
            refused(Refusal::Invalid {
                pose: MotionPose::Goal,
                error,
            })
        })?;
        match check_motion(&model, marker, &start, &goal_pose, opts) {
            Verdict::Accepted(check) => Ok(AutoPlacement {
                start,
                base,
                distance,
                preferred: false,
                check,
            }),
            Verdict::Refused(refusal) => Err(refused(refusal)),
        }
    };

    let preferred = workspace_centre(name, setup);
    let centre_refused = match evaluate(&preferred) {
        Ok(p) => {
            return Ok(Search::Found(AutoPlacement {
                preferred: true,
                ..p
            }));
        }
        Err(r) => r,
    };
    let n = opts.distances();
    let d_pref = if (opts.min_distance..=opts.max_distance).contains(&centre_refused.distance) {
        centre_refused.distance
    } else {
        framing_distance(setup).clamp(opts.min_distance, opts.max_distance)
    };
    // The grid index nearest to d_pref (in 0..n).
    let i0 = (((d_pref - opts.min_distance) / opts.step + 0.5) as usize).min(n - 1);
    let distance_at = |i: usize| opts.min_distance + i as f64 * opts.step;
    // Visit order: i0, i0 - 1, i0 + 1, i0 - 2, i0 + 2, ...
    let order = (0..n).flat_map(move |k| {
        let below = i0.checked_sub(k);
        let above = if k == 0 {
            None
        } else {
            Some(i0 + k).filter(|i| *i < n)
        };
        below.into_iter().chain(above)
    });
    let mut near = centre_refused;
    let mut far = centre_refused;
    for i in order.clone() {
        let d = distance_at(i);
        match evaluate(&(m + v * d)) {
            Ok(p) => return Ok(Search::Found(p)),
            Err(r) => {
                if i == 0 {
                    near = r;
                }
                if i == n - 1 {
                    far = r;
                }
            }
        }
    }
    for ring in [0.15, 0.3] {
        for i in order.clone() {
            let d = distance_at(i);
            for j in 0..8 {
                let a = FRAC_PI_4 * f64::from(j);
                let offset = (e1 * libm::cos(a) + e2 * libm::sin(a)) * (ring * d);
                if let Ok(p) = evaluate(&(m + v * d + offset)) {
                    return Ok(Search::Found(p));
                }
            }
        }
    }
    Ok(Search::NotFound(NoPlacement {
        centre: centre_refused,
        near,
        far,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Distortion, Intrinsics, StereoRig};
    use crate::rigs::{builtin, default_virtual_rotation, rig_o};
    use crate::so3::ry;

    /// vcc-rt's default goal: (-0.08, -0.06, 0.05) m, 25 deg about n(0.2, 0.4, 0.9), at Q_START.
    fn default_goal() -> RelativeGoal {
        RelativeGoal {
            q_ref: Vec6::from(Q_START),
            offset: Vec3::new(-0.08, -0.06, 0.05),
            rotvec: Vec3::new(0.2, 0.4, 0.9).normalize() * 25f64.to_radians(),
        }
    }

    /// configs/parallel.toml: two 1280 x 720 cameras (fx = 914 px), 12 cm baseline, parallel
    /// axes, frame 0 = left camera; `r_vl` as given (the file's default is Ry(90 deg)). The right
    /// camera is yawed by `yaw_deg` about its y axis (> 0: away from the left one).
    fn parallel(r_vl: Mat3, yaw_deg: f64) -> RigSetup {
        let k = Intrinsics::new(914.0, 914.0, 640.0, 360.0, 0.0).unwrap();
        let cam = |r: Mat3, c: Vec3| Camera::new(k, Distortion::NONE, r, c, 1280, 720).unwrap();
        let rig = StereoRig::new(
            cam(Mat3::identity(), Vec3::zeros()),
            cam(ry(-yaw_deg.to_radians()), Vec3::new(0.12, 0.0, 0.0)),
        )
        .unwrap();
        RigSetup {
            rig,
            r_vl,
            world: Pose::IDENTITY,
        }
    }

    fn search(name: &str, s: &RigSetup) -> Search {
        auto_placement(
            name,
            s,
            &SquareMarker::default(),
            &MarkerMount::default(),
            &default_goal(),
            &AutoOptions::default(),
        )
        .unwrap()
    }

    /// Every corner of the marker at `pose` projects inside both images at least `margin` px
    /// from the borders (computed here, not with `check_motion`).
    fn in_view(s: &RigSetup, pose: &Pose, margin: f64) -> bool {
        SquareMarker::default()
            .corners(&pose.t, &pose.r)
            .iter()
            .all(|c| {
                [&s.rig.left, &s.rig.right].iter().all(|cam| {
                    let p = cam.to_camera(c);
                    let u = cam.intrinsics.fx * p.x / p.z + cam.intrinsics.cx;
                    let v = cam.intrinsics.fy * p.y / p.z + cam.intrinsics.cy;
                    p.z > 0.0
                        && u >= margin
                        && v >= margin
                        && u <= f64::from(cam.width) - margin
                        && v <= f64::from(cam.height) - margin
                })
            })
    }

    fn found(sr: Search) -> AutoPlacement {
        match sr {
            Search::Found(p) => p,
            Search::NotFound(n) => panic!("no placement: {n}"),
        }
    }

    #[test]
    fn the_builtin_rigs_keep_the_base_of_their_workspace_centre() {
        // The centres of docs/method.md §9 written out (the formula before the search): the
        // bases must be exactly those.
        for (name, centre) in [
            ("o", Vec3::zeros()),
            ("a", Vec3::new(0.4, 0.6, 1.25)),
            ("tripod", Vec3::new(0.15, 0.0, 1.5)),
        ] {
            let s = builtin(name).unwrap();
            let start = facing_pose(&s, &centre).unwrap();
            let base = placement(&start, &MarkerMount::default()).unwrap();
            let p = found(search(name, &s));
            assert!(p.preferred, "{name}");
            assert_eq!(p.base, base, "{name}");
            assert_eq!(p.start, start, "{name}");
        }
    }

    #[test]
    fn a_parallel_rig_is_placed_at_the_framing_distance_with_start_and_goal_in_view() {
        let s = parallel(Mat3::identity(), 0.0);
        // 914 px * 0.15 m / (0.3 * 720 px)
        let d = 914.0 * 0.15 / (0.3 * 720.0);
        assert!((framing_distance(&s) - d).abs() < 1e-12);
        let p = found(search("parallel-tuned", &s));
        assert!(p.preferred);
        assert!(
            (p.start.t - Vec3::new(0.06, 0.0, d)).norm() < 1e-12,
            "{:?}",
            p.start.t
        );
        assert!((p.distance - d).abs() < 1e-12);
        let goal = default_goal()
            .pose(&p.base, &MarkerMount::default())
            .unwrap();
        assert!(in_view(&s, &p.start, 36.0) && in_view(&s, &goal, 36.0));
        assert!(
            p.check.min_margin_px >= 36.0 && p.check.worst_cond < 30.0,
            "{:?}",
            p.check
        );
    }

    #[test]
    fn diverging_axes_no_longer_put_the_marker_behind_the_cameras() {
        // An imported rig whose right camera turns 0.5 deg outwards: the common perpendicular of
        // the axes (the old workspace centre) is behind the cameras.
        let s = parallel(Mat3::identity(), 0.5);
        let (l, r) = (&s.rig.left, &s.rig.right);
        let (d1, d2) = (l.r_c0.row(2).transpose(), r.r_c0.row(2).transpose());
        let (w, b) = (l.centre - r.centre, d1.dot(&d2));
        let t = (d2.dot(&w) - b * d1.dot(&w)) / (1.0 - b * b);
        assert!(t < 0.0, "the old centre is in front: {t}");
        let p = found(search("imported", &s));
        assert!(l.depth(&p.start.t) > 0.3 && r.depth(&p.start.t) > 0.3);
        let goal = default_goal()
            .pose(&p.base, &MarkerMount::default())
            .unwrap();
        assert!(in_view(&s, &p.start, 36.0) && in_view(&s, &goal, 36.0));
    }

    #[test]
    fn the_scan_finds_a_start_when_the_centre_is_refused() {
        // Default R_vl = Ry(90 deg) on the parallel rig: the virtual camera at the right centre
        // looks along -x, D = 0.12 m - x, so at the centre (x = 0.06 m) the right corners of the
        // marker are beyond the virtual focal plane's margin.
        let s = parallel(default_virtual_rotation(), 0.0);
        let mount = MarkerMount::default();
        let model = VccModel::from_setup(&s).unwrap();
        let centre = facing_pose(&s, &workspace_centre("parallel", &s)).unwrap();
        let goal = default_goal()
            .pose(&placement(&centre, &mount).unwrap(), &mount)
            .unwrap();
        let v = check_motion(
            &model,
            &SquareMarker::default(),
            &centre,
            &goal,
            &AutoOptions::default(),
        );
        assert!(
            matches!(
                v,
                Verdict::Refused(Refusal::Invalid {
                    pose: MotionPose::Start,
                    error: Error::BeyondVirtualFocalPlane { .. }
                })
            ),
            "{v:?}"
        );
        let p = found(search("parallel", &s));
        assert!(!p.preferred, "{p:?}");
        let goal = default_goal().pose(&p.base, &mount).unwrap();
        assert!(in_view(&s, &p.start, 36.0) && in_view(&s, &goal, 36.0));
        for pose in [&p.start, &goal] {
            for c in SquareMarker::default().corners(&pose.t, &pose.r) {
                assert!(0.12 - c.x >= 0.02, "{c:?}");
            }
        }
    }

    #[test]
    fn no_placement_names_the_check_and_the_distances() {
        // The goal 3.5 m towards the cameras: behind them wherever the start is (<= 3 m).
        let goal = RelativeGoal {
            offset: Vec3::new(0.0, 0.0, -3.5),
            ..default_goal()
        };
        let s = parallel(Mat3::identity(), 0.0);
        let sr = auto_placement(
            "parallel",
            &s,
            &SquareMarker::default(),
            &MarkerMount::default(),
            &goal,
            &AutoOptions::default(),
        )
        .unwrap();
        let Search::NotFound(n) = sr else {
            panic!("found {sr:?}")
        };
        assert!((n.near.distance - 0.3).abs() < 1e-9, "{n:?}");
        assert!((n.far.distance - 3.0).abs() < 1e-9, "{n:?}");
        for r in [n.centre, n.near, n.far] {
            assert!(
                matches!(
                    r.refusal,
                    Refusal::OutsideImage {
                        pose: MotionPose::Goal,
                        ..
                    }
                ),
                "{r:?}"
            );
        }
    }

    #[test]
    fn check_motion_refuses_a_goal_out_of_view_and_high_conditioning() {
        let s = rig_o().unwrap();
        let model = VccModel::from_setup(&s).unwrap();
        let m = SquareMarker::default();
        let start = facing_pose(&s, &Vec3::zeros()).unwrap();
        let opts = AutoOptions::default();
        assert!(matches!(
            check_motion(&model, &m, &start, &start, &opts),
            Verdict::Accepted(_)
        ));
        let away = Pose {
            t: start.t + Vec3::new(0.0, 3.0, 0.0),
            ..start
        };
        assert_eq!(
            check_motion(&model, &m, &start, &away, &opts),
            Verdict::Refused(Refusal::OutsideImage {
                pose: MotionPose::Goal,
                camera: 0
            })
        );
        let strict = AutoOptions {
            max_cond: 1.001,
            ..opts
        };
        let v = check_motion(&model, &m, &start, &start, &strict);
        assert!(
            matches!(
                v,
                Verdict::Refused(Refusal::IllConditioned {
                    pose: MotionPose::Start,
                    ..
                })
            ),
            "{v:?}"
        );
        for bad in [
            AutoOptions {
                margin: 0.5,
                ..opts
            },
            AutoOptions { step: 0.0, ..opts },
            AutoOptions {
                max_distance: 0.2,
                ..opts
            },
            AutoOptions {
                max_cond: f64::NAN,
                ..opts
            },
        ] {
            let r = auto_placement("o", &s, &m, &MarkerMount::default(), &default_goal(), &bad);
            assert_eq!(r, Err(Error::InvalidParameter));
        }
    }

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
