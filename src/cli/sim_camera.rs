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
use vcc_core::marker::{CORNERS, SquareMarker};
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
    let (_, setup) = args.setup.resolve()?;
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
    let latency = Duration::from_secs_f64(args.latency_ms / 1e3);
    let rig = doc.setup.rig;
    let marker = SquareMarker::default();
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
