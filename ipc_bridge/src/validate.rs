//! Validation of received messages: every check turns a bad sample into a typed
//! [`IpcError`], never a panic (fuzzed in `tests/fuzz_validate.rs`).
//!
//! Two layers:
//! * [`Validate::check`]: stateless content checks of one message against its rules and the
//!   receiver's clock: finite values, counts within capacity, pixels inside the image, known
//!   enumeration values, physical plausibility, timestamps neither in the future nor too old,
//!   and for stereo features built for a rig ([`FeatureRules::for_rig`]) the consistency of the
//!   two images with the rig's geometry ([`StereoConsistency`]).
//! * [`Validator`]: adds the stream check (the sequence policy below) and counts accepted,
//!   rejected and missed samples.
//!
//! # Sequence policy
//!
//! `seq` is checked **per publisher** (iceoryx2's [`PublisherId`] of the sample; up to
//! [`PUBLISHER_SLOTS`] publishers are remembered, the least recently seen is forgotten first),
//! so interleaved publishers neither reset nor disturb each other's check:
//! * the first sample of a publisher not seen before is accepted and starts its sequence. A
//!   restarted producer (a new process, or a producer that re-creates its publisher: a new
//!   session) has a new publisher id, so its lower `seq` is accepted at once
//!   ([`Accepted::new_publisher`], counted in [`ValidatorStats::publisher_changes`]);
//! * from a known publisher, `seq` must be newer than its last accepted one in serial-number
//!   arithmetic: `0 < seq - last < 2^63` (wrapping), so a 64-bit counter that wraps to 0 goes
//!   on; the samples in between are counted as missed;
//! * the same `seq` again is a duplicate: rejected ([`IpcError::DuplicateSequence`], cause
//!   `duplicate`);
//! * a lower `seq` is rejected ([`IpcError::SequenceNotIncreasing`], cause `sequence`). If the
//!   next sample of that publisher is again lower than its last accepted `seq` but higher than
//!   the rejected one, the producer restarted (or wrapped a narrower) counter without a new
//!   publisher: that second sample is accepted and the sequence continues from it
//!   ([`Accepted::restarted`], counted in [`ValidatorStats::restarts`]). Such a producer loses
//!   one sample, and the stream never stays rejected.
//!
//! Duplicates and lower sequence numbers carry nothing new
//! ([`crate::reject::RejectCause::is_repeat`]): a consumer should treat them as missing
//! samples (its staleness watchdog decides), not as bad ones.
//!
//! Always validate the copy returned by [`crate::ports::Subscriber::receive`], never the shared
//! memory itself (a producer could change it between check and use).
//!
//! Nothing here allocates.

use crate::error::{Image, IpcError, Result};
use crate::msgs::{
    CommandMode, ControllerState, ControllerStatus, FaultReasons, JOINTS, JointCommand, JointState,
    MAX_JOINTS, MAX_POINTS, MarkerPose, Message, StereoFeatures, Target, TargetFrame, TargetKind,
    head,
};
use crate::ports::{PublisherId, Received};
use core::f64::consts::PI;
use vcc_core::camera::{Camera, StereoRig};
use vcc_core::{Mat3, Vec2, Vec3};

/// Tolerance of the rotation check: `max |R R^T - I|` and `|det R - 1|`.
pub const ROTATION_TOLERANCE: f64 = 1e-6;

/// Timestamp limits of one input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Freshness {
    /// Largest accepted age `now - t`, ns (`u64::MAX` = no limit).
    pub max_age_ns: u64,
    /// Largest accepted lead `t - now`, ns: clock tolerance between processes (all use
    /// `CLOCK_MONOTONIC` of one machine, so this only absorbs the read order).
    pub max_future_ns: u64,
}

impl Freshness {
    /// Default lead tolerance: 1 ms.
    pub const DEFAULT_FUTURE_NS: u64 = 1_000_000;

    /// Ages up to `max_age_ns`, lead up to 1 ms.
    pub const fn max_age(max_age_ns: u64) -> Self {
        Self {
            max_age_ns,
            max_future_ns: Self::DEFAULT_FUTURE_NS,
        }
    }

    /// Checks a timestamp against `now_ns`.
    pub fn check(&self, t_ns: u64, now_ns: u64) -> Result<()> {
        if t_ns > now_ns.saturating_add(self.max_future_ns) {
            return Err(IpcError::TimestampInFuture { t_ns, now_ns });
        }
        let age_ns = now_ns.saturating_sub(t_ns);
        if age_ns > self.max_age_ns {
            return Err(IpcError::Stale {
                age_ns,
                max_age_ns: self.max_age_ns,
            });
        }
        Ok(())
    }
}

/// An image's extent, px: valid pixels lie in `[0, width] x [0, height]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageBounds {
    /// Width, px.
    pub width: f64,
    /// Height, px.
    pub height: f64,
}

