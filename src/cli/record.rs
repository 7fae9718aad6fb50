//! `vcc record --out FILE.mcap`: every service of a domain into an MCAP file that Foxglove and
//! PlotJuggler open (JSON messages, one JSON Schema per channel); `vcc replay FILE.mcap` plays
//! its stereo features and joint states back ([`read_mcap`]).
//!
//! The recorder is one more subscriber of each service. Every service has safe overflow
//! ([`vcc_ipc::qos`]): a full subscriber buffer drops its oldest sample, so a slow or stopped
//! recorder loses samples (counted from `seq` gaps and reported) but never blocks a publisher.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use clap::Args;
use serde_json::{Map, Value, json};
use vcc_ipc::clock::monotonic_ns;
use vcc_ipc::msgs::status::{CONTROLLER_NAMES, REJECT_NAMES, cause_name};
use vcc_ipc::msgs::{
    CommandMode, ControllerState, ControllerStatus, ImageHeader, ImageSubscriber, JOINTS,
    JointCommand, JointState, MAX_JOINTS, MAX_POINTS, MarkerPose, Message, StereoFeatures,
    StereoImages, Target, TrueCorners,
};
use vcc_ipc::{Domain, IpcNode, ServiceKind, Subscriber};

use super::Failure;
use super::ipc_common::{self, DomainArg, deadline, ipc};

/// Long help of `vcc record`.
pub const LONG_ABOUT: &str = "\
Records every service of a domain into an MCAP file (Foxglove Studio, PlotJuggler, the mcap \
CLI and libraries open it).

Channels: one per service, topic `<domain>/<service>` (e.g. `vcc/camera/stereo_features`), \
message encoding `json`, schema encoding `jsonschema` (schema name = the iceoryx2 type name, \
e.g. `vcc.StereoFeatures.v1`; every field's description gives its unit). Recorded by default: \
stereo_features, joint_state, joint_command, controller_status, target, marker_pose, \
true_corners (--topics narrows the list). --images adds the camera images (5.5 MB per stereo \
frame) as two channels `<domain>/camera/stereo_images/left` and `.../right` in Foxglove's \
`foxglove.RawImage` JSON form (pixels base64); expect about 200 MB/s at 30 Hz 1280x720 bgr8, \
and lost frames if the disk cannot keep up.

Times: every time is ns on CLOCK_MONOTONIC of the recording machine (not Unix time: Foxglove \
shows the timeline as seconds since boot in 1970). log_time = when vcc record received the \
sample; publish_time = the sample's own time: t_publish_ns for stereo features and true \
corners (their t_capture_ns is in the message), t_ns for the others (sample, command or \
status time), the capture time for images. The file's `vcc` metadata record says so and \
gives the recording's start on both clocks (monotonic_ns and unix_ns) to convert. JSON \
numbers: integers exact (Foxglove's JavaScript reads those above 2^53, e.g. u64::MAX for \
`none yet`, approximately), floats shortest round-trip, NaN and infinities as null.

The recorder is an ordinary subscriber and runs in its own process: iceoryx2's safe overflow \
drops the oldest sample of a full buffer, so a slow recorder loses samples (the summary \
counts them from seq gaps) but never blocks a publisher or the real-time loop. It polls \
every --poll-us (the joint streams' 16-sample buffers last 16 ms at 1 kHz). Stops after \
--duration s or on SIGINT/SIGTERM, and always finishes the file (summary and index).";

/// Arguments of `vcc record`.
#[derive(Debug, Clone, Args)]
pub struct RecordArgs {
    /// The MCAP file to write (overwritten).
    #[arg(long, value_name = "FILE.mcap")]
    out: PathBuf,
    #[command(flatten)]
    domain: DomainArg,
    /// Services to record (comma-separated keys, or `all`; stereo_images only with --images).
    #[arg(long, default_value = "all", value_delimiter = ',')]
    topics: Vec<String>,
    /// Also record the camera images (StereoImages, 5.5 MB per frame).
    #[arg(long)]
    images: bool,
    /// Stop after this many seconds (0 = until SIGINT/SIGTERM).
    #[arg(long, default_value_t = 0.0, value_name = "S")]
    duration: f64,
    /// Poll period, microseconds.
    #[arg(long, default_value_t = 1000, value_name = "US")]
    poll_us: u64,
}

/// The node name of `vcc record`.
pub const NODE_NAME: &str = "vcc-record";

/// The MCAP metadata record's name.
pub const METADATA_NAME: &str = "vcc";

/// A message type recorded as JSON: its fields as a JSON object and each field's description.
pub trait Recorded: Message {
    /// The message as a JSON object (field names as in the Rust struct; a few decoded `*_name`
    /// fields added for reading).
    fn to_json(&self) -> Value;
    /// The time recorded as MCAP `publish_time`, ns, CLOCK_MONOTONIC.
    fn publish_ns(&self) -> u64 {
        self.t_ns()
    }
    /// (field, description with unit) for the JSON Schema.
    const FIELDS: &'static [(&'static str, &'static str)];
    /// The schema's title.
    const TITLE: &'static str;
}

/// A float as JSON (null when not finite).
fn f(x: f64) -> Value {
    serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
}

fn fs(v: &[f64]) -> Value {
    Value::Array(v.iter().map(|x| f(*x)).collect())
}

fn pts(v: &[[f64; 2]; MAX_POINTS]) -> Value {
    Value::Array(v.iter().map(|p| fs(p)).collect())
}

fn mat(v: &[[f64; 3]; 3]) -> Value {
    Value::Array(v.iter().map(|r| fs(r)).collect())
}

const T_CAPTURE: &str = "capture (exposure) time, ns, CLOCK_MONOTONIC";
const T_PUBLISH: &str = "publication time, ns, CLOCK_MONOTONIC";
const SEQ: &str = "publication sequence number, +1 per sample (a gap = lost samples)";
const PX_L: &str =
    "left-image pixels [u, v] per slot, px (x right, y down, origin at the top-left pixel corner)";
