//! `vcc sim-camera`: the simulated stereo camera and marker detector as a process. Publishes
//! [`StereoFeatures`] of the square marker's corners projected through the true rig, with
//! noise, latency, dropped frames and an optional occluded corner.

use std::collections::VecDeque;
use std::io::Write;
use std::time::{Duration, Instant};

use clap::{Args, ValueEnum};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use vcc_core::marker::CORNERS;
use vcc_core::pose::Pose;
use vcc_core::so3::exp;
use vcc_core::{Mat3, Vec3};
use vcc_ipc::Message;
use vcc_ipc::clock::monotonic_ns;
use vcc_ipc::msgs::{MarkerPose, StereoFeatures};
use vcc_ipc::validate::{MarkerPoseRules, Validator};

use super::ipc_common::{self, DomainArg, deadline, ipc, period_of, sleep_until};
use super::{Failure, SetupArg};

/// Long help of `vcc sim-camera`.
pub const LONG_ABOUT: &str = "\
The simulated stereo camera pair and marker detector as a process (iceoryx2).

At --rate (default 30 Hz) it captures a frame: the four corners c1..c4 of the square marker \
(side 0.15 m, docs/method.md §9) are projected through the TRUE rig (--rig, with its distortion), \
i.i.d. Gaussian noise of --noise px is added to every coordinate, and a corner that is behind a \
camera, outside an image or the --occlude corner is marked invalid (its validity bit cleared). \
A frame is dropped with probability --drop (its frame_id is skipped; seq counts publications). \
The frame is published --latency-ms after its capture on <domain>/camera/stereo_features \
(StereoFeatures: t_capture_ns, t_publish_ns on CLOCK_MONOTONIC, seq, frame_id, 4 points).

Marker pose: the true pose from vcc sim-robot (<domain>/sim/marker_pose) when it is being \
published and fresh (--source auto, the default, or robot); otherwise a scripted smooth path \
about the marker's start pose (the one vcc sim-robot starts with for the same --config or \
--rig: facing both cameras) that moves by up to 5 cm and 15-25 deg (periods 10-25 s).

The rig and the start: --config, a vcc-rt configuration (its rig and [robot] base, `auto` or \
`explicit`, as vcc-rt reads them: one file for vcc-rt, sim-robot and sim-camera), or --rig with \
the automatic base for that rig and the default goal. --config and --rig conflict.

--render: instead of features, the camera pair renders images (the perception process, \
ipc_bridge/python/perception.py, detects the marker in them and publishes the features). Both \
images are drawn through the true rig (intrinsics, distortion, image size): the flange marker is \
ArUco DICT_4X4_50 id 0 (side 0.15 m), with --target-marker also id 1 as the target marker \
(static, or moving along the smooth path of `vcc scenario ur5-track`: `p = p0 + a (1 - cos(2 pi \
f t))` per axis, `R = exp(b (1 - cos(2 pi f_r t))) R0`, with --target-amp, --target-freq, \
--target-rot-amp, --target-rot-freq, t from the first frame, at rest at t = 0; its start p0 is the \
flange marker's start pose shifted by --target-shift, or, with --target-xs-offset DU,DV,DW, the \
point whose composite features are X_s(flange start) - offset, the start of `ur5-track`: a \
follower with that visual offset starts on its goal), with Gaussian sensor noise of --image-noise grey levels, an --exposure-ms exposure \
(t_capture_ns = its middle) and optional --motion-blur (the average of 5 poses over the \
exposure), at --rate, in --format mono8 or bgr8, written in place into a loaned zero-copy sample \
of <domain>/camera/stereo_images. The true corner pixels of both markers are published with the \
same frame_id on the simulation-only <domain>/sim/true_corners. --noise, --latency-ms, --drop and \
--occlude do not apply.

Stops on SIGINT/SIGTERM, after --duration or after --count published frames, removing its \
iceoryx2 resources; on start it removes the stale resources of dead nodes of its domain. Prints \
a status line every second.";

/// Where the marker pose comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Source {
    /// The robot's true-pose service when fresh, else the scripted path.
    Auto,
    /// Only the robot's true-pose service (frames without a fresh pose are not captured).
    Robot,
    /// Only the scripted path.
    Scripted,
}

