//! Validation of received messages: every check turns a bad sample into a typed
//! [`IpcError`], never a panic (fuzzed in `tests/fuzz_validate.rs`).
//!
//! Two layers:
//! * [`Validate::check`]: stateless content checks of one message against its rules and the
//!   receiver's clock: finite values, counts within capacity, pixels inside the image, known
//!   enumeration values, physical plausibility, timestamps neither in the future nor too old.
//! * [`Validator`]: adds the stream check, `seq` strictly increasing per producer, and counts
//!   accepted, rejected and missed samples. A sample from a different publisher (with one
//!   publisher per service: the producer restarted) restarts the sequence.
//!
//! Always validate the copy returned by [`crate::ports::Subscriber::receive`], never the shared
//! memory itself (a producer could change it between check and use).
//!
//! Nothing here allocates.

use crate::error::{Image, IpcError, Result};
use crate::msgs::{
    CommandMode, ControllerState, ControllerStatus, FaultReasons, JOINTS, JointCommand, JointState,
    MAX_POINTS, MarkerPose, Message, StereoFeatures, Target, TargetFrame, TargetKind,
};
use crate::ports::{PublisherId, Received};
use core::f64::consts::PI;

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

/// Rules for [`StereoFeatures`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureRules {
    /// Left image extent.
    pub left: ImageBounds,
    /// Right image extent.
    pub right: ImageBounds,
    /// Limits on the capture time (age) and publish time (lead).
    pub freshness: Freshness,
}

impl FeatureRules {
    /// Default age limit: 200 ms (six frames at 30 Hz).
    pub const DEFAULT_MAX_AGE_NS: u64 = 200_000_000;

    /// The reference 640 x 480 cameras, 200 ms age limit.
    pub const REFERENCE: FeatureRules = FeatureRules {
        left: ImageBounds::REFERENCE,
        right: ImageBounds::REFERENCE,
        freshness: Freshness::max_age(Self::DEFAULT_MAX_AGE_NS),
    };

    /// The image sizes of a rig, 200 ms age limit.
    pub fn for_rig(rig: &vcc_core::camera::StereoRig) -> Self {
        Self {
            left: ImageBounds::of(&rig.left),
            right: ImageBounds::of(&rig.right),
            freshness: Freshness::max_age(Self::DEFAULT_MAX_AGE_NS),
        }
    }
}

/// Rules for [`JointState`]: plausibility limits (they catch garbage, they do not enforce the
/// robot's safety limits) and freshness.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointStateRules {
    /// `|q_i| <=`, rad.
    pub q_max: [f64; JOINTS],
    /// `|qdot_i| <=`, rad/s.
    pub qdot_max: [f64; JOINTS],
    /// `|tau_i| <=`, N m.
    pub tau_max: [f64; JOINTS],
    /// Timestamp limits.
    pub freshness: Freshness,
}

/// UR5 torque limits (docs/method.md §8), N m.
const UR5_TORQUE: [f64; JOINTS] = [150.0, 150.0, 150.0, 28.0, 28.0, 28.0];

impl JointStateRules {
    /// UR5 (docs/method.md §8): `|q| <= 2 pi + 0.1`, `|qdot| <= 1.5 pi`, `|tau| <=` twice the rated
    /// torques; age up to 20 ms (twenty 1 kHz samples).
    pub const UR5: JointStateRules = JointStateRules {
        q_max: [2.0 * PI + 0.1; JOINTS],
        qdot_max: [1.5 * PI; JOINTS],
        tau_max: [
            2.0 * UR5_TORQUE[0],
            2.0 * UR5_TORQUE[1],
            2.0 * UR5_TORQUE[2],
            2.0 * UR5_TORQUE[3],
            2.0 * UR5_TORQUE[4],
            2.0 * UR5_TORQUE[5],
        ],
        freshness: Freshness::max_age(20_000_000),
    };
}

/// Rules for [`JointCommand`] (checked by the robot driver).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointCommandRules {
    /// Torque-mode limits `|tau_i| <=`, N m.
    pub torque_max: [f64; JOINTS],
    /// Velocity-mode limits `|qdot_i| <=`, rad/s.
    pub speed_max: [f64; JOINTS],
    /// Timestamp limits.
    pub freshness: Freshness,
}

impl JointCommandRules {
    /// UR5 rated limits (docs/method.md §8: torques `(150,150,150,28,28,28)` N m, speeds pi rad/s);
    /// age up to 50 ms.
    pub const UR5: JointCommandRules = JointCommandRules {
        torque_max: UR5_TORQUE,
        speed_max: [PI; JOINTS],
        freshness: Freshness::max_age(50_000_000),
    };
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

fn bounded(field: &'static str, v: &[f64; JOINTS], limit: &[f64; JOINTS]) -> Result<()> {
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
        rules.freshness.check(self.t_capture_ns, now_ns)
    }
}

impl Validate for JointState {
    type Rules = JointStateRules;

    fn check(&self, rules: &JointStateRules, now_ns: u64) -> Result<()> {
        bounded("q", &self.q, &rules.q_max)?;
        bounded("qdot", &self.qdot, &rules.qdot_max)?;
        bounded("tau", &self.tau, &rules.tau_max)?;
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
        match self.command_mode() {
            None => {
                return Err(IpcError::UnknownValue {
                    field: "mode",
                    value: self.mode,
                });
            }
            Some(CommandMode::Hold) => {}
            Some(CommandMode::Torque) => bounded("values", &self.values, &rules.torque_max)?,
            Some(CommandMode::Velocity) => bounded("values", &self.values, &rules.speed_max)?,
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

/// What [`Validator::accept`] learnt about an accepted sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Accepted {
    /// Samples skipped since the previous accepted one (`seq` gap - 1; 0 for the first).
    pub missed: u64,
    /// `now - t_ns()` (for features: since capture), ns.
    pub age_ns: u64,
    /// The sample comes from a publisher other than the previous accepted sample's (the
    /// sequence restarted).
    pub new_publisher: bool,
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
    /// Times the sequence restarted because the publisher changed.
    pub publisher_changes: u64,
}

/// Stateful validation of one input stream (see the module docs).
#[derive(Debug, Clone, Copy)]
pub struct Validator<M: Validate> {
    rules: M::Rules,
    last: Option<(Option<PublisherId>, u64)>,
    stats: ValidatorStats,
}

impl<M: Validate> Validator<M> {
    /// A validator with the given rules and no history.
    pub fn new(rules: M::Rules) -> Self {
        Self {
            rules,
            last: None,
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

    /// `seq` of the last accepted sample.
    pub fn last_seq(&self) -> Option<u64> {
        self.last.map(|(_, s)| s)
    }

    /// Forgets the sequence history (counters are kept).
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// Validates a received sample: content ([`Validate::check`]) and `seq` strictly
    /// increasing for the same publisher.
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
        let (missed, new_publisher) = match self.last {
            Some((o, last)) if o == origin => {
                if seq <= last {
                    return Err(IpcError::SequenceNotIncreasing { last, got: seq });
                }
                (seq - last - 1, false)
            }
            Some(_) => (0, true),
            None => (0, false),
        };
        self.last = Some((origin, seq));
        Ok(Accepted {
            missed,
            age_ns: now_ns.saturating_sub(msg.t_ns()),
            new_publisher,
        })
    }
}
