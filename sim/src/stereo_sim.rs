//! The stereo cameras as the controller sees them: frames at a fixed rate, a latency, Gaussian
//! pixel noise, dropped frames, and the last delivered features held between frames.
//!
//! * **Capture.** Frame k is exposed at `k / rate` s (default 30 Hz); the marker pose is that of
//!   the control tick at or just after that instant (ticks of 1 ms: at most 1 ms late). The
//!   corners are projected through the **true** rig (with its distortion), i.i.d. Gaussian noise
//!   of `noise_px` (default 0.5 px) is added to every corner coordinate of both images, and the
//!   composite features are computed through the controller's (estimated) VCC model
//!   ([`VccModel::marker_features`]).
//! * **Loss.** A frame is dropped with probability `drop_prob` (default 0.05), and lost if a
//!   corner is outside either image or the features cannot be computed (counted separately).
//! * **Latency.** A frame becomes available `latency` s after its exposure (default one frame
//!   period, 1/30 s: transfer and marker detection); the controller always has the newest
//!   available frame (hold-last-value). Before the first delivery the camera holds the frame
//!   primed at t = 0 ([`StereoSim::prime`]: the arm rested at its start before the run).
//!
//! Seeded (ChaCha8): runs are reproducible.

use std::collections::VecDeque;

use rand::SeedableRng as _;
use rand::distr::Distribution as _;
use rand_chacha::ChaCha8Rng;
use vcc_core::marker::{SquareMarker, StereoObservation};
use vcc_core::pose::Pose;
use vcc_core::rigs::RigSetup;
use vcc_core::vcc::{MarkerFeatures, VccModel};
use vcc_core::{Error as CoreError, Vec2};

/// Camera timing and imperfections.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraConfig {
    /// Frame rate, Hz (default 30).
    pub rate_hz: f64,
    /// Exposure-to-availability delay, s (default 1/30).
    pub latency: f64,
    /// Standard deviation of the pixel noise, px (default 0.5).
    pub noise_px: f64,
    /// Probability that a frame is dropped (default 0.05).
    pub drop_prob: f64,
    /// Seed of the noise and drop streams.
    pub seed: u64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            rate_hz: 30.0,
            latency: 1.0 / 30.0,
            noise_px: 0.5,
            drop_prob: 0.05,
            seed: 1,
        }
    }
}

impl CameraConfig {
    /// Ideal cameras: still 30 Hz and the latency, but no noise and no drops.
    pub fn clean() -> Self {
        Self {
            noise_px: 0.0,
            drop_prob: 0.0,
            ..Self::default()
        }
    }
}

/// Frame counts of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CameraStats {
    /// Frames exposed.
    pub captured: usize,
    /// Frames dropped at random.
    pub dropped: usize,
    /// Frames lost because the marker was not fully visible or the features failed.
    pub lost: usize,
    /// Frames delivered to the controller.
    pub delivered: usize,
}

/// The simulated stereo camera pair (see the module docs).
#[derive(Debug, Clone)]
pub struct StereoSim {
    truth: RigSetup,
    model: VccModel,
    marker: SquareMarker,
    cfg: CameraConfig,
    rng: ChaCha8Rng,
    noise: Option<rand_distr::Normal<f64>>,
    pending: VecDeque<(f64, StereoObservation, MarkerFeatures)>,
    held: Option<MarkerFeatures>,
    /// The corner pixels of the held frame (what the classical law uses).
    held_obs: Option<StereoObservation>,
    held_capture: f64,
    next_frame: u64,
    stats: CameraStats,
}