/// Arguments of `vcc sim-camera`.
#[derive(Debug, Clone, Args)]
pub struct SimCameraArgs {
    #[command(flatten)]
    domain: DomainArg,
    #[command(flatten)]
    setup: SetupArg,
    /// Frame rate, Hz.
    #[arg(long, default_value_t = 30.0, value_name = "HZ")]
    rate: f64,
    /// Pixel noise (standard deviation per coordinate), px.
    #[arg(long, default_value_t = 0.5, value_name = "PX")]
    noise: f64,
    /// Capture-to-publish latency, ms.
    #[arg(long, default_value_t = 33.3, value_name = "MS")]
    latency_ms: f64,
    /// Probability that a frame is dropped.
    #[arg(long, default_value_t = 0.05, value_name = "P")]
    drop: f64,
    /// Mark this corner (1-4) as occluded in every frame.
    #[arg(long, value_name = "CORNER", value_parser = clap::value_parser!(u8).range(1..=4))]
    occlude: Option<u8>,
    /// Marker pose source.
    #[arg(long, value_enum, default_value_t = Source::Auto)]
    source: Source,
    /// Random seed (noise and drops).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Stop after this many seconds (0 = no limit).
    #[arg(long, default_value_t = 0.0, value_name = "S")]
    duration: f64,
    /// Stop after this many published frames (0 = no limit).
    #[arg(long, default_value_t = 0)]
    count: u64,
    /// No status lines.
    #[arg(long)]
    quiet: bool,
    /// Render images (StereoImages) instead of publishing features.
    #[arg(long)]
    render: bool,
    /// Pixel format of the rendered images.
    #[arg(long, value_enum, default_value_t = FormatArg::Mono8, requires = "render")]
    format: FormatArg,
    /// Sensor noise of the rendered images (standard deviation per pixel), grey levels.
    #[arg(long, default_value_t = 2.0, value_name = "DN", requires = "render")]
    image_noise: f64,
    /// Exposure time of the rendered images, ms.
    #[arg(long, default_value_t = 4.0, value_name = "MS", requires = "render")]
    exposure_ms: f64,
    /// Motion blur: average 5 poses over the exposure.
    #[arg(long, requires = "render")]
    motion_blur: bool,
    /// Also draw the target marker (ArUco id 1).
    #[arg(long, value_enum, default_value_t = TargetMarker::None, requires = "render")]
    target_marker: TargetMarker,
    /// Offset of the target marker from the flange marker's start pose, m (frame 0).
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true, default_value = "0.1,0.03,0.25",
          value_parser = |s: &str| super::jacobian::parse_vec3(s, "m"), requires = "render")]
    target_shift: Vec3,
    /// Place the target marker's start where its composite features are `X_s(flange start) -
    /// offset` (px on `(u_l, v_l, u_rv)`, e.g. the paper's 118,20,-100) instead of
    /// --target-shift.
    #[arg(long, value_name = "DU,DV,DW", allow_hyphen_values = true,
          value_parser = |s: &str| super::jacobian::parse_vec3(s, "px"), requires = "render")]
    target_xs_offset: Option<Vec3>,
    /// Amplitudes of the moving target's path per axis of frame 0, m (default: ur5-track's).
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true,
          value_parser = |s: &str| super::jacobian::parse_vec3(s, "m"), requires = "render")]
    target_amp: Option<Vec3>,
    /// Frequencies of the moving target's path per axis, Hz (default: ur5-track's).
    #[arg(long, value_name = "FX,FY,FZ",
          value_parser = |s: &str| super::jacobian::parse_vec3(s, "Hz"), requires = "render")]
    target_freq: Option<Vec3>,
    /// Rotation amplitudes of the moving target (rotation vector in frame 0), deg (default:
    /// ur5-track's).
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true,
          value_parser = |s: &str| super::jacobian::parse_vec3(s, "deg"), requires = "render")]
    target_rot_amp: Option<Vec3>,
    /// Rotation frequencies of the moving target, Hz (default: ur5-track's).
    #[arg(long, value_name = "FX,FY,FZ",
          value_parser = |s: &str| super::jacobian::parse_vec3(s, "Hz"), requires = "render")]
    target_rot_freq: Option<Vec3>,
}

