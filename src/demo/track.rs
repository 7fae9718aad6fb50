//! `vcc demo --perception aruco --track`: the arm follows the moving target marker with a visual
//! offset, and the demo measures the tracking error and the latency of the image path.
//!
//! **The target and the offset.** `vcc sim-camera --render --target-marker moving
//! --target-xs-offset O` starts the target marker (ArUco id 1) where its composite features are
//! `X_s(flange start) - O` (as `vcc scenario ur5-track` does) and moves it along that scenario's
//! smooth path. The perception process publishes a `Target` of the detected target corners
//! shifted in each image by the constant pixel shifts of [`TrackPlan`]: the difference between
//! the flange marker's and the target marker's centre pixels at the start. So the desired view
//! at the start is the flange's own start view (the offset `O` on `X_s(o)` is exact there); as
//! the target moves the shifts stay constant and the offset on `X_s` drifts a little (the
//! virtual column `u_rv` is not a translation of the right pixel): the demo reports that drift.
//!
//! **Tracking error** (ground truth): for every rendered frame, from the true corner pixels on
//! `sim/true_corners` (flange slots 0..3, target 4..7): the reference the loop builds from the
//! shifted target corners (`X_sd`, `R_sd`, [`VisualReference::from_features`]) against the
//! flange marker's (`X_s`, `R_s`): `|e_lin| = |X_s - X_sd|` px, `|e_w|` deg.
//!
//! **Latency** (capture -> first joint command that used the frame): vcc-rt's status carries
//! the `seq` and the age (cycle start - capture time) of the last accepted feature sample; the
//! command of that cycle leaves within the cycle's compute time (microseconds). With the
//! features' publish time (the demo subscribes to them) this splits into perception -> controller.

use std::collections::VecDeque;

use vcc_core::control::{VisualChain, VisualReference};
use vcc_core::marker::StereoObservation;
use vcc_core::pose::Pose;
use vcc_core::so3::angle;
use vcc_core::vcc::VccModel;
use vcc_core::{Vec2, Vec3};
use vcc_ipc::msgs::{ControllerStatus, StereoFeatures, TrueCorners};

/// The target's start and the image shifts of its `Target` (all from the true rig).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPlan {
    /// The visual offset on `X_s(o)` = `(u_l, v_l, u_rv)`, px.
    pub xs_offset: Vec3,
    /// The target marker's start centre, m, frame 0.
    pub target0: Vec3,
    /// Left-image shift of the target's corners, px.
    pub left_shift: Vec2,
    /// Right-image shift of the target's corners, px.
    pub right_shift: Vec2,
}

impl TrackPlan {
    /// The plan for a flange marker starting at `start` on the rig of `model` (the true one).
    pub fn new(model: &VccModel, start: &Pose, xs_offset: Vec3) -> Result<Self, vcc_core::Error> {
        let xs0 = model.features_from_point(&start.t)?;
        let target0 = model.triangulate(&(xs0 - xs_offset))?;
        let rig = model.rig();
        Ok(Self {
            xs_offset,
            target0,
            left_shift: rig.left.project(&start.t)? - rig.left.project(&target0)?,
            right_shift: rig.right.project(&start.t)? - rig.right.project(&target0)?,
        })
    }

    /// The `--target-offset` of perception.py: `DU,DV,DUR,DVR` px.
    pub fn perception_arg(&self) -> String {
        format!(
            "{},{},{},{}",
            self.left_shift.x, self.left_shift.y, self.right_shift.x, self.right_shift.y
        )
    }

    /// The `--target-xs-offset` of vcc sim-camera: `DU,DV,DW` px.
    pub fn camera_arg(&self) -> String {
        format!(
            "{},{},{}",
            self.xs_offset.x, self.xs_offset.y, self.xs_offset.z
        )
    }
}

/// One frame's ground-truth tracking error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackError {
    /// `|X_s - X_sd|`, px.
    pub px: f64,
    /// `angle(R_s R_sd^T)`, deg.
    pub deg: f64,
    /// `|(X_sd - X_s(target)) - xs_offset|`: how far the constant image shifts are from the
    /// nominal offset on `X_s` in this frame, px.
    pub offset_drift_px: f64,
    /// The flange marker's `X_s` in this frame, px.
    pub xs: Vec3,
    /// The desired `X_sd` in this frame, px.
    pub xs_d: Vec3,
}