const PX_R: &str = "right-image pixels [u, v] per slot, px";
const N_POINTS: &str = "point slots in use (<= 8)";
const MASK: &str = "bit i set = slot i valid";

/// `Recorded` for a point-set message (`StereoFeatures`, `TrueCorners`: the same fields, the same
/// JSON), with its channel title and what its `frame_id` counts.
macro_rules! recorded_point_set {
    ($ty:ty, $title:expr, $frame_id:expr) => {
        impl Recorded for $ty {
            const TITLE: &'static str = $title;
            const FIELDS: &'static [(&'static str, &'static str)] = &[
                ("t_capture_ns", T_CAPTURE),
                ("t_publish_ns", T_PUBLISH),
                ("seq", SEQ),
                ("frame_id", $frame_id),
                ("n_points", N_POINTS),
                ("valid_mask", MASK),
                ("left", PX_L),
                ("right", PX_R),
            ];
            fn to_json(&self) -> Value {
                json!({
                    "t_capture_ns": self.t_capture_ns, "t_publish_ns": self.t_publish_ns,
                    "seq": self.seq, "frame_id": self.frame_id, "n_points": self.n_points,
                    "valid_mask": self.valid_mask, "left": pts(&self.left), "right": pts(&self.right),
                })
            }
            fn publish_ns(&self) -> u64 {
                self.t_publish_ns
            }
        }
    };
}

recorded_point_set!(
    StereoFeatures,
    "Stereo corner features of the marker",
    "camera frame counter"
);
recorded_point_set!(
    TrueCorners,
    "True corner pixels of the rendered markers (simulation)",
    "frame counter of the rendered frame"
);

fn mode_name(m: u32) -> &'static str {
    CommandMode::from_u32(m).map_or("unknown", CommandMode::name)
}

impl Recorded for JointState {
    const TITLE: &'static str = "Measured joint state of the robot";
    const FIELDS: &'static [(&'static str, &'static str)] = &[
        ("t_ns", "sample time, ns, CLOCK_MONOTONIC"),
        ("seq", SEQ),
        ("joints", "number of joints (the length of q, qdot and tau)"),
        ("q", "joint angles, rad"),
        ("qdot", "joint speeds, rad/s"),
        ("tau", "measured (simulation: applied) joint torques, N m"),
        (
            "last_command_seq",
            "seq of the last joint command applied (0 = none)",
        ),
        (
            "lease_session",
            "session id of the controller holding the command lease (0 = none)",
        ),
        ("mode", "command mode of the driver (wire value)"),
        ("mode_name", "command mode of the driver"),
    ];
    fn to_json(&self) -> Value {
        let n = self.active();
        json!({
            "t_ns": self.t_ns, "seq": self.seq, "joints": self.joints, "q": fs(vcc_ipc::msgs::head(&self.q, n)),
            "qdot": fs(vcc_ipc::msgs::head(&self.qdot, n)), "tau": fs(vcc_ipc::msgs::head(&self.tau, n)),
            "last_command_seq": self.last_command_seq,
            "lease_session": self.lease_session, "mode": self.mode,
            "mode_name": mode_name(self.mode),
        })
    }
}

impl Recorded for JointCommand {
    const TITLE: &'static str = "Joint command of the controller";
    const FIELDS: &'static [(&'static str, &'static str)] = &[
        ("t_ns", "time the command was computed, ns, CLOCK_MONOTONIC"),
        ("seq", SEQ),
        ("session", "session id of the controller instance"),
        ("cycle", "controller cycle this command answers"),
        (
            "state_seq",
            "seq of the joint state that cycle used (0 = none)",
        ),
        ("mode", "command mode (wire value)"),
        ("mode_name", "command mode: velocity, torque or hold"),
        ("joints", "number of joints (the length of values)"),
        (
            "values",
            "per joint: rad/s (velocity) or N m (torque); ignored for hold",
        ),
    ];
    fn to_json(&self) -> Value {
        json!({
            "t_ns": self.t_ns, "seq": self.seq, "session": self.session, "cycle": self.cycle,
            "state_seq": self.state_seq, "mode": self.mode, "mode_name": mode_name(self.mode),
            "joints": self.joints, "values": fs(vcc_ipc::msgs::head(&self.values, self.active())),
        })
    }
}

impl Recorded for MarkerPose {
    const TITLE: &'static str = "True marker pose in frame 0 (simulation)";
    const FIELDS: &'static [(&'static str, &'static str)] = &[
        ("t_ns", "time the pose holds at, ns, CLOCK_MONOTONIC"),
        ("seq", SEQ),
        ("position", "marker centre in frame 0, m"),
        (
            "rotation",
            "R_0o row-major (columns = marker axes in frame 0)",
        ),
    ];
    fn to_json(&self) -> Value {
        json!({
            "t_ns": self.t_ns, "seq": self.seq, "position": fs(&self.position),
            "rotation": mat(&self.rotation),
        })
    }
}

impl Recorded for Target {
    const TITLE: &'static str = "Servo target sent to the controller";
    const FIELDS: &'static [(&'static str, &'static str)] = &[
        ("t_ns", "time the target was set, ns, CLOCK_MONOTONIC"),
        ("seq", SEQ),
        ("kind", "target kind (wire value)"),
        ("frame", "pose frame (wire value)"),
        ("n_points", N_POINTS),
        ("valid_mask", MASK),
        ("left", "desired left-image pixels [u, v], px"),
        ("right", "desired right-image pixels [u, v], px"),
        ("position", "goal position of the marker centre, m"),
        ("rotation", "goal rotation R_0o (or R_Wo), row-major"),
    ];
    fn to_json(&self) -> Value {
        json!({
            "t_ns": self.t_ns, "seq": self.seq, "kind": self.kind, "frame": self.frame,
            "n_points": self.n_points, "valid_mask": self.valid_mask,
            "left": pts(&self.left), "right": pts(&self.right),
            "position": fs(&self.position), "rotation": mat(&self.rotation),
        })
    }
}