impl ImageBounds {
    /// The 640 x 480 reference cameras (docs/method.md §9).
    pub const REFERENCE: ImageBounds = ImageBounds {
        width: 640.0,
        height: 480.0,
    };

    /// The bounds of a camera.
    pub fn of(camera: &vcc_core::camera::Camera) -> Self {
        Self {
            width: f64::from(camera.width),
            height: f64::from(camera.height),
        }
    }

    /// Whether pixel `p = (u, v)` lies in `[0, width] x [0, height]` (NaN does not).
    pub fn contains(&self, p: &[f64; 2]) -> bool {
        p[0] >= 0.0 && p[1] >= 0.0 && p[0] <= self.width && p[1] <= self.height
    }
}

/// The stereo consistency check of [`StereoFeatures`] against a calibrated rig.
///
/// * **identical images**: the valid pixels of the left and right slots must not all be equal
///   (the same camera's detections in both slots: a duplicated stream);
///
/// then for every valid point pair, with both pixels first undistorted with their camera's
/// calibration (`x_l`, `x_r`: ideal pixels, homogeneous):
/// * **epipolar constraint**: the Sampson distance
///   `|x_r^T F x_l| / sqrt((F x_l)_1^2 + (F x_l)_2^2 + (F^T x_r)_1^2 + (F^T x_r)_2^2)` must not
///   exceed `epipolar_px`. `F = K_r^-T [t]x R K_l^-1` is the rig's fundamental matrix
///   (`p_r = R p_l + t` in camera coordinates, [`StereoRig::to_opencv`]); the Sampson distance
///   is the first-order distance (px) of the pair from the nearest pair that satisfies the
///   constraint, so pixel noise of `sigma` px per coordinate in both images gives distances of
///   about `sigma |N(0, 1)|` on every rig;
/// * **depth**: the point triangulated from the two rays (least squares,
///   `z_r n_r = z_l R n_l + t` for the normalised coordinates `n`) must lie in front of both
///   cameras and no farther than `max_depth_m`: `0 < z_l, z_r <= max_depth_m`.
///
/// The epipolar constraint rejects left and right swapped on converging rigs (on the built-in
/// rigs by 7 px or more, `ipc_bridge/tests/validate.rs`). On an exactly parallel rig it only
/// checks `v_l = v_r`, which a swap keeps; there the depth test decides: a swap reverses the
/// sign of the disparity, so the point triangulates behind both cameras. The same image in both
/// slots is caught exactly by the first test; the geometric tests catch it too when it is not
/// bit-identical (zero disparity on a parallel rig: infinite depth), except on a converging,
/// nearly symmetric rig viewing a marker at the point both cameras look at (rig `o`: 3.3 px
/// at least, just above the default limit), where a duplicated image is almost a consistent
/// view.
///
/// A noise-free projection of any point in front of both cameras passes with distance 0 (to
/// rounding). Nothing here allocates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoConsistency {
    left: Camera,
    right: Camera,
    /// Fundamental matrix on ideal pixels (`x_r^T F x_l = 0`).
    f: Mat3,
    /// `R`: left camera coordinates to right camera coordinates.
    r: Mat3,
    /// `t`, m: `p_r = R p_l + t`.
    t: Vec3,
    /// Largest accepted Sampson distance, px.
    pub epipolar_px: f64,
    /// Largest accepted triangulated depth in either camera, m.
    pub max_depth_m: f64,
}

impl StereoConsistency {
    /// Default `epipolar_px`: 3 px (six standard deviations of the simulator's default 0.5 px
    /// noise; a calibration error of a pixel or two still passes).
    pub const DEFAULT_EPIPOLAR_PX: f64 = 3.0;
    /// Default `max_depth_m`: 10 m (a marker held by an arm is within a few metres of the
    /// cameras).
    pub const DEFAULT_MAX_DEPTH_M: f64 = 10.0;

