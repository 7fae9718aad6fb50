//! `vcc listen`: subscribes to the vcc services, validates every sample and prints what it gets;
//! records features and joint states for `vcc replay`; measures the one-way latency of
//! [`StereoFeatures`]; lists the nodes of a domain.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Args;
use hdrhistogram::Histogram;
use serde_json::{Value, json};
use vcc_ipc::clock::monotonic_ns;
use vcc_ipc::msgs::status::{REJECT_CAUSES, REJECT_NAMES};
use vcc_ipc::msgs::{
    CommandMode, ControllerState, ControllerStatus, FaultReasons, JointCommand, JointState,
    MarkerPose, Message, StereoFeatures, Target,
};
use vcc_ipc::node::{Liveness, list_nodes};
use vcc_ipc::validate::{
    FeatureRules, JointCommandRules, JointStateRules, MarkerPoseRules, StatusRules,
    StereoConsistency, TargetRules, Validate, Validator,
};
use vcc_ipc::{IpcError, IpcNode, ServiceKind, Subscriber};

use super::ipc_common::{self, DomainArg, deadline, ipc};
use super::replay::{Row, write_header, write_row};
use super::{Failure, RigArg};

/// Long help of `vcc listen`.
pub const LONG_ABOUT: &str = "\
Subscribes to the vcc services of a domain, validates every sample and prints what it gets.

Topics (--topics, comma-separated, default all): stereo_features, joint_state, joint_command, \
controller_status, target, marker_pose. Every received sample is validated (vcc_ipc::validate: \
finite values, point count within capacity, pixels inside the --rig's images, the stereo \
consistency of every feature frame with the --rig (epipolar distance within --epipolar-px, \
corners triangulating in front of both cameras and within --max-depth-m, left and right not \
identical: a swapped or duplicated camera is rejected as EpipolarMismatch, DepthImplausible or \
IdenticalImages), joint positions within the UR5's +-2 pi, known modes and states, the \
per-publisher sequence policy (duplicates and sequence numbers that go back are rejected), \
timestamps neither in the future nor too old) and printed as \
`accepted` or `rejected: <ErrorKind>: <message>`. At most --max-rate accepted lines per second \
are printed per topic (0 = all); rejections are always printed. --json prints one JSON object \
per line instead.

--record FILE.csv writes the accepted stereo features and joint states in the format of \
`vcc replay`.

--latency measures the one-way latency of StereoFeatures (receive time minus t_publish_ns, both \
CLOCK_MONOTONIC) while busy-polling, and prints count, p50, p99, p99.9 and max at the end \
(nothing per sample); lost samples count towards --count, and it also stops 2 s after the last \
sample. Use `vcc sim-camera --rate 1000 --latency-ms 0` as the producer for many samples.

--nodes lists the nodes of the domain (name, pid, alive/dead) and exits, without creating a \
node (so without cleaning up dead ones).

Stops after --count samples, after --duration s, or on SIGINT/SIGTERM.";

