//! `vcc target`: sets the running controller's servo target through the `Target` service
//! (`vcc_rt::target`): a 3-D goal pose of the marker, or a snapshot of the current camera view
//! ("teach by showing").

use std::io::Write;
use std::time::{Duration, Instant};

use clap::{Args, ValueEnum};
use vcc_core::Vec3;
use vcc_core::so3::exp;
use vcc_ipc::clock::monotonic_ns;
use vcc_ipc::msgs::{
    ControllerStatus, FaultReasons, StereoFeatures, Target, TargetFrame, TargetKind, rotation_rows,
};

use super::Failure;
use super::ipc_common::{self, DomainArg, ipc, sleep_until};
use super::jacobian::parse_vec3;

/// Long help of `vcc target`.
pub const LONG_ABOUT: &str = "\
Sets the servo target of a running vcc-rt (the Target service of the domain).

--position X,Y,Z (m) with --rotvec-deg RX,RY,RZ (the marker's goal rotation R_0o = exp(r) as a \
rotation vector, deg) sends a goal pose of the marker centre, in frame 0 of the rig (--frame rig, \
the default) or in its task frame W (--frame task). --snapshot instead takes the newest \
StereoFeatures frame of the domain's camera and sends its four marker corners as the desired \
pixels (teach by showing: put the marker where it should be, take the snapshot, move it away).

The controller accepts a target only if it could servo to it (every corner in front of both \
cameras, inside both images, valid for the VCC model) and otherwise keeps its reference and \
logs why (`target seq N (pose) rejected ...`; its summary counts rejections by cause). This \
command waits for the controller's subscriber (up to --timeout), sends the target, keeps it \
published for --hold s (the service keeps the last target for a controller that starts later \
only while this process runs) and reads the controller's status meanwhile: exit 0 when the status \
shows no target fault, 1 when it flags the target as invalid or no status arrived, 2 for bad \
arguments.";

/// Frames of a pose target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FrameArg {
    /// Frame 0 of the rig (docs/method.md §1).
    Rig,
    /// The task frame W of the rig.
    Task,
}

/// Arguments of `vcc target`.
#[derive(Debug, Clone, Args)]
pub struct TargetArgs {
    #[command(flatten)]
    domain: DomainArg,
    /// Goal position of the marker centre, m (with --rotvec-deg).
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true,
          value_parser = |s: &str| parse_vec3(s, "m"), requires = "rotvec_deg",
          conflicts_with = "snapshot")]
    position: Option<Vec3>,
    /// Goal rotation of the marker as a rotation vector, deg (`R_0o = exp(r)`).
    #[arg(long, value_name = "RX,RY,RZ", allow_hyphen_values = true,
          value_parser = |s: &str| parse_vec3(s, "deg"), requires = "position")]
    rotvec_deg: Option<Vec3>,
    /// Frame of --position and --rotvec-deg.
    #[arg(long, value_enum, default_value = "rig")]
    frame: FrameArg,
    /// Send the newest camera frame's marker corners as the desired pixels.
    #[arg(long, required_unless_present = "position")]
    snapshot: bool,
    /// Seconds to wait for the controller (and, with --snapshot, for a camera frame).
    #[arg(long, value_name = "S", default_value_t = 10.0)]
    timeout: f64,
    /// Seconds to keep the target published and watch the controller's status.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    hold: f64,
}

/// The node name of `vcc target`.
pub const NODE_NAME: &str = "vcc-target";

fn seconds(v: f64, what: &str) -> Result<Duration, Failure> {
    if !(v.is_finite() && (0.0..=3600.0).contains(&v)) {
        return Err(Failure::usage(anyhow::anyhow!(
            "{what}: must be in [0, 3600] s, got {v}"
        )));
    }
    Ok(Duration::from_secs_f64(v))
}