    /// The check for `rig` with the default limits.
    pub fn for_rig(rig: &StereoRig) -> Self {
        let (r, t) = rig.to_opencv();
        let tx = Mat3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0);
        let e = tx * r;
        let kl_inv = rig.left.intrinsics.inverse_matrix();
        let kr_inv = rig.right.intrinsics.inverse_matrix();
        Self {
            left: rig.left,
            right: rig.right,
            f: kr_inv.transpose() * e * kl_inv,
            r,
            t,
            epipolar_px: Self::DEFAULT_EPIPOLAR_PX,
            max_depth_m: Self::DEFAULT_MAX_DEPTH_M,
        }
    }

    /// The same check with other limits (px, m).
    pub fn with_limits(self, epipolar_px: f64, max_depth_m: f64) -> Self {
        Self {
            epipolar_px,
            max_depth_m,
            ..self
        }
    }

    /// The epipolar distance and the depths of a pair of ideal (undistorted) pixels.
    pub fn measure(&self, left_ideal: &Vec2, right_ideal: &Vec2) -> PairGeometry {
        let xl = Vec3::new(left_ideal.x, left_ideal.y, 1.0);
        let xr = Vec3::new(right_ideal.x, right_ideal.y, 1.0);
        let line_r = self.f * xl;
        let line_l = self.f.transpose() * xr;
        let den =
            line_r.x * line_r.x + line_r.y * line_r.y + line_l.x * line_l.x + line_l.y * line_l.y;
        let distance_px = xr.dot(&line_r).abs() / den.sqrt();
        let nl = self.left.intrinsics.to_normalized(left_ideal);
        let nr = self.right.intrinsics.to_normalized(right_ideal);
        let a = self.r * Vec3::new(nl.x, nl.y, 1.0);
        let b = Vec3::new(nr.x, nr.y, 1.0);
        let (aa, bb, ab) = (a.dot(&a), b.dot(&b), a.dot(&b));
        let (at, bt) = (a.dot(&self.t), b.dot(&self.t));
        let det = aa * bb - ab * ab;
        let depth_left = (ab * bt - at * bb) / det;
        let depth_right = (aa * bt - ab * at) / det;
        PairGeometry {
            distance_px,
            depth_left,
            depth_right,
        }
    }

    /// Checks a frame (see the type's docs): the images must not be identical, and every valid
    /// point pair must fit the epipolar constraint and triangulate in front of both cameras.
    pub fn check(&self, f: &StereoFeatures) -> Result<()> {
        let valid = || (0..MAX_POINTS).filter_map(|i| f.point(i));
        if valid().next().is_some() && valid().all(|(l, r)| l == r) {
            return Err(IpcError::IdenticalImages);
        }
        for i in 0..MAX_POINTS {
            let Some((l, r)) = f.point(i) else { continue };
            let index = u8::try_from(i).unwrap_or(u8::MAX);
            let ideal = |cam: &Camera, p: [f64; 2], image: Image| {
                cam.undistort_pixel(&Vec2::new(p[0], p[1]))
                    .map_err(|_| IpcError::NotUndistortable { image, index })
            };
            let pl = ideal(&self.left, l, Image::Left)?;
            let pr = ideal(&self.right, r, Image::Right)?;
            let g = self.measure(&pl, &pr);
            if !(g.distance_px <= self.epipolar_px) {
                return Err(IpcError::EpipolarMismatch {
                    index,
                    distance_px: g.distance_px,
                    limit_px: self.epipolar_px,
                });
            }
            for (image, depth_m) in [(Image::Left, g.depth_left), (Image::Right, g.depth_right)] {
                if !(depth_m > 0.0 && depth_m <= self.max_depth_m) {
                    return Err(IpcError::DepthImplausible {
                        index,
                        image,
                        depth_m,
                        max_depth_m: self.max_depth_m,
                    });
                }
            }
        }
        Ok(())
    }
}

/// What [`StereoConsistency::measure`] finds for one pair of ideal pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairGeometry {
    /// The Sampson distance from the epipolar constraint, px.
    pub distance_px: f64,
    /// Depth of the triangulated point along the left optical axis, m (infinite or NaN for
    /// parallel rays).
    pub depth_left: f64,
    /// Depth along the right optical axis, m.
    pub depth_right: f64,
}

/// Rules for [`StereoFeatures`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureRules {
    /// Left image extent.
    pub left: ImageBounds,
    /// Right image extent.
    pub right: ImageBounds,
    /// Limits on the capture time (age) and publish time (lead).
    pub freshness: Freshness,
    /// The consistency of the two images with the rig (`None`: not checked, e.g. for the
    /// reference rules that know no rig).
    pub stereo: Option<StereoConsistency>,
}

impl FeatureRules {
    /// Default age limit: 200 ms (six frames at 30 Hz).
    pub const DEFAULT_MAX_AGE_NS: u64 = 200_000_000;

    /// The reference 640 x 480 cameras, 200 ms age limit, no stereo consistency check (no rig).
    pub const REFERENCE: FeatureRules = FeatureRules {
        left: ImageBounds::REFERENCE,
        right: ImageBounds::REFERENCE,
        freshness: Freshness::max_age(Self::DEFAULT_MAX_AGE_NS),
        stereo: None,
    };

    /// The image sizes of a rig, 200 ms age limit, and its stereo consistency check with the
    /// default limits ([`StereoConsistency::DEFAULT_EPIPOLAR_PX`],
    /// [`StereoConsistency::DEFAULT_MAX_DEPTH_M`]).
    pub fn for_rig(rig: &StereoRig) -> Self {
        Self {
            left: ImageBounds::of(&rig.left),
            right: ImageBounds::of(&rig.right),
            freshness: Freshness::max_age(Self::DEFAULT_MAX_AGE_NS),
            stereo: Some(StereoConsistency::for_rig(rig)),
        }
    }