/// Arguments of `vcc listen`.
#[derive(Debug, Clone, Args)]
pub struct ListenArgs {
    #[command(flatten)]
    domain: DomainArg,
    #[command(flatten)]
    rig: RigArg,
    /// Topics to subscribe to (comma-separated keys, or `all`).
    #[arg(long, default_value = "all", value_delimiter = ',')]
    topics: Vec<String>,
    /// Stop after this many received samples, all topics together (0 = no limit).
    #[arg(long, default_value_t = 0)]
    count: u64,
    /// Stop after this many seconds (0 = no limit).
    #[arg(long, default_value_t = 0.0, value_name = "S")]
    duration: f64,
    /// Print at most this many accepted samples per second and topic (0 = all).
    #[arg(long, default_value_t = 10.0, value_name = "HZ")]
    max_rate: f64,
    /// One JSON object per line.
    #[arg(long)]
    json: bool,
    /// Record accepted stereo features and joint states to this CSV file (for `vcc replay`).
    #[arg(long, value_name = "FILE.csv")]
    record: Option<PathBuf>,
    /// Measure the one-way latency of StereoFeatures (busy-polls; prints only the summary).
    #[arg(long)]
    latency: bool,
    /// Poll period when not busy-polling, microseconds.
    #[arg(long, default_value_t = 200, value_name = "US")]
    poll_us: u64,
    /// List the domain's nodes and exit.
    #[arg(long)]
    nodes: bool,
    /// Stereo consistency: the largest epipolar (Sampson) distance of a feature pair from the
    /// --rig's geometry, px (vcc-rt's `safety.epipolar_px`).
    #[arg(long, default_value_t = StereoConsistency::DEFAULT_EPIPOLAR_PX, value_name = "PX")]
    epipolar_px: f64,
    /// Stereo consistency: the farthest triangulated corner accepted, m (vcc-rt's
    /// `safety.stereo_max_depth_m`).
    #[arg(long, default_value_t = StereoConsistency::DEFAULT_MAX_DEPTH_M, value_name = "M")]
    max_depth_m: f64,
}

/// `--latency` stops after this long without a sample once samples have arrived (the producer
/// finished).
const LATENCY_IDLE_STOP: Duration = Duration::from_secs(2);

/// The node name of `vcc listen`.
pub const NODE_NAME: &str = "vcc-listen";

/// A sample fresh when published (publish time within this of its reference time) but read
/// too late because it was queued before the listener started reading: a connect artefact.
const FRESH_AT_PUBLISH_NS: u64 = 100_000_000;

/// One subscribed topic: subscriber, validator and printing state.
struct Tap<M: Validate> {
    sub: Subscriber<M>,
    validator: Validator<M>,
    next_print: Instant,
    /// When the subscriber was created, ns (CLOCK_MONOTONIC).
    attached_ns: u64,
    /// The first sample's `seq` and whether it was published before the subscriber existed
    /// (the service's history, delivered on connect).
    first: Option<(u64, bool)>,
    /// Samples not reported as rejections because they are artefacts of attaching
    /// mid-stream or of the listener's own lateness ([`Tap::connect_artefact`]).
    connect_skipped: u64,
    /// When the listener last found this topic's queue empty, ns (CLOCK_MONOTONIC; 0 before).
    empty_ns: u64,
}

impl<M: Validate> Tap<M> {
    fn new(node: &IpcNode, domain: &vcc_ipc::Domain, rules: M::Rules) -> Result<Self, Failure> {
        let topic = ipc_common::open::<M>(node, domain)?;
        Ok(Self {
            sub: topic.subscriber(None).map_err(ipc)?,
            validator: Validator::new(rules),
            next_print: Instant::now(),
            attached_ns: monotonic_ns(),
            first: None,
            connect_skipped: 0,
            empty_ns: 0,
        })
    }

    /// Whether a rejection is an artefact of the listener, not a fault of the chain: a stale
    /// sample that was fresh when published but published before this listener started
    /// reading (`ready_ns`: it waited in the queue while the other topics were opened), a
    /// stale sample stamped after the listener last found the queue empty (the listener, not
    /// the chain, was late: descheduled on a loaded machine for longer than the age limit), or
    /// the service's history sample delivered a second time.
    fn connect_artefact(
        &self,
        e: &IpcError,
        seq: u64,
        published_ns: u64,
        ref_ns: u64,
        ready_ns: u64,
    ) -> bool {
        let cause = vcc_ipc::reject::RejectCause::of(e);
        let queued_stale = cause == vcc_ipc::reject::RejectCause::Stale
            && published_ns < ready_ns
            && published_ns.saturating_sub(ref_ns) <= FRESH_AT_PUBLISH_NS;
        let read_late = cause == vcc_ipc::reject::RejectCause::Stale
            && self.empty_ns > 0
            && ref_ns >= self.empty_ns;
        let history_again = cause.is_repeat() && self.first == Some((seq, true));
        queued_stale || read_late || history_again
    }
}