fn state_name(s: u32) -> &'static str {
    ControllerState::from_u32(s).map_or("unknown", ControllerState::name)
}

fn rejects(a: &[u64]) -> Value {
    let m: Map<String, Value> = REJECT_NAMES
        .iter()
        .zip(a)
        .map(|(n, c)| ((*n).to_owned(), json!(c)))
        .collect();
    Value::Object(m)
}

impl Recorded for ControllerStatus {
    const TITLE: &'static str = "Status of the real-time controller";
    const FIELDS: &'static [(&'static str, &'static str)] = &[
        ("t_ns", "sample time, ns, CLOCK_MONOTONIC"),
        ("seq", SEQ),
        ("state", "controller state (wire value)"),
        ("state_name", "controller state"),
        ("faults", "latched fault bits"),
        ("cycles", "control cycles run"),
        ("overruns", "cycles whose deadline was missed"),
        ("consecutive_overruns", "current run of missed deadlines"),
        (
            "max_consecutive_overruns",
            "longest run of missed deadlines",
        ),
        ("features_accepted", "stereo feature samples accepted"),
        ("features_rejected", "stereo feature samples rejected"),
        ("joint_states_accepted", "joint states accepted"),
        ("joint_states_rejected", "joint states rejected"),
        ("commands_sent", "joint commands published"),
        (
            "commands_failed",
            "joint commands that could not be published",
        ),
        ("period_ns", "control period, ns"),
        ("compute_last_ns", "compute time of the last cycle, ns"),
        ("compute_max_ns", "longest compute time, ns"),
        ("lateness_last_ns", "wake-up lateness of the last cycle, ns"),
        ("lateness_max_ns", "largest wake-up lateness, ns"),
        (
            "feature_age_last_ns",
            "age of the features the last cycle used, ns",
        ),
        ("feature_age_max_ns", "largest feature age used, ns"),
        (
            "last_features_seq",
            "seq of the last accepted stereo features",
        ),
        (
            "last_joint_state_seq",
            "seq of the last accepted joint state",
        ),
        ("controller", "controller kind (index)"),
        ("controller_name", "controller kind"),
        ("command_mode", "mode of the last command (wire value)"),
        ("last_cause", "cause code of the last transition"),
        ("last_cause_name", "cause of the last transition"),
        ("last_from", "state before the last transition (wire value)"),
        ("last_to", "state after the last transition (wire value)"),
        (
            "wait_cause",
            "why it waits, holds or faulted (cause code, 0 while running)",
        ),
        ("wait_cause_name", "why it waits, holds or faulted"),
        ("transitions", "state transitions so far"),
        ("last_transition_cycle", "cycle of the last transition"),
        (
            "target_seq",
            "seq of the target in force (0 = the configured goal)",
        ),
        ("command_seq", "seq of the last joint command"),
        (
            "e",
            "visual error [X_s - X_sd (px, virtual camera image); e_w (rad)]; null without a frame",
        ),
        ("e_lin_px", "|e_lin|, px"),
        ("e_ang_rad", "|e_w|, rad"),
        ("cond_jx", "cond(J_X) of the held frame"),
        ("cond_j", "cond(J(q)) of the robot Jacobian"),
        (
            "conditioning",
            "max(cond J, cond J_X) watched by the safety machine",
        ),
        ("reference_xs", "reference centre feature X_sd, px"),
        (
            "reference_rotvec",
            "reference visual frame R_sd as a rotation vector, rad",
        ),
        (
            "command",
            "last command: rad/s (velocity) or N m (torque); 0 for hold",
        ),
        (
            "theta_count",
            "parameters of the adaptive estimate (0 = none)",
        ),
        ("reserved", "padding, 0"),
        ("theta_dev_norm", "|Theta_hat - Theta_hat(0)| (mixed units)"),
        (
            "theta_rel_dev",
            "|Theta_hat - Theta_hat(0)| / |Theta_hat(0)|",
        ),
        ("theta_max_abs_dev", "max_i |Theta_hat_i - Theta_hat_i(0)|"),
        ("theta_masses", "estimated link masses, kg"),
        ("feature_rejects", "feature rejections by cause"),
        ("joint_state_rejects", "joint-state rejections by cause"),
        ("target_rejects", "target rejections by cause"),
        ("targets_accepted", "targets accepted"),
        ("compute_p50_ns", "compute time p50, ns"),
        ("compute_p99_ns", "compute time p99, ns"),
        ("compute_p999_ns", "compute time p99.9, ns"),
        ("lateness_p50_ns", "wake-up lateness p50, ns"),
        ("lateness_p99_ns", "wake-up lateness p99, ns"),
        ("lateness_p999_ns", "wake-up lateness p99.9, ns"),
        (
            "joint_state_age_ns",
            "age of the newest joint state, ns (u64 max = none yet)",
        ),
        (
            "cycles_since_features",
            "cycles since the last frame (u64 max = none yet)",
        ),
        (
            "cycles_since_joint_state",
            "cycles since the last joint state (u64 max = none yet)",
        ),
    ];
    fn to_json(&self) -> Value {
        let s = self;
        let mut m = json!({
            "t_ns": s.t_ns, "seq": s.seq, "state": s.state, "state_name": state_name(s.state),
            "faults": s.faults, "cycles": s.cycles, "overruns": s.overruns,
            "consecutive_overruns": s.consecutive_overruns,
            "max_consecutive_overruns": s.max_consecutive_overruns,
            "features_accepted": s.features_accepted, "features_rejected": s.features_rejected,
            "joint_states_accepted": s.joint_states_accepted,
            "joint_states_rejected": s.joint_states_rejected,
            "commands_sent": s.commands_sent, "commands_failed": s.commands_failed,
            "period_ns": s.period_ns, "compute_last_ns": s.compute_last_ns,
            "compute_max_ns": s.compute_max_ns, "lateness_last_ns": s.lateness_last_ns,
            "lateness_max_ns": s.lateness_max_ns, "feature_age_last_ns": s.feature_age_last_ns,
            "feature_age_max_ns": s.feature_age_max_ns, "last_features_seq": s.last_features_seq,
            "last_joint_state_seq": s.last_joint_state_seq,
        });
        let more = json!({
            "controller": s.controller,
            "controller_name": CONTROLLER_NAMES.get(s.controller as usize).copied().unwrap_or("unknown"),
            "command_mode": s.command_mode, "last_cause": s.last_cause,
            "last_cause_name": cause_name(s.last_cause).unwrap_or("unknown"),
            "last_from": s.last_from, "last_to": s.last_to, "wait_cause": s.wait_cause,
            "wait_cause_name": cause_name(s.wait_cause).unwrap_or("unknown"),
            "transitions": s.transitions, "last_transition_cycle": s.last_transition_cycle,
            "target_seq": s.target_seq, "command_seq": s.command_seq, "e": fs(&s.e),
            "e_lin_px": f(s.e_lin_px), "e_ang_rad": f(s.e_ang_rad), "cond_jx": f(s.cond_jx),
            "cond_j": f(s.cond_j), "conditioning": f(s.conditioning),
            "reference_xs": fs(&s.reference_xs), "reference_rotvec": fs(&s.reference_rotvec),
            "command": fs(&s.command), "theta_count": s.theta_count, "reserved": s.reserved,
            "theta_dev_norm": f(s.theta_dev_norm), "theta_rel_dev": f(s.theta_rel_dev),
            "theta_max_abs_dev": f(s.theta_max_abs_dev), "theta_masses": fs(&s.theta_masses),
            "feature_rejects": rejects(&s.feature_rejects),
            "joint_state_rejects": rejects(&s.joint_state_rejects),
            "target_rejects": rejects(&s.target_rejects),
            "targets_accepted": s.targets_accepted, "compute_p50_ns": s.compute_p50_ns,
            "compute_p99_ns": s.compute_p99_ns, "compute_p999_ns": s.compute_p999_ns,
            "lateness_p50_ns": s.lateness_p50_ns, "lateness_p99_ns": s.lateness_p99_ns,
            "lateness_p999_ns": s.lateness_p999_ns, "joint_state_age_ns": s.joint_state_age_ns,
            "cycles_since_features": s.cycles_since_features,
            "cycles_since_joint_state": s.cycles_since_joint_state,
        });
        if let (Value::Object(a), Value::Object(b)) = (&mut m, more) {
            a.extend(b);
        }
        m
    }
}