    /// The same rules with other stereo consistency limits (px, m; no effect without a rig).
    pub fn with_stereo_limits(self, epipolar_px: f64, max_depth_m: f64) -> Self {
        Self {
            stereo: self.stereo.map(|s| s.with_limits(epipolar_px, max_depth_m)),
            ..self
        }
    }
}

/// Rules for [`JointState`]: the arm's joint count and ranges, plausibility limits of speed and
/// torque (they catch garbage, they do not enforce the robot's safety limits) and freshness.
/// Entries at and beyond `joints` are not used (the message must carry 0 there).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointStateRules {
    /// The joint count the message must carry (`joints`, 1..=[`MAX_JOINTS`]).
    pub joints: u32,
    /// `q_i >=`, rad.
    pub q_min: [f64; MAX_JOINTS],
    /// `q_i <=`, rad.
    pub q_max: [f64; MAX_JOINTS],
    /// `|qdot_i| <=`, rad/s.
    pub qdot_max: [f64; MAX_JOINTS],
    /// `|tau_i| <=`, N m.
    pub tau_max: [f64; MAX_JOINTS],
    /// Timestamp limits.
    pub freshness: Freshness,
}

/// UR5 torque limits (docs/method.md §8), N m.
const UR5_TORQUE: [f64; JOINTS] = vcc_core::robot::ur5::TORQUE_LIMIT;

/// A 6-joint array in a [`MAX_JOINTS`] array, the rest 0.
const fn pad6(a: [f64; JOINTS]) -> [f64; MAX_JOINTS] {
    [a[0], a[1], a[2], a[3], a[4], a[5], 0.0]
}

/// `a` (`N <= MAX_JOINTS` values) in a [`MAX_JOINTS`] array, the rest 0.
fn pad<const N: usize>(a: [f64; N]) -> [f64; MAX_JOINTS] {
    crate::msgs::joint_array(&a)
}

impl JointStateRules {
    /// UR5 (docs/method.md §8): 6 joints, `q` within the joint ranges `[-2 pi, 2 pi]`
    /// ([`vcc_core::robot::ur5::POSITION_MIN`], [`vcc_core::robot::ur5::POSITION_MAX`]),
    /// `|qdot| <= 1.5 pi`, `|tau| <=` twice the rated torques; age up to 20 ms (twenty 1 kHz
    /// samples).
    pub const UR5: JointStateRules = JointStateRules {
        joints: JOINTS as u32,
        q_min: pad6(vcc_core::robot::ur5::POSITION_MIN),
        q_max: pad6(vcc_core::robot::ur5::POSITION_MAX),
        qdot_max: pad6([1.5 * PI; JOINTS]),
        tau_max: pad6([
            2.0 * UR5_TORQUE[0],
            2.0 * UR5_TORQUE[1],
            2.0 * UR5_TORQUE[2],
            2.0 * UR5_TORQUE[3],
            2.0 * UR5_TORQUE[4],
            2.0 * UR5_TORQUE[5],
        ]),
        freshness: Freshness::max_age(20_000_000),
    };

    /// The same rules with other joint position limits, rad, for an arm of `N` joints (`N` the
    /// joint count from now on; `N <= MAX_JOINTS`, further entries are ignored). The speed and
    /// torque limits stay as they were: set them with [`JointStateRules::with_rates`] when `N`
    /// differs from 6.
    pub fn with_positions<const N: usize>(self, q_min: [f64; N], q_max: [f64; N]) -> Self {
        Self {
            joints: N.min(MAX_JOINTS) as u32,
            q_min: pad(q_min),
            q_max: pad(q_max),
            ..self
        }
    }

    /// The same rules with other plausibility limits of speed (rad/s) and torque (N m) for an arm
    /// of `N` joints (`N` the joint count from now on).
    pub fn with_rates<const N: usize>(self, qdot_max: [f64; N], tau_max: [f64; N]) -> Self {
        Self {
            joints: N.min(MAX_JOINTS) as u32,
            qdot_max: pad(qdot_max),
            tau_max: pad(tau_max),
            ..self
        }
    }
}

/// Rules for [`JointCommand`] (checked by the robot driver).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointCommandRules {
    /// The joint count the message must carry (`joints`, 1..=[`MAX_JOINTS`]).
    pub joints: u32,
    /// Torque-mode limits `|tau_i| <=`, N m.
    pub torque_max: [f64; MAX_JOINTS],
    /// Velocity-mode limits `|qdot_i| <=`, rad/s.
    pub speed_max: [f64; MAX_JOINTS],
    /// Timestamp limits.
    pub freshness: Freshness,
}