fn describe_features(f: &StereoFeatures, now: u64) -> (String, Value) {
    let mut pts = String::new();
    let mut jp = Vec::new();
    for i in 0..f.n_points.min(8) as usize {
        match f.point(i) {
            Some((l, r)) => {
                pts.push_str(&format!(
                    " p{i}=({:.1},{:.1})|({:.1},{:.1})",
                    l[0], l[1], r[0], r[1]
                ));
                jp.push(json!({"i": i, "left": l, "right": r}));
            }
            None => pts.push_str(&format!(" p{i}=-")),
        }
    }
    let age = now.saturating_sub(f.t_capture_ns) as f64 / 1e6;
    (
        format!(
            "frame={} n={} mask={:#04x} age={age:.1}ms{pts}",
            f.frame_id, f.n_points, f.valid_mask
        ),
        json!({
            "t_capture_ns": f.t_capture_ns, "t_publish_ns": f.t_publish_ns, "frame_id": f.frame_id,
            "n_points": f.n_points, "valid_mask": f.valid_mask, "points": jp,
        }),
    )
}

fn fmt6(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.3}"))
        .collect::<Vec<_>>()
        .join(",")
}

fn mode_name(m: u32) -> &'static str {
    CommandMode::from_u32(m).map_or("?", CommandMode::name)
}

/// A one-line text and a JSON description of a message.
trait Describe: Message {
    fn describe(&self, now: u64) -> (String, Value);
    /// When the sample was published, ns (the sample time but for the features).
    fn published_ns(&self) -> u64 {
        self.t_ns()
    }
}

impl Describe for StereoFeatures {
    fn describe(&self, now: u64) -> (String, Value) {
        describe_features(self, now)
    }
    fn published_ns(&self) -> u64 {
        self.t_publish_ns
    }
}

impl Describe for JointState {
    fn describe(&self, _now: u64) -> (String, Value) {
        (
            format!(
                "q=[{}] qdot=[{}] tau=[{}] mode={} last_command={} lease={:#018x}",
                fmt6(vcc_ipc::msgs::head(&self.q, self.active())),
                fmt6(vcc_ipc::msgs::head(&self.qdot, self.active())),
                fmt6(vcc_ipc::msgs::head(&self.tau, self.active())),
                mode_name(self.mode),
                self.last_command_seq,
                self.lease_session
            ),
            json!({"t_ns": self.t_ns, "joints": self.joints, "q": vcc_ipc::msgs::head(&self.q, self.active()),
                   "qdot": vcc_ipc::msgs::head(&self.qdot, self.active()), "tau": vcc_ipc::msgs::head(&self.tau, self.active()),
                   "mode": self.mode, "last_command_seq": self.last_command_seq,
                   "lease_session": self.lease_session}),
        )
    }
}

impl Describe for JointCommand {
    fn describe(&self, _now: u64) -> (String, Value) {
        (
            format!(
                "mode={} values=[{}] cycle={} state_seq={} session={:#018x}",
                mode_name(self.mode),
                fmt6(vcc_ipc::msgs::head(&self.values, self.active())),
                self.cycle,
                self.state_seq,
                self.session
            ),
            json!({"t_ns": self.t_ns, "mode": self.mode, "joints": self.joints,
                   "values": vcc_ipc::msgs::head(&self.values, self.active()),
                   "cycle": self.cycle, "state_seq": self.state_seq, "session": self.session}),
        )
    }
}

impl Describe for ControllerStatus {
    fn describe(&self, _now: u64) -> (String, Value) {
        (status_text(self), status_json(self))
    }
}