/// Pixel formats of `--format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    /// 8-bit grey.
    Mono8,
    /// 8-bit BGR (equal channels).
    Bgr8,
}

/// The target marker of `--target-marker`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TargetMarker {
    /// No target marker.
    None,
    /// At the flange marker's start pose shifted by --target-shift.
    Static,
    /// Along the smooth path of `vcc scenario ur5-track` (--target-amp, --target-freq,
    /// --target-rot-amp, --target-rot-freq) from the static start.
    Moving,
}

/// The node name of `vcc sim-camera`.
pub const NODE_NAME: &str = "vcc-sim-camera";

/// The scripted marker path: a smooth motion about the marker's start pose (facing the cameras).
#[derive(Debug, Clone, Copy)]
struct ScriptedPath {
    centre: Vec3,
    r0: Mat3,
}

impl ScriptedPath {
    fn new(start: &Pose) -> Self {
        Self {
            centre: start.t,
            r0: start.r,
        }
    }

    fn pose(&self, t: f64) -> (Vec3, Mat3) {
        let tau = std::f64::consts::TAU;
        let p = self.centre
            + Vec3::new(
                0.05 * (tau * 0.10 * t).sin(),
                0.04 * (tau * 0.07 * t + 1.0).sin(),
                0.05 * (tau * 0.05 * t + 2.0).sin(),
            );
        let w = Vec3::new(
            0.15 * (tau * 0.08 * t).sin(),
            0.15 * (tau * 0.06 * t + 0.5).sin(),
            0.25 * (tau * 0.04 * t).sin(),
        );
        (p, exp(&w) * self.r0)
    }
}