impl JointCommandRules {
    /// UR5 rated limits (docs/method.md §8: 6 joints, torques `(150,150,150,28,28,28)` N m,
    /// speeds pi rad/s); age up to 50 ms.
    pub const UR5: JointCommandRules = JointCommandRules {
        joints: JOINTS as u32,
        torque_max: pad6(UR5_TORQUE),
        speed_max: pad6([PI; JOINTS]),
        freshness: Freshness::max_age(50_000_000),
    };

    /// The same rules for an arm of `N` joints with these torque (N m) and speed (rad/s) limits.
    pub fn with_limits<const N: usize>(self, torque_max: [f64; N], speed_max: [f64; N]) -> Self {
        Self {
            joints: N.min(MAX_JOINTS) as u32,
            torque_max: pad(torque_max),
            speed_max: pad(speed_max),
            ..self
        }
    }
}

/// Rules for [`ControllerStatus`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StatusRules {
    /// Timestamp limits.
    pub freshness: Freshness,
}

impl StatusRules {
    /// Age up to 1 s.
    pub const DEFAULT: StatusRules = StatusRules {
        freshness: Freshness::max_age(1_000_000_000),
    };
}

/// Rules for [`Target`]: a target holds until replaced, so only the lead is limited.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetRules {
    /// Left image extent (features targets).
    pub left: ImageBounds,
    /// Right image extent (features targets).
    pub right: ImageBounds,
    /// Timestamp limits.
    pub freshness: Freshness,
}

impl TargetRules {
    /// The reference cameras, no age limit.
    pub const REFERENCE: TargetRules = TargetRules {
        left: ImageBounds::REFERENCE,
        right: ImageBounds::REFERENCE,
        freshness: Freshness::max_age(u64::MAX),
    };

    /// The image sizes of a rig, no age limit.
    pub fn for_rig(rig: &vcc_core::camera::StereoRig) -> Self {
        Self {
            left: ImageBounds::of(&rig.left),
            right: ImageBounds::of(&rig.right),
            freshness: Freshness::max_age(u64::MAX),
        }
    }
}

/// Rules for [`MarkerPose`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MarkerPoseRules {
    /// Timestamp limits.
    pub freshness: Freshness,
}

impl MarkerPoseRules {
    /// Age up to 100 ms.
    pub const DEFAULT: MarkerPoseRules = MarkerPoseRules {
        freshness: Freshness::max_age(100_000_000),
    };
}

/// A message type with content rules.
pub trait Validate: Message {
    /// Its rules.
    type Rules: Copy + core::fmt::Debug;
    /// Stateless content and timestamp checks against the receiver's clock `now_ns`.
    fn check(&self, rules: &Self::Rules, now_ns: u64) -> Result<()>;
}

fn finite_all(field: &'static str, v: &[f64]) -> Result<()> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(IpcError::NonFinite {
            field,
            index: u8::try_from(i).unwrap_or(u8::MAX),
        }),
        None => Ok(()),
    }
}

fn bounded(field: &'static str, v: &[f64], limit: &[f64]) -> Result<()> {
    finite_all(field, v)?;
    for (i, (x, l)) in v.iter().zip(limit.iter()).enumerate() {
        if !(x.abs() <= *l) {
            return Err(IpcError::OutOfRange {
                field,
                index: u8::try_from(i).unwrap_or(u8::MAX),
                value: *x,
                limit: *l,
            });
        }
    }
    Ok(())
}

/// Checks `min_i <= v_i <= max_i` (finite values; NaN bounds reject everything).
fn within(field: &'static str, v: &[f64], min: &[f64], max: &[f64]) -> Result<()> {
    finite_all(field, v)?;
    for (i, ((x, lo), hi)) in v.iter().zip(min.iter()).zip(max.iter()).enumerate() {
        let limit = if !(x >= lo) {
            *lo
        } else if !(x <= hi) {
            *hi
        } else {
            continue;
        };
        return Err(IpcError::OutOfRange {
            field,
            index: u8::try_from(i).unwrap_or(u8::MAX),
            value: *x,
            limit,
        });
    }
    Ok(())
}

/// Checks a joint message's count against the receiver's (`expected`) and the capacity, and
/// returns it as an index bound.
fn joint_count(count: u32, expected: u32) -> Result<usize> {
    if count == 0 || count as usize > MAX_JOINTS {
        return Err(IpcError::JointCountOutOfRange {
            field: "joints",
            count,
            capacity: MAX_JOINTS as u32,
        });
    }
    if count != expected {
        return Err(IpcError::JointCountMismatch {
            field: "joints",
            count,
            expected,
        });
    }
    Ok(count as usize)
}