/// A finite number as JSON, `null` otherwise (NaN: the value does not exist).
fn num(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

fn nums(v: &[f64]) -> Value {
    Value::Array(v.iter().map(|x| num(*x)).collect())
}

/// `u64::MAX` ("none yet") as `null`.
fn count(x: u64) -> Value {
    if x == u64::MAX { Value::Null } else { json!(x) }
}

/// `{cause: count}` of the non-zero counts of a `*_rejects` array.
fn by_cause(a: &[u64; REJECT_CAUSES]) -> Value {
    Value::Object(
        REJECT_NAMES
            .iter()
            .zip(a)
            .filter(|(_, n)| **n > 0)
            .map(|(c, n)| ((*c).to_owned(), json!(n)))
            .collect(),
    )
}

/// One line of a [`ControllerStatus`].
pub fn status_text(s: &ControllerStatus) -> String {
    let faults: Vec<&str> = FaultReasons(s.faults).names().collect();
    let why = if s.wait_cause != 0 {
        format!(" ({})", s.wait_cause_name())
    } else {
        String::new()
    };
    let theta = if s.theta_count > 0 {
        format!(" theta_dev={:.3}%", s.theta_rel_dev * 100.0)
    } else {
        String::new()
    };
    format!(
        "state={}{why} controller={} faults=[{}] cycles={} |e_lin|={:.2}px |e_w|={:.4}rad \
         cond_J={:.1} cond_JX={:.1} cmd={}[{}]{theta} rejected f/j/t={}/{}/{} overruns={} \
         compute p50/p99={}/{}us lateness p99={}us last={}->{} ({}) at cycle {}",
        s.state_name(),
        s.controller_name(),
        faults.join(","),
        s.cycles,
        s.e_lin_px,
        s.e_ang_rad,
        s.cond_j,
        s.cond_jx,
        mode_name(s.command_mode),
        fmt6(&s.command),
        s.features_rejected,
        s.joint_states_rejected,
        s.target_rejects.iter().sum::<u64>(),
        s.overruns,
        s.compute_p50_ns / 1000,
        s.compute_p99_ns / 1000,
        s.lateness_p99_ns / 1000,
        ControllerState::from_u32(s.last_from).map_or("?", ControllerState::name),
        ControllerState::from_u32(s.last_to).map_or("?", ControllerState::name),
        s.last_cause_name(),
        s.last_transition_cycle,
    )
}

/// The JSON of a [`ControllerStatus`]: names next to the codes, NaN as `null`.
pub fn status_json(s: &ControllerStatus) -> Value {
    let name = |v: u32| ControllerState::from_u32(v).map_or("unknown", ControllerState::name);
    json!({
        "t_ns": s.t_ns,
        "state": s.state_name(), "state_code": s.state,
        "faults": FaultReasons(s.faults).names().collect::<Vec<_>>(), "fault_bits": s.faults,
        "wait_cause": s.wait_cause_name(), "wait_cause_code": s.wait_cause,
        "last_transition": {
            "from": name(s.last_from), "to": name(s.last_to),
            "cause": s.last_cause_name(), "cause_code": s.last_cause,
            "cycle": s.last_transition_cycle,
        },
        "transitions": s.transitions,
        "controller": s.controller_name(), "controller_code": s.controller,
        "cycles": s.cycles, "period_ns": s.period_ns,
        "overruns": s.overruns, "consecutive_overruns": s.consecutive_overruns,
        "max_consecutive_overruns": s.max_consecutive_overruns,
        "e": nums(&s.e), "e_lin_px": num(s.e_lin_px), "e_ang_rad": num(s.e_ang_rad),
        "cond_j": num(s.cond_j), "cond_jx": num(s.cond_jx), "conditioning": num(s.conditioning),
        "reference": {"xs_px": nums(&s.reference_xs), "rotvec_rad": nums(&s.reference_rotvec),
                      "target_seq": s.target_seq},
        "command": {"mode": mode_name(s.command_mode), "seq": s.command_seq,
                    "values": nums(&s.command)},
        "theta": {"count": s.theta_count, "dev_norm": num(s.theta_dev_norm),
                  "rel_dev": num(s.theta_rel_dev), "max_abs_dev": num(s.theta_max_abs_dev),
                  "masses_kg": nums(&s.theta_masses)},
        "features": {"accepted": s.features_accepted, "rejected": s.features_rejected,
                     "rejects": by_cause(&s.feature_rejects), "last_seq": s.last_features_seq,
                     "age_ns": s.feature_age_last_ns, "age_max_ns": s.feature_age_max_ns,
                     "cycles_since": count(s.cycles_since_features)},
        "joint_states": {"accepted": s.joint_states_accepted,
                         "rejected": s.joint_states_rejected,
                         "rejects": by_cause(&s.joint_state_rejects),
                         "last_seq": s.last_joint_state_seq,
                         "age_ns": count(s.joint_state_age_ns),
                         "cycles_since": count(s.cycles_since_joint_state)},
        "targets": {"accepted": s.targets_accepted, "rejects": by_cause(&s.target_rejects)},
        "commands": {"sent": s.commands_sent, "failed": s.commands_failed},
        "compute_ns": {"last": s.compute_last_ns, "p50": s.compute_p50_ns,
                       "p99": s.compute_p99_ns, "p999": s.compute_p999_ns,
                       "max": s.compute_max_ns},
        "lateness_ns": {"last": s.lateness_last_ns, "p50": s.lateness_p50_ns,
                        "p99": s.lateness_p99_ns, "p999": s.lateness_p999_ns,
                        "max": s.lateness_max_ns},
    })
}

impl Describe for Target {
    fn describe(&self, _now: u64) -> (String, Value) {
        (
            format!(
                "kind={} n={} position=[{:.3},{:.3},{:.3}]",
                self.kind, self.n_points, self.position[0], self.position[1], self.position[2]
            ),
            json!({"t_ns": self.t_ns, "kind": self.kind, "frame": self.frame,
                   "n_points": self.n_points, "position": self.position}),
        )
    }
}

impl Describe for MarkerPose {
    fn describe(&self, _now: u64) -> (String, Value) {
        (
            format!(
                "position=[{:.4},{:.4},{:.4}]",
                self.position[0], self.position[1], self.position[2]
            ),
            json!({"t_ns": self.t_ns, "position": self.position, "rotation": self.rotation}),
        )
    }
}

struct Printer<'a> {
    out: &'a mut dyn Write,
    json: bool,
    min_gap: Option<Duration>,
    record: Option<csv::Writer<BufWriter<File>>>,
    received: u64,
    /// Samples rejected (connect artefacts excluded).
    rejections: u64,
    /// When the listener started reading, ns (CLOCK_MONOTONIC).
    ready_ns: u64,
    /// The image size of the default rig `o` (`Some` when --rig was not changed), for the
    /// rejection hint.
    default_rig: Option<String>,
}