/// Runs `vcc sim-camera`.
pub fn run(args: &SimCameraArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let domain = args.domain.resolve()?;
    let (_, any) = args.setup.resolve_any()?;
    let setup = any.scene();
    let doc = &setup.rig;
    let period = period_of(args.rate, "--rate")?;
    if !(args.noise >= 0.0 && args.noise.is_finite()) {
        return Err(Failure::usage(anyhow::anyhow!(
            "--noise: must be >= 0, got {}",
            args.noise
        )));
    }
    if !(args.latency_ms >= 0.0 && args.latency_ms <= 10_000.0) {
        return Err(Failure::usage(anyhow::anyhow!(
            "--latency-ms: must be in [0, 10000], got {}",
            args.latency_ms
        )));
    }
    if !(0.0..1.0).contains(&args.drop) {
        return Err(Failure::usage(anyhow::anyhow!(
            "--drop: must be in [0, 1), got {}",
            args.drop
        )));
    }
    if args.render {
        return run_render(args, &domain, &setup, period, out);
    }
    let latency = Duration::from_secs_f64(args.latency_ms / 1e3);
    let rig = doc.setup.rig;
    let marker = setup.marker;
    let path = ScriptedPath::new(&setup.start);
    let noise = Normal::new(0.0, args.noise.max(f64::MIN_POSITIVE))
        .map_err(|e| Failure::usage(anyhow::anyhow!("--noise: {e}")))?;
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let occluded = args.occlude.map(|c| usize::from(c) - 1);

    let node = ipc_common::start_node(&domain, NODE_NAME)?;
    let feat_topic = ipc_common::open::<StereoFeatures>(&node, &domain)?;
    let feat_pub = feat_topic.publisher().map_err(ipc)?;
    let pose_sub = if args.source == Source::Scripted {
        None
    } else {
        let t = ipc_common::open::<MarkerPose>(&node, &domain)?;
        let s = t.subscriber(None).map_err(ipc)?;
        Some((t, s))
    };
    let mut pose_validator = Validator::<MarkerPose>::new(MarkerPoseRules::DEFAULT);
    let mut latest_pose: Option<MarkerPose> = None;

    writeln!(
        out,
        "sim-camera: {} Hz, rig `{}`, noise {} px, latency {} ms, drop {}, occluded corner {}, \
         publishing {}\n\
         sim-camera: scripted path about {:?} m ({})",
        args.rate,
        doc.name,
        args.noise,
        args.latency_ms,
        args.drop,
        args.occlude.map_or("none".to_owned(), |c| c.to_string()),
        domain.service_name_string(StereoFeatures::SERVICE),
        path.centre.as_slice(),
        setup.base_summary(),
    )?;
    out.flush()?;

    let start = Instant::now();
    let end = deadline(args.duration);
    let mut next_capture = start;
    let mut queue: VecDeque<(Instant, StereoFeatures)> = VecDeque::new();
    let mut frame_id = 0u64;
    let mut seq = 0u64;
    let mut dropped = 0u64;
    let mut no_pose = 0u64;
    let mut invalid_corners = 0u64;
    let mut source_now = "scripted";
    let mut next_status = Duration::from_secs(1);
    let mut done = false;

    while !done {
        let wake = queue
            .front()
            .map_or(next_capture, |(t, _)| (*t).min(next_capture));
        if !sleep_until(&node, wake)? {
            break;
        }
        let now = Instant::now();
        while let Some((t, _)) = queue.front()
            && *t <= now
        {
            let Some((_, mut f)) = queue.pop_front() else {
                break;
            };
            seq += 1;
            f.seq = seq;
            f.t_publish_ns = monotonic_ns().max(f.t_capture_ns);
            feat_pub.publish(&f).map_err(ipc)?;
            if args.count > 0 && seq >= args.count {
                done = true;
                break;
            }
        }
        if done {
            break;
        }
        if now >= next_capture {
            next_capture += period;
            if now > next_capture + period {
                next_capture = now + period;
            }
            let t_capture_ns = monotonic_ns();
            frame_id += 1;
            if let Some((_, sub)) = &pose_sub {
                while let Some(r) = sub.receive().map_err(ipc)? {
                    if pose_validator.accept(&r, t_capture_ns).is_ok() {
                        latest_pose = Some(r.msg);
                    }
                }
            }
            let fresh = latest_pose.filter(|p| {
                t_capture_ns.saturating_sub(p.t_ns) <= MarkerPoseRules::DEFAULT.freshness.max_age_ns
            });
            let pose = match (args.source, fresh) {
                (Source::Scripted, _) | (Source::Auto, None) => {
                    source_now = "scripted";
                    Some(path.pose(start.elapsed().as_secs_f64()))
                }
                (_, Some(p)) => {
                    source_now = "robot";
                    Some((
                        Vec3::from(p.position),
                        vcc_ipc::msgs::rotation_matrix(&p.rotation),
                    ))
                }
                (Source::Robot, None) => {
                    source_now = "none";
                    None
                }
            };
            if let Some((p, r)) = pose {
                let is_dropped = args.drop > 0.0 && rng.random::<f64>() < args.drop;
                let corners = marker.corners(&p, &r);
                let mut f = StereoFeatures {
                    t_capture_ns,
                    frame_id,
                    ..StereoFeatures::default()
                };
                for (i, c) in corners.iter().enumerate().take(CORNERS) {
                    let pair = match (rig.left.project(c), rig.right.project(c)) {
                        (Ok(l), Ok(rr)) if Some(i) != occluded => {
                            let mut l = [l.x, l.y];
                            let mut rr = [rr.x, rr.y];
                            if args.noise > 0.0 {
                                for x in l.iter_mut().chain(rr.iter_mut()) {
                                    *x += noise.sample(&mut rng);
                                }
                            }
                            let inside = rig.left.in_image(&vcc_core::Vec2::new(l[0], l[1]), 0.0)
                                && rig.right.in_image(&vcc_core::Vec2::new(rr[0], rr[1]), 0.0);
                            inside.then_some((l, rr))
                        }
                        _ => None,
                    };
                    if pair.is_none() && Some(i) != occluded {
                        invalid_corners += 1;
                    }
                    f.set_point(i, pair);
                }
                if is_dropped {
                    dropped += 1;
                } else {
                    queue.push_back((now + latency, f));
                }
            } else {
                no_pose += 1;
            }
        }
        if !args.quiet && start.elapsed() >= next_status {
            next_status += Duration::from_secs(1);
            writeln!(
                out,
                "sim-camera: t={:.0} s frames={frame_id} published={seq} dropped={dropped} \
                 corners_lost={invalid_corners} no_pose={no_pose} source={source_now}",
                start.elapsed().as_secs_f64()
            )?;
            out.flush()?;
        }
        if end.is_some_and(|e| Instant::now() >= e) {
            break;
        }
    }
    writeln!(
        out,
        "sim-camera: stopped; {frame_id} frames, {seq} published, {dropped} dropped"
    )?;
    Ok(())
}