/// The JSON Schema of a value shaped like `sample` (types inferred: integers, numbers that may
/// be null, strings, arrays, objects), with `fields` as the top-level descriptions.
pub fn json_schema(title: &str, type_name: &str, sample: &Value, fields: &[(&str, &str)]) -> Value {
    fn infer(v: &Value) -> Value {
        match v {
            Value::Number(n) if n.is_f64() => json!({"type": ["number", "null"]}),
            Value::Number(_) => json!({"type": "integer"}),
            // A float that was not finite in the sample.
            Value::Null => json!({"type": ["number", "null"]}),
            Value::Bool(_) => json!({"type": "boolean"}),
            Value::String(_) => json!({"type": "string"}),
            Value::Array(a) => {
                let items = a.first().map_or(json!({}), infer);
                json!({"type": "array", "items": items, "minItems": a.len(), "maxItems": a.len()})
            }
            Value::Object(o) => {
                let props: Map<String, Value> =
                    o.iter().map(|(k, v)| (k.clone(), infer(v))).collect();
                json!({"type": "object", "properties": props})
            }
        }
    }
    let mut s = infer(sample);
    if let Some(Value::Object(props)) = s.get_mut("properties") {
        for (k, d) in fields {
            if let Some(Value::Object(p)) = props.get_mut(*k) {
                p.insert("description".into(), json!(d));
            }
        }
    }
    if let Value::Object(o) = &mut s {
        o.insert("title".into(), json!(format!("{type_name}: {title}")));
        o.insert(
            "$schema".into(),
            json!("https://json-schema.org/draft/2020-12/schema"),
        );
    }
    s
}

/// An MCAP error (exit code 1).
fn mcap_err(what: &str, e: mcap::McapError) -> Failure {
    Failure::other(anyhow::anyhow!("{what}: {e}"))
}

/// The MCAP file being written: one channel per recorded stream.
pub struct McapOut<W: Write + std::io::Seek> {
    w: mcap::Writer<W>,
    /// Messages written.
    pub messages: u64,
}