impl Printer<'_> {
    /// Drains one tap; returns the number of samples received.
    fn drain<M: Validate + Describe>(
        &mut self,
        tap: &mut Tap<M>,
        to_row: fn(&M) -> Option<Row>,
    ) -> Result<u64, Failure> {
        let mut n = 0;
        while let Some(r) = tap.sub.receive().map_err(ipc)? {
            n += 1;
            self.received += 1;
            let now = monotonic_ns();
            let (seq, published) = (r.msg.seq(), r.msg.published_ns());
            if tap.first.is_none() {
                tap.first = Some((seq, published < tap.attached_ns));
            }
            let verdict = tap.validator.accept(&r, now);
            let key = M::SERVICE.key();
            if let Err(e) = &verdict
                && tap.connect_artefact(e, seq, published, r.msg.t_ns(), self.ready_ns)
            {
                tap.connect_skipped += 1;
                continue;
            }
            match verdict {
                Ok(a) => {
                    if let (Some(w), Some(row)) = (self.record.as_mut(), to_row(&r.msg)) {
                        write_row(w, &row).map_err(|e| Failure::other(e.into()))?;
                    }
                    let show = match self.min_gap {
                        None => true,
                        Some(gap) => {
                            let t = Instant::now();
                            if t >= tap.next_print {
                                tap.next_print = t + gap;
                                true
                            } else {
                                false
                            }
                        }
                    };
                    if show {
                        let (text, mut j) = r.msg.describe(now);
                        if self.json {
                            j["topic"] = json!(key);
                            j["seq"] = json!(r.msg.seq());
                            j["accepted"] = json!(true);
                            j["missed"] = json!(a.missed);
                            j["new_publisher"] = json!(a.new_publisher);
                            j["restarted"] = json!(a.restarted);
                            writeln!(self.out, "{j}")?;
                        } else {
                            let mut notes = String::new();
                            if a.missed > 0 {
                                notes.push_str(&format!(" (missed {})", a.missed));
                            }
                            if a.new_publisher {
                                notes.push_str(" (new publisher)");
                            }
                            if a.restarted {
                                notes.push_str(" (sequence restarted)");
                            }
                            writeln!(self.out, "{key} seq={} accepted{notes} {text}", r.msg.seq())?;
                        }
                    }
                }
                Err(e) => {
                    self.rejected(key, r.msg.seq(), &e)?;
                    self.rejections += 1;
                }
            }
        }
        tap.empty_ns = monotonic_ns();
        if n > 0 {
            self.out.flush()?;
        }
        Ok(n)
    }

    fn rejected(&mut self, key: &str, seq: u64, e: &IpcError) -> Result<(), Failure> {
        // A pixel outside the image with the default rig: say which size was assumed.
        let hint = match (e, &self.default_rig) {
            (IpcError::PixelOutsideImage { .. }, Some(size)) => format!(
                " (no --rig given: the built-in rig `o` with {size} images was assumed; pass \
                 --rig for your cameras)"
            ),
            _ => String::new(),
        };
        if self.json {
            let j = json!({"topic": key, "seq": seq, "accepted": false, "error": e.kind(),
                           "message": format!("{e}{hint}")});
            writeln!(self.out, "{j}")?;
        } else {
            writeln!(
                self.out,
                "{key} seq={seq} rejected: {}: {e}{hint}",
                e.kind()
            )?;
        }
        Ok(())
    }
}