/// Checks that the entries of `v` at and beyond the joint count `n` are 0 (a NaN is not).
fn unused_zero(field: &'static str, v: &[f64; MAX_JOINTS], n: usize) -> Result<()> {
    match v.iter().enumerate().skip(n).find(|(_, x)| **x != 0.0) {
        Some((i, x)) => Err(IpcError::UnusedJointNotZero {
            field,
            index: u8::try_from(i).unwrap_or(u8::MAX),
            value: *x,
        }),
        None => Ok(()),
    }
}

/// Checks `n_points`, `valid_mask` and the valid pixels of a point set.
fn check_points(
    n_points: u32,
    valid_mask: u32,
    left: &[[f64; 2]; MAX_POINTS],
    right: &[[f64; 2]; MAX_POINTS],
    lb: &ImageBounds,
    rb: &ImageBounds,
) -> Result<()> {
    // MAX_POINTS = 8: the cast is exact.
    let capacity = MAX_POINTS as u32;
    if n_points > capacity {
        return Err(IpcError::PointCountExceedsCapacity {
            count: n_points,
            capacity,
        });
    }
    // n_points <= 8, so the shift is in range.
    if valid_mask >> n_points != 0 {
        return Err(IpcError::ValidityMaskOutOfRange {
            mask: valid_mask,
            count: n_points,
        });
    }
    for (i, (l, r)) in left.iter().zip(right.iter()).enumerate() {
        if valid_mask & (1u32 << i) == 0 {
            continue;
        }
        let index = u8::try_from(i).unwrap_or(u8::MAX);
        for (image, p, b, field) in [(Image::Left, l, lb, "left"), (Image::Right, r, rb, "right")] {
            if !(p[0].is_finite() && p[1].is_finite()) {
                return Err(IpcError::NonFinite { field, index });
            }
            if !b.contains(p) {
                return Err(IpcError::PixelOutsideImage {
                    image,
                    index,
                    u: p[0],
                    v: p[1],
                });
            }
        }
    }
    Ok(())
}

/// Checks that `r` is finite and a rotation within [`ROTATION_TOLERANCE`].
pub fn check_rotation(field: &'static str, r: &[[f64; 3]; 3]) -> Result<()> {
    for row in r {
        finite_all(field, row)?;
    }
    let mut err = 0.0f64;
    for (i, ri) in r.iter().enumerate() {
        for (j, rj) in r.iter().enumerate() {
            let dot: f64 = ri.iter().zip(rj.iter()).map(|(a, b)| a * b).sum();
            let want = if i == j { 1.0 } else { 0.0 };
            err = err.max((dot - want).abs());
        }
    }
    let [[a, b, c], [d, e, f], [g, h, k]] = *r;
    let det = a * (e * k - f * h) - b * (d * k - f * g) + c * (d * h - e * g);
    err = err.max((det - 1.0).abs());
    if !(err <= ROTATION_TOLERANCE) {
        return Err(IpcError::NotARotation { field, error: err });
    }
    Ok(())
}

impl Validate for StereoFeatures {
    type Rules = FeatureRules;

    fn check(&self, rules: &FeatureRules, now_ns: u64) -> Result<()> {
        check_points(
            self.n_points,
            self.valid_mask,
            &self.left,
            &self.right,
            &rules.left,
            &rules.right,
        )?;
        if self.t_publish_ns < self.t_capture_ns {
            return Err(IpcError::PublishedBeforeCapture {
                capture_ns: self.t_capture_ns,
                publish_ns: self.t_publish_ns,
            });
        }
        // The lead is judged on the later stamp, the age on the capture time.
        let lead = Freshness {
            max_age_ns: u64::MAX,
            ..rules.freshness
        };
        lead.check(self.t_publish_ns, now_ns)?;
        rules.freshness.check(self.t_capture_ns, now_ns)?;
        match &rules.stereo {
            Some(s) => s.check(self),
            None => Ok(()),
        }
    }
}

impl Validate for JointState {
    type Rules = JointStateRules;

    fn check(&self, rules: &JointStateRules, now_ns: u64) -> Result<()> {
        let n = joint_count(self.joints, rules.joints)?;
        unused_zero("q", &self.q, n)?;
        unused_zero("qdot", &self.qdot, n)?;
        unused_zero("tau", &self.tau, n)?;
        within(
            "q",
            head(&self.q, n),
            head(&rules.q_min, n),
            head(&rules.q_max, n),
        )?;
        bounded("qdot", head(&self.qdot, n), head(&rules.qdot_max, n))?;
        bounded("tau", head(&self.tau, n), head(&rules.tau_max, n))?;
        if CommandMode::from_u32(self.mode).is_none() {
            return Err(IpcError::UnknownValue {
                field: "mode",
                value: self.mode,
            });
        }
        rules.freshness.check(self.t_ns, now_ns)
    }
}