impl<W: Write + std::io::Seek> McapOut<W> {
    /// Starts an MCAP file (profile empty, no compression) with the `vcc` metadata record.
    pub fn new(sink: W, domain: &str) -> Result<Self, Failure> {
        let opts = mcap::WriteOptions::new()
            .compression(None)
            .profile("")
            .library(format!("vcc-servo {}", env!("CARGO_PKG_VERSION")));
        let mut w = opts.create(sink).map_err(|e| mcap_err("mcap", e))?;
        let unix_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let metadata: BTreeMap<String, String> = [
            ("domain", domain.to_owned()),
            ("clock", "CLOCK_MONOTONIC".into()),
            ("time_unit", "ns".into()),
            (
                "log_time",
                "receive time by vcc record, ns, CLOCK_MONOTONIC".into(),
            ),
            (
                "publish_time",
                "the sample's time, ns, CLOCK_MONOTONIC: t_publish_ns (stereo_features, \
                 true_corners), the capture time (images), t_ns (the others)"
                    .into(),
            ),
            ("start_monotonic_ns", monotonic_ns().to_string()),
            ("start_unix_ns", unix_ns.to_string()),
            (
                "units",
                "px (pixels), rad, rad/s, N m, m, kg; see each schema's descriptions".into(),
            ),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v))
        .collect();
        w.write_metadata(&mcap::records::Metadata {
            name: METADATA_NAME.into(),
            metadata,
        })
        .map_err(|e| mcap_err("mcap metadata", e))?;
        Ok(Self { w, messages: 0 })
    }

    /// Adds a JSON channel with its JSON Schema; returns the channel id.
    pub fn channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &Value,
        metadata: &[(&str, &str)],
    ) -> Result<u16, Failure> {
        let data = serde_json::to_vec(schema).map_err(|e| Failure::other(e.into()))?;
        let sid = self
            .w
            .add_schema(schema_name, "jsonschema", &data)
            .map_err(|e| mcap_err("mcap schema", e))?;
        let md: BTreeMap<String, String> = metadata
            .iter()
            .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
            .collect();
        self.w
            .add_channel(sid, topic, "json", &md)
            .map_err(|e| mcap_err("mcap channel", e))
    }

    /// Adds the channel of message type `M` on `topic`.
    pub fn channel_of<M: Recorded>(&mut self, topic: &str) -> Result<u16, Failure> {
        let schema = json_schema(M::TITLE, M::TYPE_NAME, &M::default().to_json(), M::FIELDS);
        self.channel(
            topic,
            M::TYPE_NAME,
            &schema,
            &[
                ("service", M::SERVICE.suffix()),
                ("type_name", M::TYPE_NAME),
            ],
        )
    }

    /// Writes one message.
    pub fn write(
        &mut self,
        channel: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), Failure> {
        self.w
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence,
                    log_time,
                    publish_time,
                },
                data,
            )
            .map_err(|e| mcap_err("mcap write", e))?;
        self.messages += 1;
        Ok(())
    }

    /// Writes message `m` (received at `log_time`) on `channel`.
    pub fn write_msg<M: Recorded>(
        &mut self,
        channel: u16,
        log_time: u64,
        m: &M,
    ) -> Result<usize, Failure> {
        let data = serde_json::to_vec(&m.to_json()).map_err(|e| Failure::other(e.into()))?;
        self.write(channel, m.seq() as u32, log_time, m.publish_ns(), &data)?;
        Ok(data.len())
    }

    /// Writes the summary and index and returns the sink.
    pub fn finish(mut self) -> Result<W, Failure> {
        self.w.finish().map_err(|e| mcap_err("mcap finish", e))?;
        Ok(self.w.into_inner())
    }
}

/// Per-stream counts of a recording.
#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    messages: u64,
    lost: u64,
    bytes: u64,
    last_seq: Option<u64>,
}

impl Counts {
    fn add(&mut self, seq: u64, bytes: usize) {
        self.messages += 1;
        self.bytes += bytes as u64;
        if let Some(last) = self.last_seq
            && seq > last + 1
        {
            self.lost += seq - last - 1;
        }
        self.last_seq = Some(seq);
    }
}

/// One recorded service.
struct Tap<M: Recorded> {
    sub: Subscriber<M>,
    channel: u16,
    counts: Counts,
}

impl<M: Recorded> Tap<M> {
    fn new(
        node: &IpcNode,
        domain: &Domain,
        out: &mut McapOut<BufWriter<File>>,
    ) -> Result<Self, Failure> {
        let topic = ipc_common::open::<M>(node, domain)?;
        let sub = topic.subscriber(None).map_err(ipc)?;
        let channel = out.channel_of::<M>(&domain.service_name_string(M::SERVICE))?;
        Ok(Self {
            sub,
            channel,
            counts: Counts::default(),
        })
    }

    fn drain(&mut self, out: &mut McapOut<BufWriter<File>>) -> Result<(), Failure> {
        while let Some(r) = self.sub.receive().map_err(ipc)? {
            let n = out.write_msg(self.channel, monotonic_ns(), &r.msg)?;
            self.counts.add(r.msg.seq(), n);
        }
        Ok(())
    }
}