fn observation(t: &TrueCorners, base: usize, shift: (Vec2, Vec2)) -> Option<StereoObservation> {
    let mut obs = StereoObservation {
        left: [Vec2::zeros(); 4],
        right: [Vec2::zeros(); 4],
    };
    for i in 0..4 {
        if t.valid_mask >> (base + i) & 1 == 0 {
            return None;
        }
        let l = t.left.get(base + i)?;
        let r = t.right.get(base + i)?;
        *obs.left.get_mut(i)? = Vec2::new(l[0], l[1]) + shift.0;
        *obs.right.get_mut(i)? = Vec2::new(r[0], r[1]) + shift.1;
    }
    Some(obs)
}

/// The tracking error of one frame of true corners; `None` if a corner of either marker is not
/// in both images or a view is not valid for the model.
pub fn track_error(chain: &VisualChain, plan: &TrackPlan, t: &TrueCorners) -> Option<TrackError> {
    let zero = (Vec2::zeros(), Vec2::zeros());
    let flange = observation(t, 0, zero)?;
    let target = observation(t, 4, zero)?;
    let desired = observation(t, 4, (plan.left_shift, plan.right_shift))?;
    let model = chain.model();
    let ff = model.marker_features(&flange).ok()?;
    let fd = model.marker_features(&desired).ok()?;
    let ft = model.marker_features(&target).ok()?;
    let rf = VisualReference::from_features(chain, &ff).ok()?;
    let rd = VisualReference::from_features(chain, &fd).ok()?;
    Some(TrackError {
        px: (rf.xs - rd.xs).norm(),
        deg: angle(&(rf.r_s * rd.r_s.transpose())).to_degrees(),
        offset_drift_px: ((fd.centre - ft.centre) - plan.xs_offset).norm(),
        xs: rf.xs,
        xs_d: rd.xs,
    })
}