/// Runs `vcc target`.
pub fn run(args: &TargetArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let timeout = seconds(args.timeout, "--timeout")?;
    let hold = seconds(args.hold, "--hold")?;
    let domain = args.domain.resolve()?;
    let node = ipc_common::start_node(&domain, NODE_NAME)?;
    let topic = ipc_common::open::<Target>(&node, &domain)?;
    let status = ipc_common::open::<ControllerStatus>(&node, &domain)?
        .subscriber(None)
        .map_err(ipc)?;

    let mut target = match (args.position, args.rotvec_deg) {
        (Some(p), Some(rv)) => {
            let r = exp(&rv.map(f64::to_radians));
            Target {
                kind: TargetKind::Pose as u32,
                frame: match args.frame {
                    FrameArg::Rig => TargetFrame::Rig,
                    FrameArg::Task => TargetFrame::Task,
                } as u32,
                position: p.into(),
                rotation: rotation_rows(&r),
                ..Target::default()
            }
        }
        _ => snapshot(&node, &domain, timeout)?,
    };

    let publisher = topic.publisher().map_err(ipc)?;
    let t0 = Instant::now();
    while topic.number_of_subscribers() == 0 {
        if t0.elapsed() > timeout {
            return Err(Failure::other(anyhow::anyhow!(
                "no controller subscribed to the targets of domain `{}` within {} s (is vcc-rt \
                 running with --domain {}?)",
                domain.name(),
                args.timeout,
                domain.name()
            )));
        }
        if !sleep_until(&node, Instant::now() + Duration::from_millis(10))? {
            return Ok(());
        }
    }
    publisher.update_connections().map_err(ipc)?;
    target.seq = 1;
    target.t_ns = monotonic_ns();
    publisher.publish(&target).map_err(ipc)?;
    let kind = if target.kind == TargetKind::Pose as u32 {
        "pose"
    } else {
        "features"
    };
    writeln!(out, "sent target seq 1 ({kind}) on {}", domain.name())?;

    // Watch the status: a status published after the target was sent and taken tells whether
    // the controller flagged it.
    let sent_ns = target.t_ns;
    let end = Instant::now() + hold;
    let mut verdict: Option<bool> = None;
    loop {
        while let Some(s) = status.receive().map_err(ipc)? {
            // Status snapshots come every `status_every` cycles; one 20 ms after sending has
            // seen the target (the loop polls it every cycle).
            if s.msg.t_ns > sent_ns + 20_000_000 {
                verdict = Some(s.msg.faults & FaultReasons::TARGET_INVALID == 0);
            }
        }
        if Instant::now() >= end {
            break;
        }
        if !sleep_until(&node, (Instant::now() + Duration::from_millis(10)).min(end))? {
            break;
        }
    }
    match verdict {
        Some(true) => {
            writeln!(
                out,
                "the controller took the target (no target fault in its status)"
            )?;
            Ok(())
        }
        Some(false) => Err(Failure::other(anyhow::anyhow!(
            "the controller rejected the target (its log and summary say why); its reference is \
             unchanged"
        ))),
        None => Err(Failure::other(anyhow::anyhow!(
            "no controller status within --hold {} s: cannot tell whether the target was taken",
            args.hold
        ))),
    }
}

/// The newest camera frame's marker corners as a features target.
fn snapshot(
    node: &vcc_ipc::IpcNode,
    domain: &vcc_ipc::Domain,
    timeout: Duration,
) -> Result<Target, Failure> {
    let sub = ipc_common::open::<StereoFeatures>(node, domain)?
        .subscriber(None)
        .map_err(ipc)?;
    let t0 = Instant::now();
    loop {
        if let Some((r, _)) = sub.receive_latest().map_err(ipc)? {
            let obs = r.msg.to_observation().map_err(|e| {
                Failure::other(anyhow::anyhow!(
                    "the camera frame seq {} does not show all four marker corners: {e}",
                    r.msg.seq
                ))
            })?;
            let mut t = Target {
                kind: TargetKind::Features as u32,
                ..Target::default()
            };
            t.set_observation(&obs);
            return Ok(t);
        }
        if t0.elapsed() > timeout {
            return Err(Failure::other(anyhow::anyhow!(
                "no camera frame on `{}` within {} s",
                domain.service_name_string(vcc_ipc::ServiceKind::StereoFeatures),
                timeout.as_secs_f64()
            )));
        }
        if !sleep_until(node, Instant::now() + Duration::from_millis(5))? {
            return Err(Failure::other(anyhow::anyhow!("interrupted")));
        }
    }
}