/// Standard base64 (RFC 4648, with padding).
pub fn base64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(data.len().div_ceil(3) * 4);
    for c in data.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= c.len() {
                s.push(char::from(A[(n >> (18 - 6 * k)) as usize & 63]));
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// A camera image in Foxglove's `foxglove.RawImage` JSON form.
fn raw_image(h: &ImageHeader, side: &str, pixels: &[u8]) -> Value {
    json!({
        "timestamp": {"sec": h.t_capture_ns / 1_000_000_000, "nsec": h.t_capture_ns % 1_000_000_000},
        "frame_id": side,
        "width": h.width,
        "height": h.height,
        "encoding": h.format.map_or("unknown", |p| p.name()),
        "step": h.stride(),
        "data": base64(pixels),
    })
}

/// The JSON Schema of `foxglove.RawImage`.
fn raw_image_schema() -> Value {
    json!({
        "title": "foxglove.RawImage",
        "type": "object",
        "properties": {
            "timestamp": {"type": "object", "description": "capture time (CLOCK_MONOTONIC, not Unix time)",
                "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0}}},
            "frame_id": {"type": "string", "description": "left or right"},
            "width": {"type": "integer", "description": "px"},
            "height": {"type": "integer", "description": "px"},
            "encoding": {"type": "string", "description": "mono8 or bgr8"},
            "step": {"type": "integer", "description": "bytes per row"},
            "data": {"type": "string", "contentEncoding": "base64", "description": "pixels"}
        }
    })
}

struct ImageTap {
    sub: ImageSubscriber,
    channels: [u16; 2],
    counts: Counts,
}

impl ImageTap {
    fn drain(&mut self, out: &mut McapOut<BufWriter<File>>) -> Result<(), Failure> {
        loop {
            let log_time = monotonic_ns();
            let got = self
                .sub
                .receive_with(
                    |h: &ImageHeader, im: vcc_ipc::msgs::images::ImagesRef<'_>, _| {
                        let l = serde_json::to_vec(&raw_image(h, "left", im.left));
                        let r = serde_json::to_vec(&raw_image(h, "right", im.right));
                        (*h, l, r)
                    },
                )
                .map_err(ipc)?;
            let Some((h, l, r)) = got else { return Ok(()) };
            let mut n = 0;
            for (ch, d) in self.channels.into_iter().zip([l, r]) {
                let d = d.map_err(|e| Failure::other(e.into()))?;
                out.write(ch, h.seq as u32, log_time, h.t_capture_ns, &d)?;
                n += d.len();
            }
            self.counts.add(h.seq, n);
        }
    }
}

/// Runs `vcc record`.
pub fn run(args: &RecordArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let domain = args.domain.resolve()?;
    let mut want: Vec<ServiceKind> = Vec::new();
    for t in &args.topics {
        if t == "all" {
            want.extend(
                ServiceKind::ALL
                    .into_iter()
                    .filter(|k| *k != ServiceKind::StereoImages),
            );
        } else {
            want.push(ServiceKind::from_key(t).ok_or_else(|| {
                Failure::usage(anyhow::anyhow!(
                    "--topics: unknown topic `{t}` (expected {} or all)",
                    ServiceKind::ALL.map(ServiceKind::key).join(", ")
                ))
            })?);
        }
    }
    if args.images {
        want.push(ServiceKind::StereoImages);
    } else if want.contains(&ServiceKind::StereoImages) {
        return Err(Failure::usage(anyhow::anyhow!(
            "--topics: stereo_images is recorded only with --images"
        )));
    }
    if args.poll_us == 0 || args.poll_us > 1_000_000 {
        return Err(Failure::usage(anyhow::anyhow!(
            "--poll-us: must be in 1..=1000000, got {}",
            args.poll_us
        )));
    }
    let has = |k: ServiceKind| want.contains(&k);
    let file = File::create(&args.out)
        .map_err(|e| Failure::other(anyhow::anyhow!("--out `{}`: {e}", args.out.display())))?;
    let mut mc = McapOut::new(BufWriter::with_capacity(1 << 20, file), domain.name())?;
    let node = ipc_common::start_node(&domain, NODE_NAME)?;
    macro_rules! tap {
        ($k:expr, $t:ty) => {
            has($k)
                .then(|| Tap::<$t>::new(&node, &domain, &mut mc))
                .transpose()?
        };
    }
    let mut feats = tap!(ServiceKind::StereoFeatures, StereoFeatures);
    let mut states = tap!(ServiceKind::JointState, JointState);
    let mut cmds = tap!(ServiceKind::JointCommand, JointCommand);
    let mut status = tap!(ServiceKind::ControllerStatus, ControllerStatus);
    let mut targets = tap!(ServiceKind::Target, Target);
    let mut poses = tap!(ServiceKind::MarkerPose, MarkerPose);
    let mut corners = tap!(ServiceKind::TrueCorners, TrueCorners);
    let mut images = if has(ServiceKind::StereoImages) {
        let topic = ipc_common::open::<StereoImages>(&node, &domain)?;
        let sub = ImageSubscriber::new(&topic).map_err(ipc)?;
        let base = domain.service_name_string(ServiceKind::StereoImages);
        let schema = raw_image_schema();
        let md = [
            ("service", ServiceKind::StereoImages.suffix()),
            ("type_name", StereoImages::TYPE_NAME),
        ];
        let l = mc.channel(&format!("{base}/left"), "foxglove.RawImage", &schema, &md)?;
        let r = mc.channel(&format!("{base}/right"), "foxglove.RawImage", &schema, &md)?;
        Some(ImageTap {
            sub,
            channels: [l, r],
            counts: Counts::default(),
        })
    } else {
        None
    };
    writeln!(
        out,
        "record: {} -> `{}`",
        want.iter()
            .map(|k| domain.service_name_string(*k))
            .collect::<Vec<_>>()
            .join(" "),
        args.out.display()
    )?;
    out.flush()?;
    let end = deadline(args.duration);
    let poll = Duration::from_micros(args.poll_us);
    let started = Instant::now();
    let mut stopped = false;
    loop {
        let t = Instant::now();
        macro_rules! drain {
            ($($x:ident),*) => { $( if let Some(x) = $x.as_mut() { x.drain(&mut mc)?; } )* };
        }
        drain!(feats, states, cmds, status, targets, poses, corners, images);
        if end.is_some_and(|e| Instant::now() >= e) {
            break;
        }
        if !ipc_common::sleep_until(&node, t + poll)? {
            stopped = true;
            break;
        }
    }
    let elapsed = started.elapsed().as_secs_f64();
    let mut lines = Vec::new();
    macro_rules! report {
        ($($x:ident: $k:expr),*) => { $( if let Some(x) = $x.as_ref() {
            lines.push(format!("  {}: {} messages, {} lost, {} bytes", $k.key(), x.counts.messages, x.counts.lost, x.counts.bytes));
        } )* };
    }
    report!(feats: ServiceKind::StereoFeatures, states: ServiceKind::JointState,
        cmds: ServiceKind::JointCommand, status: ServiceKind::ControllerStatus,
        targets: ServiceKind::Target, poses: ServiceKind::MarkerPose,
        corners: ServiceKind::TrueCorners, images: ServiceKind::StereoImages);
    let messages = mc.messages;
    let mut sink = mc.finish()?;
    sink.flush()?;
    let size = std::fs::metadata(&args.out).map_or(0, |m| m.len());
    writeln!(
        out,
        "record: {messages} messages in {elapsed:.1} s, {size} bytes to `{}`{}",
        args.out.display(),
        if stopped { " (stopped by signal)" } else { "" }
    )?;
    for l in lines {
        writeln!(out, "{l}")?;
    }
    Ok(())
}

fn get<'a>(o: &'a Value, k: &str) -> Result<&'a Value, String> {
    o.get(k).ok_or_else(|| format!("no field `{k}`"))
}