impl StereoSim {
    /// Cameras imaging through `truth`, features computed with `model` (the controller's).
    pub fn new(
        truth: RigSetup,
        model: VccModel,
        marker: SquareMarker,
        cfg: CameraConfig,
    ) -> Result<Self, CoreError> {
        let ok = cfg.rate_hz.is_finite()
            && cfg.rate_hz > 0.0
            && cfg.latency.is_finite()
            && cfg.latency >= 0.0
            && cfg.noise_px.is_finite()
            && cfg.noise_px >= 0.0
            && (0.0..=1.0).contains(&cfg.drop_prob);
        if !ok {
            return Err(CoreError::InvalidParameter);
        }
        let noise = if cfg.noise_px > 0.0 {
            Some(
                rand_distr::Normal::new(0.0, cfg.noise_px)
                    .map_err(|_| CoreError::InvalidParameter)?,
            )
        } else {
            None
        };
        Ok(Self {
            truth,
            model,
            marker,
            cfg,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            noise,
            pending: VecDeque::new(),
            held: None,
            held_obs: None,
            held_capture: f64::NAN,
            next_frame: 0,
            stats: CameraStats::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &CameraConfig {
        &self.cfg
    }

    /// Frame counts so far.
    pub fn stats(&self) -> &CameraStats {
        &self.stats
    }

    /// Exposure time (s) of the held frame (NaN before any).
    pub fn held_capture_time(&self) -> f64 {
        self.held_capture
    }

    /// The noise-free features of a marker pose through the true rig (for the taught goal and
    /// the ground truth), computed with the controller's model.
    pub fn ideal_features(&self, pose: &Pose) -> Result<MarkerFeatures, CoreError> {
        let obs = StereoObservation::project(&self.truth.rig, &self.marker, &pose.t, &pose.r)?;
        self.model.marker_features(&obs)
    }

    /// Holds the noisy features of `pose` as if the camera had been running with the arm at rest
    /// there before t = 0, and sets the next exposure to t = 0.
    ///
    /// Errors: the projection's error if a corner is behind a camera,
    /// [`CoreError::InvalidParameter`] if a corner is outside an image, or the error of
    /// [`VccModel::marker_features`].
    pub fn prime(&mut self, pose: &Pose) -> Result<(), CoreError> {
        let (obs, f) = self.capture(pose)?;
        self.held = Some(f);
        self.held_obs = Some(obs);
        self.held_capture = -self.cfg.latency;
        Ok(())
    }

    /// One exposure: project, check visibility, add noise, compute the features.
    fn capture(&mut self, pose: &Pose) -> Result<(StereoObservation, MarkerFeatures), CoreError> {
        let corners = self.marker.corners(&pose.t, &pose.r);
        let mut obs = StereoObservation {
            left: [Vec2::zeros(); 4],
            right: [Vec2::zeros(); 4],
        };
        for ((c, l), r) in corners
            .iter()
            .zip(obs.left.iter_mut())
            .zip(obs.right.iter_mut())
        {
            let pl = self.truth.rig.left.project(c)?;
            let pr = self.truth.rig.right.project(c).map_err(|e| match e {
                CoreError::BehindCamera { depth, .. } => {
                    CoreError::BehindCamera { camera: 1, depth }
                }
                other => other,
            })?;
            if !(self.truth.rig.left.in_image(&pl, 0.0) && self.truth.rig.right.in_image(&pr, 0.0))
            {
                return Err(CoreError::InvalidParameter);
            }
            *l = pl;
            *r = pr;
        }
        if let Some(d) = &self.noise {
            for px in obs.left.iter_mut().chain(obs.right.iter_mut()) {
                px.x += d.sample(&mut self.rng);
                px.y += d.sample(&mut self.rng);
            }
        }
        Ok((obs, self.model.marker_features(&obs)?))
    }

    /// The noisy corner pixels of the held frame (the same frame as [`StereoSim::tick`]'s
    /// features; `None` before any).
    pub fn held_observation(&self) -> Option<&StereoObservation> {
        self.held_obs.as_ref()
    }

    /// Advances to tick time `t` (s) with the marker at `pose`: exposes the frames due, delivers
    /// those whose latency has passed, and returns the held (newest delivered) features.
    pub fn tick(&mut self, t: f64, pose: &Pose) -> Option<&MarkerFeatures> {
        let period = 1.0 / self.cfg.rate_hz;
        while (self.next_frame as f64) * period <= t + 1e-9 {
            let t_exp = self.next_frame as f64 * period;
            self.next_frame += 1;
            self.stats.captured += 1;
            // the drop draw comes first so that the noise stream does not depend on it
            let u: f64 = rand::Rng::random(&mut self.rng);
            match self.capture(pose) {
                Ok((obs, f)) if u >= self.cfg.drop_prob => {
                    self.pending.push_back((t_exp, obs, f));
                }
                Ok(_) => self.stats.dropped += 1,
                Err(_) => self.stats.lost += 1,
            }
        }
        while let Some((t_exp, obs, f)) = self.pending.front().copied() {
            if t_exp + self.cfg.latency <= t + 1e-9 {
                self.pending.pop_front();
                self.held = Some(f);
                self.held_obs = Some(obs);
                self.held_capture = t_exp;
                self.stats.delivered += 1;
            } else {
                break;
            }
        }
        self.held.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vcc_core::rigs::rig_o;
    use vcc_core::{Mat3, Vec3};

    fn pose(x: f64) -> Pose {
        let s = rig_o().unwrap();
        Pose {
            r: s.world.r * Mat3::identity(),
            t: Vec3::new(x, 0.0, 0.0),
        }
    }

    #[test]
    fn frames_arrive_at_30_hz_one_frame_late_and_are_held() {
        let s = rig_o().unwrap();
        let model = VccModel::from_setup(&s).unwrap();
        let mut cam =
            StereoSim::new(s, model, SquareMarker::default(), CameraConfig::clean()).unwrap();
        cam.prime(&pose(0.0)).unwrap();
        let u0 = cam.ideal_features(&pose(0.0)).unwrap().centre.x;
        // the marker moves 1 mm per 1 ms tick; the held feature is that of the exposure 1/30 s
        // (one frame) or up to two frames before
        for k in 0..=300u32 {
            let t = f64::from(k) * 1e-3;
            let x = f64::from(k) * 1e-3;
            let held = cam.tick(t, &pose(x)).copied().unwrap();
            let t_exp = cam.held_capture_time();
            let age = t - t_exp;
            if k >= 34 {
                assert!(
                    (1.0 / 30.0 - 1e-9..2.0 / 30.0 + 1e-3).contains(&age),
                    "t {t}: age {age}"
                );
                let xs = cam.ideal_features(&pose(t_exp.ceil_ms())).unwrap().centre.x;
                assert!((held.centre.x - xs).abs() < 1e-9, "t {t}");
            } else {
                assert!(
                    (held.centre.x - u0).abs() < 1e-9,
                    "primed frame held at {t}"
                );
            }
        }
        let st = *cam.stats();
        assert_eq!(st.captured, 10);
        assert_eq!(st.delivered, 9);
        assert_eq!(st.dropped + st.lost, 0);
    }

    trait CeilMs {
        fn ceil_ms(self) -> f64;
    }

    impl CeilMs for f64 {
        /// The tick (1 ms grid) at or after an exposure time.
        fn ceil_ms(self) -> f64 {
            (self * 1e3 - 1e-6).ceil() * 1e-3
        }
    }

    #[test]
    fn drops_follow_the_probability_and_noise_is_seeded() {
        let s = rig_o().unwrap();
        let model = VccModel::from_setup(&s).unwrap();
        let cfg = CameraConfig {
            drop_prob: 0.2,
            ..CameraConfig::default()
        };
        let run = |cfg: CameraConfig| {
            let mut cam = StereoSim::new(s, model, SquareMarker::default(), cfg).unwrap();
            cam.prime(&pose(0.0)).unwrap();
            let mut last = Vec3::zeros();
            for k in 0..30_000u32 {
                last = cam.tick(f64::from(k) * 1e-3, &pose(0.0)).unwrap().centre;
            }
            (*cam.stats(), last)
        };
        let (a, la) = run(cfg);
        let (b, lb) = run(cfg);
        assert_eq!((a, la), (b, lb));
        let rate = a.dropped as f64 / a.captured as f64;
        assert!((rate - 0.2).abs() < 0.03, "{rate}");
        let (_, lc) = run(CameraConfig { seed: 2, ..cfg });
        assert!((lc - la).norm() > 0.0);
        // a marker behind a camera or outside the images is lost, not delivered
        let mut cam = StereoSim::new(s, model, SquareMarker::default(), cfg).unwrap();
        assert!(matches!(
            cam.prime(&pose(5.0)),
            Err(CoreError::BehindCamera { camera: 1, .. })
        ));
        let below = Pose {
            t: Vec3::new(0.0, 1.5, 0.0),
            ..pose(0.0)
        };
        assert_eq!(cam.prime(&below), Err(CoreError::InvalidParameter));
        for k in 0..100u32 {
            cam.tick(f64::from(k) * 1e-3, &below);
        }
        assert_eq!(cam.stats().lost, cam.stats().captured - cam.stats().dropped);
    }
}