fn print_nodes(
    domain: &vcc_ipc::Domain,
    json_out: bool,
    out: &mut dyn Write,
) -> Result<(), Failure> {
    let nodes = list_nodes(domain).map_err(ipc)?;
    for n in &nodes {
        let state = match n.liveness {
            Liveness::Alive => "alive",
            Liveness::Dead => "dead",
            Liveness::Inaccessible => "inaccessible",
            Liveness::Undefined => "undefined",
        };
        if json_out {
            writeln!(
                out,
                "{}",
                json!({"name": n.name, "pid": n.pid, "state": state, "id": format!("{:x}", n.id)})
            )?;
        } else {
            writeln!(out, "{} pid={} {state} id={:x}", n.name, n.pid, n.id)?;
        }
    }
    if !json_out {
        writeln!(out, "{} node(s) in domain `{}`", nodes.len(), domain.name())?;
    }
    Ok(())
}

fn run_latency(
    args: &ListenArgs,
    node: &IpcNode,
    domain: &vcc_ipc::Domain,
    rules: FeatureRules,
    out: &mut dyn Write,
) -> Result<(), Failure> {
    let mut tap = Tap::<StereoFeatures>::new(node, domain, rules)?;
    let mut hist = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)
        .map_err(|e| Failure::other(anyhow::anyhow!("histogram: {e}")))?;
    let end = deadline(args.duration);
    let (mut n, mut rejected) = (0u64, 0u64);
    let mut last_check = Instant::now();
    let mut last_sample: Option<Instant> = None;
    writeln!(
        out,
        "listen: measuring one-way latency of {} (busy-poll)",
        domain.service_name_string(ServiceKind::StereoFeatures)
    )?;
    out.flush()?;
    loop {
        if let Some(r) = tap.sub.receive().map_err(ipc)? {
            let now = monotonic_ns();
            let lat = now.saturating_sub(r.msg.t_publish_ns).max(1);
            if tap.validator.accept(&r, now).is_ok() {
                hist.saturating_record(lat);
            } else {
                rejected += 1;
            }
            n += 1;
            last_sample = Some(Instant::now());
            // Lost samples count towards --count, so a lossy run still ends.
            if args.count > 0 && n + tap.validator.stats().missed >= args.count {
                break;
            }
            continue;
        }
        if last_check.elapsed() >= Duration::from_millis(50) {
            last_check = Instant::now();
            if end.is_some_and(|e| Instant::now() >= e) {
                break;
            }
            if last_sample.is_some_and(|t| t.elapsed() >= LATENCY_IDLE_STOP) {
                break;
            }
            if !ipc_common::sleep_until(node, Instant::now())? {
                break;
            }
        }
        std::hint::spin_loop();
    }
    let us = |v: u64| v as f64 / 1e3;
    let s = tap.validator.stats();
    writeln!(
        out,
        "latency StereoFeatures one-way (receive - t_publish), {} samples ({} rejected, {} \
         missed): p50 {:.2} us, p99 {:.2} us, p99.9 {:.2} us, max {:.2} us, mean {:.2} us",
        hist.len(),
        rejected,
        s.missed,
        us(hist.value_at_quantile(0.5)),
        us(hist.value_at_quantile(0.99)),
        us(hist.value_at_quantile(0.999)),
        us(hist.max()),
        hist.mean() / 1e3
    )?;
    Ok(())
}