impl Validate for JointCommand {
    type Rules = JointCommandRules;

    fn check(&self, rules: &JointCommandRules, now_ns: u64) -> Result<()> {
        let n = joint_count(self.joints, rules.joints)?;
        unused_zero("values", &self.values, n)?;
        let (torque_max, speed_max) = (head(&rules.torque_max, n), head(&rules.speed_max, n));
        let values = head(&self.values, n);
        match self.command_mode() {
            None => {
                return Err(IpcError::UnknownValue {
                    field: "mode",
                    value: self.mode,
                });
            }
            Some(CommandMode::Hold) => {}
            Some(CommandMode::Torque) => bounded("values", values, torque_max)?,
            Some(CommandMode::Velocity) => bounded("values", values, speed_max)?,
        }
        rules.freshness.check(self.t_ns, now_ns)
    }
}

impl Validate for ControllerStatus {
    type Rules = StatusRules;

    fn check(&self, rules: &StatusRules, now_ns: u64) -> Result<()> {
        if ControllerState::from_u32(self.state).is_none() {
            return Err(IpcError::UnknownValue {
                field: "state",
                value: self.state,
            });
        }
        let unknown = self.faults & !FaultReasons::ALL;
        if unknown != 0 {
            return Err(IpcError::UnknownFaultBits { bits: unknown });
        }
        // v2: the codes decode (names in crate::msgs::status).
        use crate::msgs::status::{CAUSE_NAMES, CONTROLLER_NAMES};
        let codes = [
            ("controller", self.controller, CONTROLLER_NAMES.len()),
            ("last_cause", self.last_cause, CAUSE_NAMES.len()),
            ("wait_cause", self.wait_cause, CAUSE_NAMES.len()),
            ("last_from", self.last_from, ControllerState::ALL.len()),
            ("last_to", self.last_to, ControllerState::ALL.len()),
        ];
        for (field, value, n) in codes {
            if value as usize >= n {
                return Err(IpcError::UnknownValue { field, value });
            }
        }
        if CommandMode::from_u32(self.command_mode).is_none() {
            return Err(IpcError::UnknownValue {
                field: "command_mode",
                value: self.command_mode,
            });
        }
        rules.freshness.check(self.t_ns, now_ns)
    }
}

impl Validate for Target {
    type Rules = TargetRules;

    fn check(&self, rules: &TargetRules, now_ns: u64) -> Result<()> {
        match self.target_kind() {
            None => {
                return Err(IpcError::UnknownValue {
                    field: "kind",
                    value: self.kind,
                });
            }
            Some(TargetKind::Features) => {
                check_points(
                    self.n_points,
                    self.valid_mask,
                    &self.left,
                    &self.right,
                    &rules.left,
                    &rules.right,
                )?;
                if self.valid_mask == 0 {
                    return Err(IpcError::PointMissing { index: 0 });
                }
            }
            Some(TargetKind::Pose) => {
                if TargetFrame::from_u32(self.frame).is_none() {
                    return Err(IpcError::UnknownValue {
                        field: "frame",
                        value: self.frame,
                    });
                }
                finite_all("position", &self.position)?;
                check_rotation("rotation", &self.rotation)?;
            }
        }
        rules.freshness.check(self.t_ns, now_ns)
    }
}

impl Validate for MarkerPose {
    type Rules = MarkerPoseRules;

    fn check(&self, rules: &MarkerPoseRules, now_ns: u64) -> Result<()> {
        finite_all("position", &self.position)?;
        check_rotation("rotation", &self.rotation)?;
        rules.freshness.check(self.t_ns, now_ns)
    }
}

/// Publishers a [`Validator`] remembers (see the sequence policy in the module docs).
pub const PUBLISHER_SLOTS: usize = 8;

/// What [`Validator::accept`] learnt about an accepted sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Accepted {
    /// Samples skipped since the previous accepted one of the same publisher (`seq` gap - 1;
    /// 0 for the first of a publisher and after a restart).
    pub missed: u64,
    /// `now - t_ns()` (for features: since capture), ns.
    pub age_ns: u64,
    /// The first sample of a publisher not seen before, after another publisher had been seen
    /// (a restarted producer, or a second one).
    pub new_publisher: bool,
    /// The publisher restarted its sequence (a second lower `seq` in a row, see the module
    /// docs).
    pub restarted: bool,
}

/// Counters of a [`Validator`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ValidatorStats {
    /// Samples accepted.
    pub accepted: u64,
    /// Samples rejected.
    pub rejected: u64,
    /// Sum of the `missed` of accepted samples.
    pub missed: u64,
    /// Accepted samples that were the first of a new publisher ([`Accepted::new_publisher`]).
    pub publisher_changes: u64,
    /// Sequence restarts within one publisher ([`Accepted::restarted`]).
    pub restarts: u64,
}