fn u64_of(o: &Value, k: &str) -> Result<u64, String> {
    get(o, k)?
        .as_u64()
        .ok_or_else(|| format!("`{k}`: not an unsigned integer"))
}

fn u32_of(o: &Value, k: &str) -> Result<u32, String> {
    u32::try_from(u64_of(o, k)?).map_err(|_| format!("`{k}`: above u32"))
}

/// A JSON number, or null (a non-finite value recorded) as NaN.
fn f64_of(v: &Value, k: &str) -> Result<f64, String> {
    match v {
        Value::Null => Ok(f64::NAN),
        _ => v.as_f64().ok_or_else(|| format!("`{k}`: not a number")),
    }
}

fn arr_of<const N: usize>(v: &Value, k: &str) -> Result<[f64; N], String> {
    let a = v.as_array().ok_or_else(|| format!("`{k}`: not an array"))?;
    if a.len() != N {
        return Err(format!("`{k}`: {} values, expected {N}", a.len()));
    }
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(a) {
        *o = f64_of(x, k)?;
    }
    Ok(out)
}

fn points_of(o: &Value, k: &str) -> Result<[[f64; 2]; MAX_POINTS], String> {
    let a = get(o, k)?
        .as_array()
        .ok_or_else(|| format!("`{k}`: not an array"))?;
    if a.len() != MAX_POINTS {
        return Err(format!("`{k}`: {} points, expected {MAX_POINTS}", a.len()));
    }
    let mut out = [[0.0; 2]; MAX_POINTS];
    for (o, p) in out.iter_mut().zip(a) {
        *o = arr_of::<2>(p, k)?;
    }
    Ok(out)
}

/// Decodes a recorded `vcc.StereoFeatures.v1` JSON message.
pub fn features_of_json(o: &Value) -> Result<StereoFeatures, String> {
    Ok(StereoFeatures {
        t_capture_ns: u64_of(o, "t_capture_ns")?,
        t_publish_ns: u64_of(o, "t_publish_ns")?,
        seq: u64_of(o, "seq")?,
        frame_id: u64_of(o, "frame_id")?,
        n_points: u32_of(o, "n_points")?,
        valid_mask: u32_of(o, "valid_mask")?,
        left: points_of(o, "left")?,
        right: points_of(o, "right")?,
    })
}

/// `joints` values of `k` (a JSON array of exactly that length) in a wire array, the rest 0.
fn joints_of(o: &Value, k: &str, joints: usize) -> Result<[f64; MAX_JOINTS], String> {
    let a = get(o, k)?
        .as_array()
        .ok_or_else(|| format!("`{k}`: not an array"))?;
    if a.len() != joints {
        return Err(format!("`{k}`: {} values, expected {joints}", a.len()));
    }
    let mut out = [0.0; MAX_JOINTS];
    for (d, x) in out.iter_mut().zip(a) {
        *d = f64_of(x, k)?;
    }
    Ok(out)
}

/// Decodes a recorded `vcc.JointState.v3` JSON message (or a `v2` one: no `joints`, 6 values).
pub fn joint_state_of_json(o: &Value) -> Result<JointState, String> {
    let joints = match o.get("joints") {
        Some(_) => u32_of(o, "joints")?,
        None => JOINTS as u32,
    };
    if joints == 0 || joints as usize > MAX_JOINTS {
        return Err(format!("`joints`: {joints}, expected 1..={MAX_JOINTS}"));
    }
    let n = joints as usize;
    Ok(JointState {
        t_ns: u64_of(o, "t_ns")?,
        seq: u64_of(o, "seq")?,
        joints,
        q: joints_of(o, "q", n)?,
        qdot: joints_of(o, "qdot", n)?,
        tau: joints_of(o, "tau", n)?,
        last_command_seq: u64_of(o, "last_command_seq")?,
        lease_session: u64_of(o, "lease_session")?,
        mode: u32_of(o, "mode")?,
    })
}

/// What [`read_mcap`] found: the replayable samples and the messages of other channels.
#[derive(Debug, Default)]
pub struct McapContent {
    /// Stereo features and joint states, in file order.
    pub rows: Vec<super::replay::Row>,
    /// Messages of channels that are not replayed, by schema name.
    pub skipped: BTreeMap<String, u64>,
}