/// Runs `vcc listen`.
pub fn run(args: &ListenArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let domain = args.domain.resolve()?;
    if args.nodes {
        return print_nodes(&domain, args.json, out);
    }
    let doc = args.rig.load()?;
    for (name, v) in [
        ("--epipolar-px", args.epipolar_px),
        ("--max-depth-m", args.max_depth_m),
    ] {
        if !(v > 0.0 && v.is_finite()) {
            return Err(Failure::usage(anyhow::anyhow!(
                "{name}: must be > 0, got {v}"
            )));
        }
    }
    let feature_rules = FeatureRules::for_rig(&doc.setup.rig)
        .with_stereo_limits(args.epipolar_px, args.max_depth_m);
    let mut want: Vec<ServiceKind> = Vec::new();
    for t in &args.topics {
        if t == "all" {
            want.extend(ServiceKind::ALL);
        } else {
            want.push(ServiceKind::from_key(t).ok_or_else(|| {
                Failure::usage(anyhow::anyhow!(
                    "--topics: unknown topic `{t}` (expected {} or all)",
                    ServiceKind::ALL.map(ServiceKind::key).join(", ")
                ))
            })?);
        }
    }
    let node = ipc_common::start_node(&domain, NODE_NAME)?;
    if args.latency {
        return run_latency(args, &node, &domain, feature_rules, out);
    }
    let has = |k: ServiceKind| want.contains(&k);
    let mut feats = has(ServiceKind::StereoFeatures)
        .then(|| Tap::<StereoFeatures>::new(&node, &domain, feature_rules))
        .transpose()?;
    let mut states = has(ServiceKind::JointState)
        .then(|| Tap::<JointState>::new(&node, &domain, JointStateRules::UR5))
        .transpose()?;
    let mut cmds = has(ServiceKind::JointCommand)
        .then(|| Tap::<JointCommand>::new(&node, &domain, JointCommandRules::UR5))
        .transpose()?;
    let mut status = has(ServiceKind::ControllerStatus)
        .then(|| Tap::<ControllerStatus>::new(&node, &domain, StatusRules::DEFAULT))
        .transpose()?;
    let mut targets = has(ServiceKind::Target)
        .then(|| Tap::<Target>::new(&node, &domain, TargetRules::REFERENCE))
        .transpose()?;
    let mut poses = has(ServiceKind::MarkerPose)
        .then(|| Tap::<MarkerPose>::new(&node, &domain, MarkerPoseRules::DEFAULT))
        .transpose()?;

    let record = match &args.record {
        Some(p) => {
            let f = File::create(p)
                .map_err(|e| Failure::other(anyhow::anyhow!("--record `{}`: {e}", p.display())))?;
            let mut w = csv::Writer::from_writer(BufWriter::new(f));
            write_header(&mut w).map_err(|e| Failure::other(e.into()))?;
            Some(w)
        }
        None => None,
    };
    let listening: Vec<String> = want
        .iter()
        .map(|k| domain.service_name_string(*k))
        .collect();
    if !args.json {
        writeln!(out, "listen: {}", listening.join(" "))?;
        out.flush()?;
    }
    let size = format!(
        "{}x{} px",
        feature_rules.left.width, feature_rules.left.height
    );
    let default_rig = (args.rig.rig == "o").then_some(size);
    if !args.json {
        writeln!(
            out,
            "listen: rig `{}` ({}){}",
            args.rig.rig,
            args.rig.source(),
            default_rig.as_ref().map_or(String::new(), |s| format!(
                ": no --rig given, {s} images assumed; features outside are rejected as \
                 PixelOutsideImage"
            ))
        )?;
    }
    let mut p = Printer {
        out,
        json: args.json,
        min_gap: (args.max_rate > 0.0).then(|| Duration::from_secs_f64(1.0 / args.max_rate)),
        record,
        received: 0,
        rejections: 0,
        ready_ns: monotonic_ns(),
        default_rig,
    };
    let end = deadline(args.duration);
    let poll = Duration::from_micros(args.poll_us);
    loop {
        if let Some(t) = feats.as_mut() {
            p.drain(t, |m| Some(Row::Features(*m)))?;
        }
        if let Some(t) = states.as_mut() {
            p.drain(t, |m| Some(Row::JointState(*m)))?;
        }
        if let Some(t) = cmds.as_mut() {
            p.drain(t, |_| None)?;
        }
        if let Some(t) = status.as_mut() {
            p.drain(t, |_| None)?;
        }
        if let Some(t) = targets.as_mut() {
            p.drain(t, |_| None)?;
        }
        if let Some(t) = poses.as_mut() {
            p.drain(t, |_| None)?;
        }
        if args.count > 0 && p.received >= args.count {
            break;
        }
        if end.is_some_and(|e| Instant::now() >= e) {
            break;
        }
        if !ipc_common::sleep_until(&node, Instant::now() + poll)? {
            break;
        }
    }
    if let Some(mut w) = p.record.take() {
        w.flush()?;
    }
    let skipped: u64 = [
        feats.as_ref().map(|t| t.connect_skipped),
        states.as_ref().map(|t| t.connect_skipped),
        cmds.as_ref().map(|t| t.connect_skipped),
        status.as_ref().map(|t| t.connect_skipped),
        targets.as_ref().map(|t| t.connect_skipped),
        poses.as_ref().map(|t| t.connect_skipped),
    ]
    .into_iter()
    .flatten()
    .sum();
    let summary = format!(
        "listen: {} samples, {} rejected, {skipped} not counted as rejections: artefacts of \
         attaching mid-stream or of the listener's own lateness (fresh samples read late from the \
         queue, the history repeated)",
        p.received, p.rejections
    );
    if args.json {
        eprintln!("{summary}");
    } else {
        writeln!(p.out, "{summary}")?;
    }
    Ok(())
}