/// The sequence state of one publisher.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Stream {
    origin: Option<PublisherId>,
    /// `seq` of its last accepted sample.
    last: u64,
    /// A rejected lower `seq` (a candidate restart of the counter).
    pending: Option<u64>,
    /// [`Validator`]'s sample counter when it was last seen (for replacing the oldest).
    seen: u64,
}

/// Whether `seq` is newer than `last` in serial-number arithmetic (`0 < seq - last < 2^63`,
/// wrapping).
fn newer(seq: u64, last: u64) -> bool {
    let d = seq.wrapping_sub(last);
    d != 0 && d < 1 << 63
}

/// Stateful validation of one input stream (see the module docs).
#[derive(Debug, Clone, Copy)]
pub struct Validator<M: Validate> {
    rules: M::Rules,
    streams: [Option<Stream>; PUBLISHER_SLOTS],
    /// Samples that reached the sequence check (the clock of [`Stream::seen`]).
    clock: u64,
    last_seq: Option<u64>,
    stats: ValidatorStats,
}

impl<M: Validate> Validator<M> {
    /// A validator with the given rules and no history.
    pub fn new(rules: M::Rules) -> Self {
        Self {
            rules,
            streams: [None; PUBLISHER_SLOTS],
            clock: 0,
            last_seq: None,
            stats: ValidatorStats::default(),
        }
    }

    /// The rules.
    pub fn rules(&self) -> &M::Rules {
        &self.rules
    }

    /// The counters.
    pub fn stats(&self) -> ValidatorStats {
        self.stats
    }

    /// `seq` of the last accepted sample (of any publisher).
    pub fn last_seq(&self) -> Option<u64> {
        self.last_seq
    }

    /// Forgets the sequence history of every publisher (counters are kept).
    pub fn reset(&mut self) {
        self.streams = [None; PUBLISHER_SLOTS];
        self.last_seq = None;
    }

    /// Validates a received sample: content ([`Validate::check`]) and the sequence policy of
    /// its publisher (module docs).
    pub fn accept(&mut self, r: &Received<M>, now_ns: u64) -> Result<Accepted> {
        self.accept_from(&r.msg, Some(r.origin), now_ns)
    }

    /// As [`Validator::accept`] for a message of unknown origin (`None`: treated as one
    /// publisher).
    pub fn accept_from(
        &mut self,
        msg: &M,
        origin: Option<PublisherId>,
        now_ns: u64,
    ) -> Result<Accepted> {
        let r = self.accept_inner(msg, origin, now_ns);
        match r {
            Ok(a) => {
                self.stats.accepted += 1;
                self.stats.missed = self.stats.missed.saturating_add(a.missed);
                if a.new_publisher {
                    self.stats.publisher_changes += 1;
                }
                if a.restarted {
                    self.stats.restarts += 1;
                }
                self.last_seq = Some(msg.seq());
            }
            Err(_) => self.stats.rejected += 1,
        }
        r
    }

    fn accept_inner(
        &mut self,
        msg: &M,
        origin: Option<PublisherId>,
        now_ns: u64,
    ) -> Result<Accepted> {
        msg.check(&self.rules, now_ns)?;
        let seq = msg.seq();
        self.clock += 1;
        let clock = self.clock;
        let mut accepted = Accepted {
            missed: 0,
            age_ns: now_ns.saturating_sub(msg.t_ns()),
            new_publisher: false,
            restarted: false,
        };
        let known = self
            .streams
            .iter_mut()
            .flatten()
            .find(|s| s.origin == origin);
        match known {
            Some(s) => {
                s.seen = clock;
                if seq == s.last {
                    return Err(IpcError::DuplicateSequence { seq });
                }
                if newer(seq, s.last) {
                    accepted.missed = seq.wrapping_sub(s.last) - 1;
                } else if s.pending.is_some_and(|p| newer(seq, p)) {
                    accepted.restarted = true;
                } else {
                    s.pending = Some(seq);
                    return Err(IpcError::SequenceNotIncreasing {
                        last: s.last,
                        got: seq,
                    });
                }
                s.last = seq;
                s.pending = None;
            }
            None => {
                accepted.new_publisher = self.streams.iter().any(Option::is_some);
                let stream = Stream {
                    origin,
                    last: seq,
                    pending: None,
                    seen: clock,
                };
                // A free slot, else the publisher seen least recently.
                let slot = self
                    .streams
                    .iter_mut()
                    .min_by_key(|s| s.map_or(0, |s| s.seen));
                if let Some(slot) = slot {
                    *slot = Some(stream);
                }
            }
        }
        Ok(accepted)
    }
}