/// The flange pose source of the render loop: the robot's true pose (linearly extrapolated from
/// its last two samples for instants inside the exposure) or the scripted path.
struct PoseTrack {
    last: Option<MarkerPose>,
    prev: Option<MarkerPose>,
}

impl PoseTrack {
    fn push(&mut self, p: MarkerPose) {
        if self.last.is_some_and(|l| l.t_ns == p.t_ns) {
            return;
        }
        self.prev = self.last.replace(p);
    }

    /// The pose at `t_ns` (extrapolated from the last two samples; the last one alone if there
    /// is no earlier one).
    fn at(&self, t_ns: u64) -> Option<(Vec3, Mat3)> {
        let l = self.last?;
        let pl = Vec3::from(l.position);
        let rl = vcc_ipc::msgs::rotation_matrix(&l.rotation);
        let Some(p) = self.prev.filter(|p| p.t_ns < l.t_ns) else {
            return Some((pl, rl));
        };
        let s = (t_ns as f64 - l.t_ns as f64) / (l.t_ns - p.t_ns) as f64;
        let s = s.clamp(-2.0, 2.0);
        let pp = Vec3::from(p.position);
        let rp = vcc_ipc::msgs::rotation_matrix(&p.rotation);
        let w = vcc_core::so3::log(&(rl * rp.transpose())).unwrap_or_else(|_| Vec3::zeros());
        Some((pl + (pl - pp) * s, exp(&(w * s)) * rl))
    }
}

/// The target marker's start pose `(p0, R0)`: the flange marker's start rotation, at the start
/// position shifted by --target-shift or, with --target-xs-offset, triangulated (true rig) from
/// `X_s(flange start) - offset`.
fn target_start(
    args: &SimCameraArgs,
    setup: &vcc_rt::redundant::Scene,
) -> Result<(Vec3, Mat3), Failure> {
    let Some(off) = args.target_xs_offset else {
        return Ok((setup.start.t + args.target_shift, setup.start.r));
    };
    let bad = |e: vcc_core::Error| {
        Failure::usage(anyhow::anyhow!(
            "--target-xs-offset {:?}: no target start on this rig ({e})",
            off.as_slice()
        ))
    };
    let model = vcc_core::vcc::VccModel::from_setup(&setup.rig.setup).map_err(bad)?;
    let xs0 = model.features_from_point(&setup.start.t).map_err(bad)?;
    let p = model.triangulate(&(xs0 - off)).map_err(bad)?;
    Ok((p, setup.start.r))
}

