//! Servo targets set at run time through the `Target` service (`vcc target`, or any producer of
//! `vcc.Target.v1`), and the visual reference of a goal pose.
//!
//! A target replaces the visual reference the loop servos to; until the first one arrives the
//! reference is the configuration's `[goal]`. Two kinds (docs/method.md §2, §4.2):
//!
//! * **features**: the desired pixels of the four marker corners in both images (slots 0..3), as
//!   a "teach by showing" snapshot gives them; the desired `X_s(o)` and visual frame follow from
//!   them exactly as the measured ones do from a camera frame;
//! * **pose**: a 3-D goal pose of the marker (`R_0o`, `p_o` in frame 0, or in the task frame W),
//!   whose reference is built like the configuration's goal: `X_sd = X_s(p_o)` by the model route
//!   and `R_sd` from `R_0o` (the `tri` frame, [`frame_of`]).
//!
//! A target is accepted only if the loop could servo to it: the message passes
//! [`vcc_ipc::validate`], and the goal view is valid for the VCC model (every corner in front of
//! both cameras with `Z > 0`, `D > 0` beyond the margins, `cond(J_X)` finite; for a pose, every
//! projected corner inside both images). A rejected target is counted by cause and changes
//! nothing: the loop keeps servoing to the reference it had. Nothing here allocates.

use vcc_core::control::{Controller, VisualChain, VisualReference};
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::pose::Pose;
use vcc_core::{Mat3, Vec3, Vec6};
use vcc_ipc::Received;
use vcc_ipc::msgs::{Target, TargetFrame, TargetKind, rotation_matrix};
use vcc_ipc::reject::{RejectCause, RejectCounts};
use vcc_ipc::validate::{TargetRules, Validator};

/// `R_s` of a marker rotation `R_0o` for the `tri` frame with `ysign`:
/// `[x_o, ysign y_o, ysign z_o]`.
pub fn frame_of(r: &Mat3, ysign: f64) -> Mat3 {
    r * Mat3::from_diagonal(&Vec3::new(1.0, ysign, ysign))
}

/// The static visual reference of a goal marker pose in frame 0 (m, rotation `R_0o`) with the
/// controller's model: `X_sd = X_s(p_o)` (model route, docs/method.md §2.2) and `R_sd = frame_of(R_0o)`.
pub fn reference_of_pose(
    chain: &VisualChain,
    pose: &Pose,
) -> Result<VisualReference, vcc_core::Error> {
    Ok(VisualReference {
        xs: chain.model().features_from_point(&pose.t)?,
        r_s: frame_of(&pose.r, chain.options().ysign),
        dw: Vec6::zeros(),
        ddw: Vec6::zeros(),
    })
}

/// What an accepted target gives the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetGoal {
    /// The VCC reference (`None` for the classical law).
    pub reference: Option<VisualReference>,
    /// The desired corner pixels (the classical law's `s_d`), px.
    pub desired: StereoObservation,
}

/// Counters of the target intake.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TargetCounters {
    /// Targets accepted (each replaced the reference).
    pub accepted: u64,
    /// Targets rejected.
    pub rejected: u64,
    /// The rejections by cause (sum = `rejected`).
    pub rejects: RejectCounts,
    /// `seq` of the target in force (0 = the configuration's goal).
    pub seq: u64,
    /// The last target received was rejected (cleared by the next accepted one); reported as
    /// [`vcc_ipc::msgs::FaultReasons::TARGET_INVALID`] in the status.
    pub last_rejected: bool,
}

/// Validation and conversion of received targets (pre-allocated, no history but the sequence).
#[derive(Debug, Clone)]
pub struct TargetIntake {
    validator: Validator<Target>,
    rules: TargetRules,
    task_frame: Pose,
    marker: SquareMarker,
    /// The counters.
    pub counters: TargetCounters,
}

impl TargetIntake {
    /// An intake with the rig's image bounds in `rules`, the task frame `T_0W` of the rig (for
    /// [`TargetFrame::Task`] poses) and the marker whose corners a pose target places.
    pub fn new(rules: TargetRules, task_frame: Pose, marker: SquareMarker) -> Self {
        Self {
            validator: Validator::new(rules),
            rules,
            task_frame,
            marker,
            counters: TargetCounters::default(),
        }
    }

    /// Validates a received target and returns the reference to servo to, or the cause of the
    /// rejection (counted). `chain` is the controller's visual chain.
    pub fn accept(
        &mut self,
        r: &Received<Target>,
        now_ns: u64,
        ctrl: &Controller,
    ) -> Result<TargetGoal, RejectCause> {
        let out = self
            .validator
            .accept(r, now_ns)
            .map_err(|e| RejectCause::of(&e))
            .and_then(|_| self.goal_of(&r.msg, ctrl));
        match out {
            Ok(_) => {
                self.counters.accepted += 1;
                self.counters.seq = r.msg.seq;
                self.counters.last_rejected = false;
            }
            Err(cause) => {
                self.counters.rejected += 1;
                self.counters.rejects.add(cause);
                self.counters.last_rejected = true;
            }
        }
        out
    }

    /// The reference of a validated target.
    /// The goal of a target for `ctrl`: the desired corner view and, for the VCC kinds, the
    /// visual reference (which must be valid); the classical law needs only a desired view it
    /// can triangulate.
    fn goal_of(&self, t: &Target, ctrl: &Controller) -> Result<TargetGoal, RejectCause> {
        let chain = ctrl.chain();
        let model = chain.model();
        let unusable = |_| RejectCause::Unusable;
        let (desired, pose) = match t.target_kind() {
            Some(TargetKind::Features) => {
                (t.to_observation().map_err(|e| RejectCause::of(&e))?, None)
            }
            Some(TargetKind::Pose) => {
                let r = rotation_matrix(&t.rotation);
                let p = Vec3::from(t.position);
                let pose = match TargetFrame::from_u32(t.frame) {
                    Some(TargetFrame::Rig) => Pose { r, t: p },
                    Some(TargetFrame::Task) => Pose {
                        r: self.task_frame.r * r,
                        t: self.task_frame.r * p + self.task_frame.t,
                    },
                    None => return Err(RejectCause::Malformed),
                };
                // The goal view must be servoable: every corner in both images.
                let obs = StereoObservation::project(model.rig(), &self.marker, &pose.t, &pose.r)
                    .map_err(unusable)?;
                let inside = obs
                    .left
                    .iter()
                    .all(|p| self.rules.left.contains(&[p.x, p.y]))
                    && obs
                        .right
                        .iter()
                        .all(|p| self.rules.right.contains(&[p.x, p.y]));
                if !inside {
                    return Err(RejectCause::OutOfRange);
                }
                (obs, Some(pose))
            }
            None => return Err(RejectCause::Malformed),
        };
        if let Controller::Classical(c) = ctrl {
            // The law's s_d and L_hat(s_d) must be computable from this view.
            let mut probe = *c;
            probe.set_desired(&desired).map_err(unusable)?;
            return Ok(TargetGoal {
                reference: None,
                desired,
            });
        }
        // The VCC kinds: the goal view must be valid for the model.
        let f = model.marker_features(&desired).map_err(unusable)?;
        model.check_marker(&f).map_err(unusable)?;
        let reference = match pose {
            Some(pose) => reference_of_pose(chain, &pose).map_err(unusable)?,
            None => VisualReference::from_features(chain, &f).map_err(unusable)?,
        };
        Ok(TargetGoal {
            reference: Some(reference),
            desired,
        })
    }
}