/// Nearest-rank percentiles (p50, p99, max) of a non-empty sample; `None` if empty.
pub fn percentiles(v: &[f64]) -> Option<[f64; 3]> {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return None;
    }
    s.sort_by(f64::total_cmp);
    let at = |q: f64| {
        let k = ((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1;
        s.get(k).copied().unwrap_or(f64::NAN)
    };
    Some([at(0.50), at(0.99), s.last().copied().unwrap_or(f64::NAN)])
}

/// The tracking window's result.
#[derive(Debug, Clone, PartialEq)]
pub struct Tracking {
    /// Frames scored.
    pub frames: usize,
    /// Frames of the window in which vcc-rt was not servoing.
    pub not_servoing: usize,
    /// RMS of `|e_lin|`, px.
    pub rms_px: f64,
    /// p50, p99, max of `|e_lin|`, px.
    pub px: [f64; 3],
    /// RMS of `|e_w|`, deg.
    pub rms_deg: f64,
    /// Max of `|e_w|`, deg.
    pub max_deg: f64,
    /// RMS of the offset drift ([`TrackError::offset_drift_px`]), px.
    pub offset_drift_rms_px: f64,
    /// RMS of `|X_s(start) - X_sd|` over the same frames: the error of an arm left where it
    /// started (ignoring the target), px; `NaN` without a start.
    pub still_rms_px: f64,
}

/// Accumulates [`TrackError`]s of the window.
#[derive(Debug, Default)]
pub struct TrackMeter {
    errors: Vec<TrackError>,
    not_servoing: usize,
    start: Option<Vec3>,
}

impl TrackMeter {
    /// Any frame before or in the window: the first one fixes the start `X_s` of the
    /// motionless-arm baseline ([`Tracking::still_rms_px`]).
    pub fn seen(&mut self, e: &TrackError) {
        if self.start.is_none() {
            self.start = Some(e.xs);
        }
    }

    /// Adds one frame of the window (`servoing`: vcc-rt's state when it arrived).
    pub fn add(&mut self, e: TrackError, servoing: bool) {
        self.seen(&e);
        self.errors.push(e);
        if !servoing {
            self.not_servoing += 1;
        }
    }

    /// The result; `None` without frames.
    pub fn result(&self) -> Option<Tracking> {
        let n = self.errors.len();
        if n == 0 {
            return None;
        }
        let rms = |f: fn(&TrackError) -> f64| {
            (self.errors.iter().map(|e| f(e).powi(2)).sum::<f64>() / n as f64).sqrt()
        };
        let px: Vec<f64> = self.errors.iter().map(|e| e.px).collect();
        Some(Tracking {
            frames: n,
            not_servoing: self.not_servoing,
            rms_px: rms(|e| e.px),
            px: percentiles(&px)?,
            rms_deg: rms(|e| e.deg),
            max_deg: self.errors.iter().map(|e| e.deg).fold(0.0, f64::max),
            offset_drift_rms_px: rms(|e| e.offset_drift_px),
            still_rms_px: self.start.map_or(f64::NAN, |x0| {
                (self
                    .errors
                    .iter()
                    .map(|e| (x0 - e.xs_d).norm_squared())
                    .sum::<f64>()
                    / n as f64)
                    .sqrt()
            }),
        })
    }
}

/// Latency of the frames vcc-rt used, ms.
#[derive(Debug, Clone, PartialEq)]
pub struct Latency {
    /// Frames sampled (each status reports the last frame accepted before it).
    pub frames: usize,
    /// Capture (mid-exposure) -> the first joint command that used the frame: p50, p99, max, ms.
    pub capture_to_command: [f64; 3],
    /// Features published -> accepted by the loop (that cycle's command): p50, p99, max, ms.
    pub perception_to_controller: [f64; 3],
}

/// Joins the feature samples (publish times) with vcc-rt's status (age at acceptance).
#[derive(Debug, Default)]
pub struct LatencyMeter {
    published: VecDeque<(u64, u64, u64)>,
    last_seq: u64,
    capture_to_command_ns: Vec<f64>,
    perception_to_controller_ns: Vec<f64>,
}

impl LatencyMeter {
    /// A feature sample seen by the demo.
    pub fn feature(&mut self, f: &StereoFeatures) {
        self.published
            .push_back((f.seq, f.t_capture_ns, f.t_publish_ns));
        while self.published.len() > 512 {
            self.published.pop_front();
        }
    }

    /// A status of vcc-rt: counts its last accepted frame once.
    pub fn status(&mut self, s: &ControllerStatus) {
        let seq = s.last_features_seq;
        if seq == 0 || seq == self.last_seq || s.feature_age_last_ns == 0 {
            return;
        }
        self.last_seq = seq;
        let age = s.feature_age_last_ns as f64;
        self.capture_to_command_ns.push(age);
        if let Some((_, tc, tp)) = self.published.iter().find(|(q, _, _)| *q == seq) {
            let accepted = *tc as f64 + age;
            self.perception_to_controller_ns.push(accepted - *tp as f64);
        }
    }

    /// The result; `None` without samples.
    pub fn result(&self) -> Option<Latency> {
        let ms = |v: &[f64]| percentiles(v).map(|p| p.map(|x| x / 1e6));
        Some(Latency {
            frames: self.capture_to_command_ns.len(),
            capture_to_command: ms(&self.capture_to_command_ns)?,
            perception_to_controller: ms(&self.perception_to_controller_ns)
                .unwrap_or([f64::NAN; 3]),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_still_baseline_is_the_start_against_the_desired_view() {
        let e = |xs: [f64; 3], xs_d: [f64; 3]| TrackError {
            px: (Vec3::from(xs) - Vec3::from(xs_d)).norm(),
            deg: 0.0,
            offset_drift_px: 0.0,
            xs: Vec3::from(xs),
            xs_d: Vec3::from(xs_d),
        };
        let mut m = TrackMeter::default();
        m.seen(&e([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]));
        m.add(e([3.0, 4.0, 0.0], [3.0, 4.0, 0.0]), true);
        m.add(e([0.0, 6.0, 0.0], [0.0, 8.0, 0.0]), false);
        let r = m.result().unwrap();
        assert!((r.still_rms_px - ((25.0 + 64.0) / 2.0_f64).sqrt()).abs() < 1e-12);
        assert!((r.rms_px - 2.0_f64.sqrt()).abs() < 1e-12);
        assert_eq!(r.not_servoing, 1);
    }

    #[test]
    fn percentiles_are_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentiles(&v), Some([50.0, 99.0, 100.0]));
        assert_eq!(percentiles(&[]), None);
    }

    #[test]
    fn the_plan_puts_the_desired_view_on_the_flange_start() {
        let setup = vcc_core::rigs::rig_o().unwrap();
        let model = VccModel::from_setup(&setup).unwrap();
        let centre = vcc_core::robot::placement::workspace_centre("o", &setup);
        let start = vcc_core::robot::placement::facing_pose(&setup, &centre).unwrap();
        let off = Vec3::new(118.0, 20.0, -100.0);
        let plan = TrackPlan::new(&model, &start, off).unwrap();
        let xs_t = model.features_from_point(&plan.target0).unwrap();
        let xs_s = model.features_from_point(&start.t).unwrap();
        assert!((xs_s - xs_t - off).norm() < 1e-6);
        let rig = model.rig();
        let l = rig.left.project(&plan.target0).unwrap() + plan.left_shift;
        assert!((l - rig.left.project(&start.t).unwrap()).norm() < 1e-9);
        // The image shift is not the X_s offset in the right image.
        assert!(
            plan.left_shift.x > 100.0 && plan.left_shift.x < 140.0,
            "{plan:?}"
        );
    }
}