/// The moving target's path: `vcc scenario ur5-track`'s default with the given overrides
/// (amplitudes and frequencies finite, frequencies >= 0).
fn target_path(args: &SimCameraArgs) -> Result<vcc_sim::ur5_scenario::TargetPath, Failure> {
    let mut path = vcc_sim::ur5_scenario::TargetPath::default();
    for (name, v, dst, scale, nonneg) in [
        ("--target-amp", args.target_amp, &mut path.amp, 1.0, false),
        ("--target-freq", args.target_freq, &mut path.freq, 1.0, true),
        (
            "--target-rot-amp",
            args.target_rot_amp,
            &mut path.rot_amp,
            1f64.to_radians(),
            false,
        ),
        (
            "--target-rot-freq",
            args.target_rot_freq,
            &mut path.rot_freq,
            1.0,
            true,
        ),
    ] {
        if let Some(v) = v {
            if !v.iter().all(|x| x.is_finite() && (!nonneg || *x >= 0.0)) {
                return Err(Failure::usage(anyhow::anyhow!(
                    "{name}: must be finite{}, got {:?}",
                    if nonneg { " and >= 0" } else { "" },
                    v.as_slice()
                )));
            }
            *dst = v * scale;
        }
    }
    Ok(path)
}

/// `vcc sim-camera --render`: renders both images into loaned zero-copy samples.
fn run_render(
    args: &SimCameraArgs,
    domain: &vcc_ipc::Domain,
    setup: &vcc_rt::redundant::Scene,
    period: Duration,
    out: &mut dyn Write,
) -> Result<(), Failure> {
    use vcc_ipc::msgs::{ImageHeader, ImagePublisher, PixelFormat, StereoImages, TrueCorners};
    use vcc_sim::render::{MarkerDraw, RenderError, Renderer};

    if !(args.image_noise >= 0.0 && args.image_noise.is_finite() && args.image_noise <= 100.0) {
        return Err(Failure::usage(anyhow::anyhow!(
            "--image-noise: must be in [0, 100] grey levels, got {}",
            args.image_noise
        )));
    }
    let period_ms = period.as_secs_f64() * 1e3;
    if !(args.exposure_ms >= 0.0 && args.exposure_ms <= period_ms) {
        return Err(Failure::usage(anyhow::anyhow!(
            "--exposure-ms: must be in [0, {period_ms}] (the frame period), got {}",
            args.exposure_ms
        )));
    }
    let doc = &setup.rig;
    let rig = doc.setup.rig;
    let (w, h) = (rig.left.width, rig.left.height);
    if rig.right.width != w || rig.right.height != h {
        return Err(Failure::usage(anyhow::anyhow!(
            "--render: both cameras must have the same image size (left {w}x{h}, right {}x{})",
            rig.right.width,
            rig.right.height
        )));
    }
    let format = match args.format {
        FormatArg::Mono8 => PixelFormat::Mono8,
        FormatArg::Bgr8 => PixelFormat::Bgr8,
    };
    let probe = ImageHeader {
        width: w,
        height: h,
        format: Some(format),
        ..ImageHeader::default()
    };
    probe.check().map_err(|e| {
        Failure::usage(anyhow::anyhow!(
            "--render: the rig's {w}x{h} images do not fit a StereoImages sample: {e}"
        ))
    })?;
    let marker = setup.marker;
    let path = ScriptedPath::new(&setup.start);
    let target_start = target_start(args, setup)?;
    let target_path = target_path(args)?;
    let target_of = |t: f64| -> Option<(Vec3, Mat3)> {
        match args.target_marker {
            TargetMarker::None => None,
            TargetMarker::Static => Some(target_start),
            TargetMarker::Moving => {
                let (d, _, _) = target_path.position(t);
                Some((target_start.0 + d, target_path.rotation(t) * target_start.1))
            }
        }
    };
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let mut rng_right = ChaCha8Rng::seed_from_u64(args.seed ^ 0x5eed_0f04_1947);
    let exposure_ns = (args.exposure_ms * 1e6).round() as u64;
    let sub_steps: Vec<f64> = if args.motion_blur && exposure_ns > 0 {
        (0..5).map(|k| f64::from(k) / 4.0 - 0.5).collect()
    } else {
        vec![0.0]
    };

    let node = ipc_common::start_node(domain, NODE_NAME)?;
    let img_topic = ipc_common::open::<StereoImages>(&node, domain)?;
    let img_pub = ImagePublisher::new(&img_topic).map_err(ipc)?;
    let truth_topic = ipc_common::open::<TrueCorners>(&node, domain)?;
    let truth_pub = truth_topic.publisher().map_err(ipc)?;
    let pose_sub = if args.source == Source::Scripted {
        None
    } else {
        let t = ipc_common::open::<MarkerPose>(&node, domain)?;
        let s = t.subscriber(None).map_err(ipc)?;
        Some((t, s))
    };
    let mut pose_validator = Validator::<MarkerPose>::new(MarkerPoseRules::DEFAULT);
    let mut track = PoseTrack {
        last: None,
        prev: None,
    };
    let mut left_r = Renderer::new(w, h);
    let mut right_r = Renderer::new(w, h);

    writeln!(
        out,
        "sim-camera: rendering {w}x{h} {} at {} Hz, rig `{}`, image noise {} DN, exposure {} ms{}, \
         target marker {:?}, publishing {} and {}",
        format.name(),
        args.rate,
        doc.name,
        args.image_noise,
        args.exposure_ms,
        if args.motion_blur {
            " with motion blur"
        } else {
            ""
        },
        args.target_marker,
        domain.service_name_string(StereoImages::SERVICE),
        domain.service_name_string(TrueCorners::SERVICE),
    )?;
    out.flush()?;

    let start = Instant::now();
    let t0_ns = monotonic_ns();
    let end = deadline(args.duration);
    let mut next_capture = start;
    let mut frame_id = 0u64;
    let mut seq = 0u64;
    let mut no_pose = 0u64;
    let mut render_ns_max = 0u64;
    let mut render_ns_sum = 0u64;
    let mut source_now;
    let mut next_status = Duration::from_secs(1);
    loop {
        if !sleep_until(&node, next_capture)? {
            break;
        }
        let now = Instant::now();
        next_capture += period;
        if now > next_capture + period {
            next_capture = now + period;
        }
        // t_capture_ns is the middle of the exposure (started exposure/2 ago); the frame is
        // rendered after its end (the sleep below).
        let t_capture_ns = monotonic_ns();
        frame_id += 1;
        if let Some((_, sub)) = &pose_sub {
            while let Some(r) = sub.receive().map_err(ipc)? {
                if pose_validator.accept(&r, t_capture_ns).is_ok() {
                    track.push(r.msg);
                }
            }
        }
        let fresh = track.last.is_some_and(|p| {
            t_capture_ns.saturating_sub(p.t_ns) <= MarkerPoseRules::DEFAULT.freshness.max_age_ns
        });
        let t_rel = |dt_ns: f64| (t_capture_ns as f64 + dt_ns - t0_ns as f64) / 1e9;
        let flange_at = |dt_ns: f64| -> Option<(Vec3, Mat3)> {
            match (args.source, fresh) {
                (Source::Scripted, _) | (Source::Auto, false) => Some(path.pose(t_rel(dt_ns))),
                (_, true) => track.at((t_capture_ns as f64 + dt_ns).max(0.0) as u64),
                (Source::Robot, false) => None,
            }
        };
        source_now = match (args.source, fresh) {
            (Source::Scripted, _) | (Source::Auto, false) => "scripted",
            (_, true) => "robot",
            (Source::Robot, false) => "none",
        };
        let Some((p, r)) = flange_at(0.0) else {
            no_pose += 1;
            continue;
        };
        let mut exposure: Vec<Vec<MarkerDraw>> = Vec::with_capacity(sub_steps.len());
        for s in &sub_steps {
            let dt = s * exposure_ns as f64;
            let mut set = Vec::with_capacity(2);
            if let Some((p, r)) = flange_at(dt) {
                set.push(MarkerDraw {
                    id: setup.aruco_id as usize,
                    half: marker.half,
                    p,
                    r,
                });
            }
            if let Some((p, r)) = target_of(t_rel(dt)) {
                set.push(MarkerDraw {
                    id: 1,
                    half: marker.half,
                    p,
                    r,
                });
            }
            exposure.push(set);
        }
        // Truth: the corners at mid-exposure.
        let mut truth = TrueCorners {
            t_capture_ns,
            frame_id,
            ..TrueCorners::default()
        };
        let mut slot = |base: usize, p: &Vec3, r: &Mat3| {
            for (i, c) in marker.corners(p, r).iter().enumerate() {
                let pair = match (rig.left.project(c), rig.right.project(c)) {
                    (Ok(l), Ok(rr))
                        if rig.left.in_image(&l, 0.0) && rig.right.in_image(&rr, 0.0) =>
                    {
                        Some(([l.x, l.y], [rr.x, rr.y]))
                    }
                    _ => None,
                };
                truth.set_point(base + i, pair);
            }
        };
        slot(0, &p, &r);
        if let Some((tp, tr)) = target_of(t_rel(0.0)) {
            slot(4, &tp, &tr);
        }
        // The exposure's second half passes before the frame is read out.
        std::thread::sleep(Duration::from_nanos(exposure_ns / 2));
        seq += 1;
        let header = ImageHeader {
            t_capture_ns,
            seq,
            frame_id,
            exposure_ns,
            ..probe
        };
        let t_render = monotonic_ns();
        let mut render_result = Ok(());
        let channels = format.channels() as usize;
        // Both images at once (one thread each), each with its own noise stream.
        img_pub
            .publish_with(&header, |_, images| {
                let (left_img, right_img) = (images.left, images.right);
                let (ex, noise) = (&exposure, args.image_noise);
                let (lr, rr) = (&mut left_r, &mut right_r);
                let (rng_l, rng_r) = (&mut rng, &mut rng_right);
                render_result = std::thread::scope(|sc| {
                    let right = sc.spawn(move || {
                        rr.render(&rig.right, ex, noise, rng_r, channels, right_img)
                    });
                    let left = lr.render(&rig.left, ex, noise, rng_l, channels, left_img);
                    let right = right.join().unwrap_or(Err(RenderError::Thread("right")));
                    left.and(right)
                });
            })
            .map_err(ipc)?;
        render_result.map_err(|e| Failure::other(anyhow::anyhow!("render: {e}")))?;
        let took = monotonic_ns().saturating_sub(t_render);
        render_ns_max = render_ns_max.max(took);
        render_ns_sum += took;
        truth.seq = seq;
        truth.t_publish_ns = monotonic_ns();
        truth_pub.publish(&truth).map_err(ipc)?;
        if args.count > 0 && seq >= args.count {
            break;
        }
        if !args.quiet && start.elapsed() >= next_status {
            next_status += Duration::from_secs(1);
            writeln!(
                out,
                "sim-camera: t={:.0} s frames={frame_id} published={seq} no_pose={no_pose} \
                 source={source_now} render_mean={:.2} ms render_max={:.2} ms",
                start.elapsed().as_secs_f64(),
                render_ns_sum as f64 / seq as f64 / 1e6,
                render_ns_max as f64 / 1e6,
            )?;
            out.flush()?;
        }
        if end.is_some_and(|e| Instant::now() >= e) {
            break;
        }
    }
    writeln!(
        out,
        "sim-camera: stopped; {frame_id} frames, {seq} published (render+publish mean {:.2} ms, \
         max {:.2} ms)",
        if seq > 0 {
            render_ns_sum as f64 / seq as f64 / 1e6
        } else {
            0.0
        },
        render_ns_max as f64 / 1e6
    )?;
    Ok(())
}