/// Reads the stereo features (schema `vcc.StereoFeatures.v1`) and joint states
/// (`vcc.JointState.v3`, or the 6-joint `v2` of older recordings) of an MCAP file, whatever their topics; errors name the message.
pub fn read_mcap(path: &Path) -> Result<McapContent, String> {
    let buf = std::fs::read(path).map_err(|e| format!("cannot read `{}`: {e}", path.display()))?;
    let stream =
        mcap::MessageStream::new(&buf).map_err(|e| format!("`{}`: {e}", path.display()))?;
    let mut c = McapContent::default();
    for (k, m) in stream.enumerate() {
        let m = m.map_err(|e| format!("`{}`: message {k}: {e}", path.display()))?;
        let schema = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
        let is_f = schema == StereoFeatures::TYPE_NAME;
        let is_j = schema == JointState::TYPE_NAME || schema == "vcc.JointState.v2";
        if !(is_f || is_j) {
            *c.skipped.entry(schema.to_owned()).or_insert(0) += 1;
            continue;
        }
        let where_ = || format!("`{}`: message {k} on `{}`", path.display(), m.channel.topic);
        if m.channel.message_encoding != "json" {
            return Err(format!(
                "{}: message encoding `{}`, expected json",
                where_(),
                m.channel.message_encoding
            ));
        }
        let v: Value = serde_json::from_slice(&m.data).map_err(|e| format!("{}: {e}", where_()))?;
        let row = if is_f {
            super::replay::Row::Features(
                features_of_json(&v).map_err(|e| format!("{}: {e}", where_()))?,
            )
        } else {
            super::replay::Row::JointState(
                joint_state_of_json(&v).map_err(|e| format!("{}: {e}", where_()))?,
            )
        };
        c.rows.push(row);
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::replay::Row;
    use vcc_ipc::msgs::joint_array;

    #[test]
    fn base64_matches_rfc4648() {
        for (i, o) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(i.as_bytes()), o, "{i}");
        }
    }

    /// Written with the mcap crate, read back with it: every field bit for bit, the channels,
    /// schemas and times as written.
    #[test]
    fn features_and_joint_states_round_trip_through_mcap() {
        let dir = std::env::temp_dir().join(format!("vcc-record-rt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("rt.mcap");
        let mut feats = Vec::new();
        let mut js = Vec::new();
        let mut mc = McapOut::new(BufWriter::new(File::create(&path).unwrap()), "rt").unwrap();
        let cf = mc
            .channel_of::<StereoFeatures>("rt/camera/stereo_features")
            .unwrap();
        let cj = mc.channel_of::<JointState>("rt/robot/joint_state").unwrap();
        let cs = mc
            .channel_of::<ControllerStatus>("rt/controller/status")
            .unwrap();
        for k in 0..50u64 {
            let x = k as f64;
            let mut f = StereoFeatures {
                t_capture_ns: 1_000_000_000 + k * 33_000_000,
                t_publish_ns: 1_002_000_000 + k * 33_000_000,
                seq: k + 1,
                frame_id: k + 7,
                n_points: 4,
                valid_mask: 0b1011,
                ..Default::default()
            };
            for i in 0..4 {
                f.left[i] = [100.0 + x / 3.0 + i as f64, 200.0 - x * 0.1];
                f.right[i] = [90.0 + 1.0 / (x + 1.0), 201.0 + x.sqrt()];
            }
            f.left[5] = [f64::NAN, 0.0];
            let n = if k % 2 == 0 { 6 } else { 7 };
            let j = JointState {
                t_ns: 1_000_000_000 + k * 1_000_000,
                seq: k + 100,
                joints: n as u32,
                q: joint_array(&[x.sin(), x.cos(), -x / 7.0, 1e-17 * x, 3.0, -2.5, 0.25 * x][..n]),
                qdot: joint_array(&[0.1 / (x + 3.0); JOINTS]),
                tau: joint_array(&[f64::MIN_POSITIVE, -0.0, 1.0, 2.0, 3.0, x]),
                last_command_seq: k,
                lease_session: 0xdead_beef_0000 + k,
                mode: 1,
            };
            mc.write_msg(cf, 5 + k, &f).unwrap();
            mc.write_msg(cj, 6 + k, &j).unwrap();
            mc.write_msg(cs, 7 + k, &ControllerStatus::default())
                .unwrap();
            feats.push(f);
            js.push(j);
        }
        let mut sink = mc.finish().unwrap();
        sink.flush().unwrap();
        drop(sink);

        let c = read_mcap(&path).unwrap();
        assert_eq!(c.skipped.get(ControllerStatus::TYPE_NAME), Some(&50));
        let gf: Vec<StereoFeatures> = c
            .rows
            .iter()
            .filter_map(|r| match r {
                Row::Features(f) => Some(*f),
                Row::JointState(_) => None,
            })
            .collect();
        let gj: Vec<JointState> = c
            .rows
            .iter()
            .filter_map(|r| match r {
                Row::JointState(j) => Some(*j),
                Row::Features(_) => None,
            })
            .collect();
        assert_eq!(gf.len(), 50);
        assert_eq!(gj, js);
        for (g, w) in gf.iter().zip(&feats) {
            assert!(g.left[5][0].is_nan());
            let bits = |f: &StereoFeatures| {
                let mut f = *f;
                f.left[5][0] = 0.0;
                f
            };
            assert_eq!(bits(g), bits(w));
        }
        // The channels, schemas and times as written.
        let buf = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&buf).unwrap().unwrap();
        let topics: Vec<&str> = summary
            .channels
            .values()
            .map(|c| c.topic.as_str())
            .collect();
        assert_eq!(topics.len(), 3, "{topics:?}");
        for m in mcap::MessageStream::new(&buf).unwrap() {
            let m = m.unwrap();
            let s = m.channel.schema.as_ref().unwrap();
            assert_eq!(s.encoding, "jsonschema");
            assert_eq!(m.channel.message_encoding, "json");
            let schema: Value = serde_json::from_slice(&s.data).unwrap();
            let msg: Value = serde_json::from_slice(&m.data).unwrap();
            for (k, _) in msg.as_object().unwrap() {
                assert!(
                    schema["properties"][k]["description"].is_string(),
                    "{} has no description of `{k}`",
                    s.name
                );
            }
            if s.name == StereoFeatures::TYPE_NAME {
                let k = msg["seq"].as_u64().unwrap() - 1;
                assert_eq!(m.log_time, 5 + k);
                assert_eq!(m.publish_time, feats[k as usize].t_publish_ns);
            }
        }
        let meta = summary.metadata_indexes.first().unwrap();
        let md = mcap::read::metadata(&buf, meta).unwrap();
        assert_eq!(md.name, METADATA_NAME);
        assert_eq!(md.metadata["clock"], "CLOCK_MONOTONIC");
        std::fs::remove_dir_all(&dir).ok();
    }
}
