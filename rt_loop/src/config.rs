//! The `vcc-rt` configuration file (TOML): loop rate and real-time set-up, IPC domain, rig,
//! robot base, controller and gains, goal, limits and safety thresholds.
//!
//! Unknown keys are rejected (`deny_unknown_fields`); every value is range-checked at load and
//! a failure names the dotted field and the allowed range ([`ConfigError`]), e.g.
//! `loop.rate_hz: must be one of 125, 500, 1000, got 250`. Every key has a default, so an empty
//! file is a valid configuration (the demo's settings). Units: Hz, rad, rad/s, rad/s^2, N m, m;
//! degrees only in keys ending in `_deg`.
//!
//! The rig is given by name or file (`rig = "o"`): this crate does not parse rig files (it does
//! not depend on vcc-sim); the binary resolves the name and passes the parsed
//! [`vcc_core::rigs::RigSetup`] in. The rig, `robot.base = "auto"` (the automatic placement of
//! the base for the rig and the goal) and the goal are resolved by [`crate::setup::resolve`],
//! the same for vcc-rt and the simulators; an explicit base is `base_position` +
//! `base_rotvec_deg`.
//!
//! ```toml
//! rig = "o"
//! [loop]
//! rate_hz = 1000            # 125, 500 or 1000
//! realtime = "warn"         # require | warn | off
//! fifo_priority = 80        # 1..=98
//! cpu = 1                   # optional: pin the loop thread
//! lock_memory = true
//! stack_prefault_kib = 256
//! overrun_policy = "skip"   # skip (re-phase, count missed cycles) | late (run every cycle late)
//! status_every = 100        # cycles between snapshots to the status thread
//! spin_us = 0               # wake this early and spin to the deadline (0..=500; CPU cost)
//! target_every = 10         # cycles between polls of the Target service (1..=1000)
//! profile = false           # time every phase of the cycle (vcc-rt --profile)
//! baseline_cycles = 0       # then this many cycles of the same loop doing no work (--baseline)
//! [ipc]
//! domain = "vcc"
//! lease_wait_ms = 1000      # exit (73) if the robot names another controller this long
//! [robot]
//! base = "auto"             # or "explicit" with base_position / base_rotvec_deg
//! q_ref = [0.0, -1.5, 1.55, -0.05, 1.5707963, 0.0]
//! [controller]
//! kind = "kinematic"        # kinematic | classical | smc | smc-velocity
//! k_p = [4.0, 4.0, 4.0, 4.0, 4.0, 4.0]
//! [goal]                    # relative to the marker pose at q_ref, in its axes
//! offset_m = [-0.08, -0.06, 0.05]
//! rotvec_deg = [...]
//! [limits]                  # one entry per joint of the arm (6 or 7), tightening the model's
//! velocity = [...]          # rad/s per joint (default 1)
//! acceleration = [...]      # rad/s^2 per joint (default 4)
//! torque = [...]            # N m per joint (default the UR5's; a 7-joint arm: the model's)
//! hold_deceleration = 2.0   # rad/s^2, the ramp to standstill
//! position_min = [...]      # rad per joint (default the UR5's -2 pi; a 7-joint arm: the model's)
//! position_max = [...]      # rad per joint (default the UR5's 2 pi; a 7-joint arm: the model's)
//! [marker]                  # the flange marker (vcc_arm::mount::MarkerConfig)
//! side_m = 0.15             # full side length, m
//! aruco_id = 0              # its ArUco id (DICT_4X4_50)
//! mount_xyz_m = [0.0, 0.0, 0.05]  # marker centre in flange coordinates, m
//! mount_rpy_rad = [3.141592653589793, 0.0, 0.0]  # marker axes, URDF roll-pitch-yaw
//! [safety]
//! frame_rate_hz = 30.0
//! feature_stale_frames = 2
//! joint_state_stale_cycles = 5
//! recovery_frames = 5
//! cond_enter = 500.0
//! cond_exit = 300.0
//! max_consecutive_overruns = 20
//! overspeed_factor = 1.5
//! torque_hold = "velocity"  # velocity | torque: how the torque controller holds
//! hold_bandwidth = 100.0    # rad/s, the PI of torque_hold = "torque" (<= rate_hz / 5)
//! epipolar_px = 3.0         # px, stereo consistency of every frame with the rig
//! stereo_max_depth_m = 10.0 # m, farthest triangulated corner accepted
//! joint_jump_margin = 0.01  # rad, continuity bound of consecutive joint states
//! over_acceleration_factor = 10.0  # fault above this times limits.acceleration (measured)
//! over_torque_factor = 1.5  # fault above this times limits.torque (measured)
//! ```

use serde::Deserialize;
use std::fmt;
use vcc_ipc::validate::{FeatureRules, JointStateRules};

/// Joints of the arm.
pub const JOINTS: usize = 6;

/// A configuration error: the dotted field, what is allowed and what was found.
#[derive(Debug, Clone, PartialEq)]
pub enum ConfigError {
    /// The file could not be read.
    Io {
        /// The path.
        path: String,
        /// The OS error, as text.
        error: String,
    },
    /// TOML syntax, an unknown key or a wrong type (toml's message names the key).
    Parse(String),
    /// A value outside its allowed range.
    Invalid {
        /// Dotted key, e.g. `loop.rate_hz`.
        field: String,
        /// The allowed range, e.g. `one of 125, 500, 1000`.
        allowed: String,
        /// The value found, as text.
        got: String,
    },
    /// A per-joint `[limits]` array whose entry count is not the arm's joint count
    /// ([`LimitsConfig::check_joints`]).
    JointCount {
        /// Dotted key, e.g. `limits.velocity`.
        field: &'static str,
        /// Its entries in the file.
        entries: usize,
        /// The joints of the arm (`robot.model`).
        joints: usize,
    },
    /// The values are valid but cannot be set up ([`crate::setup::resolve`]): the rig file
    /// cannot be read, the explicit base is not a pose, the goal is not in view of the model.
    Setup {
        /// Dotted key, e.g. `rig`.
        field: &'static str,
        /// What went wrong, as text.
        error: String,
    },
    /// `robot.base = "auto"` found no start for the marker that is in view and valid at the
    /// start, at the goal and on the way ([`vcc_core::robot::placement::auto_placement`]).
    NoPlacement {
        /// The rig's name.
        rig: String,
        /// What failed at the workspace centre and at the nearest and farthest distances.
        report: vcc_core::robot::placement::NoPlacement,
    },
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, error } => write!(f, "{path}: {error}"),
            Self::Parse(m) => write!(f, "{m}"),
            Self::Invalid {
                field,
                allowed,
                got,
            } => write!(f, "{field}: must be {allowed}, got {got}"),
            Self::JointCount {
                field,
                entries,
                joints,
            } => write!(
                f,
                "{field}: {entries} entries, but the arm (robot.model) has {joints} joints: give \
                 one entry per joint, or leave the key out for the arm's default"
            ),
            Self::Setup { field, error } => write!(f, "{field}: {error}"),
            Self::NoPlacement { rig, report } => write!(
                f,
                "robot.base = \"auto\": no placement of the robot for rig `{rig}` with the \
                 marker in both images and valid at the start, at the goal and on the way \
                 ({report}); set robot.base = \"explicit\" with base_position and \
                 base_rotvec_deg, or a goal ([goal]) nearer the start"
            ),
        }
    }
}

impl std::error::Error for ConfigError {}

fn invalid(
    field: impl Into<String>,
    allowed: impl Into<String>,
    got: impl fmt::Debug,
) -> ConfigError {
    ConfigError::Invalid {
        field: field.into(),
        allowed: allowed.into(),
        got: format!("{got:?}"),
    }
}

/// What to do when real-time set-up (mlockall, SCHED_FIFO, affinity) is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RealtimeMode {
    /// Refused set-up is an error: exit code 70.
    Require,
    /// Warn and go on (default).
    #[default]
    Warn,
    /// Do not try.
    Off,
}

/// What a late wake-up does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum OverrunPolicy {
    /// Skip the missed cycles and re-phase the schedule to the next future deadline (default).
    #[default]
    Skip,
    /// Run every cycle, late, until the schedule is caught up.
    Late,
}

pub use vcc_core::control::ControllerKind;

/// `controller.kind` from its name ([`ControllerKind::name`]: `kinematic`, `classical`, `smc`,
/// `smc-velocity`).
fn controller_kind<'de, D: serde::Deserializer<'de>>(d: D) -> Result<ControllerKind, D::Error> {
    let name = String::deserialize(d)?;
    ControllerKind::from_name(&name).ok_or_else(|| {
        let names: Vec<&str> = ControllerKind::ALL.iter().map(|k| k.name()).collect();
        serde::de::Error::custom(format!(
            "unknown controller `{name}`, expected one of: {}",
            names.join(", ")
        ))
    })
}

/// How the robot base pose is given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum BaseMode {
    /// The automatic placement for the rig and the goal ([`crate::setup::resolve`]).
    #[default]
    Auto,
    /// `base_position` and `base_rotvec_deg`.
    Explicit,
}

/// `[loop]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopConfig {
    /// Control rate, Hz: 125, 500 or 1000.
    pub rate_hz: u32,
    /// Real-time policy.
    pub realtime: RealtimeMode,
    /// SCHED_FIFO priority, 1..=98.
    pub fifo_priority: i32,
    /// CPU to pin the loop thread to.
    pub cpu: Option<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
    pub lock_memory: bool,
    /// Stack pre-faulted before the loop, KiB (16..=4096); the loop thread's stack is 4x this.
    pub stack_prefault_kib: usize,
    /// Overrun policy.
    pub overrun_policy: OverrunPolicy,
    /// Cycles between status snapshots, 1..=100000.
    pub status_every: u32,
    /// Stop after this many seconds (0 = until SIGINT/SIGTERM).
    pub duration_s: f64,
    /// Wake this many microseconds before each deadline and spin to it (0..=500, default 0 =
    /// sleep to the deadline). Keeps the core's caches and clocks warm, so the cycle computes
    /// faster, at the cost of `spin_us` of CPU per period (e.g. 100 us at 1 kHz = 10 % of a core).
    pub spin_us: u32,
    /// Cycles between polls of the Target service (1..=1000, default 10: a target takes effect
    /// within 10 ms at 1 kHz; features and joint states are polled every cycle).
    pub target_every: u32,
    /// Time every phase of the cycle (receive, validation, controller, shaping and safety,
    /// publish, bookkeeping) into histograms and print them in the summary (`vcc-rt --profile`;
    /// costs about 6 clock reads per cycle).
    pub profile: bool,
    /// After the run (and its shutdown ramp), this many cycles of the same loop (same period,
    /// priority, core and `spin_us`) that do no work between the wake-up and the end-of-cycle
    /// clock read (0..=100000, default 0 = none; `vcc-rt --baseline N`). Their "compute" time is
    /// the floor of the measurement (a clock read on a core woken from sleep), reported beside
    /// the real cycle's in the summary.
    pub baseline_cycles: u32,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            rate_hz: 1000,
            realtime: RealtimeMode::Warn,
            fifo_priority: 80,
            cpu: None,
            lock_memory: true,
            stack_prefault_kib: 256,
            overrun_policy: OverrunPolicy::Skip,
            status_every: 100,
            duration_s: 0.0,
            spin_us: 0,
            target_every: 10,
            profile: false,
            baseline_cycles: 0,
        }
    }
}

/// `[ipc]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IpcConfig {
    /// The vcc-ipc domain (service prefix).
    pub domain: String,
    /// How long the robot may name another controller's session as its command-lease holder
    /// (`JointState.lease_session`, [`vcc_ipc::lease`]) before this one gives up and exits
    /// with code 73, ms. Longer than the robot's lease timeout (sim-robot: 200 ms), so that a
    /// controller restarted after a crash waits the old lease out. 100..=60000.
    pub lease_wait_ms: u32,
}

impl Default for IpcConfig {
    fn default() -> Self {
        Self {
            domain: "vcc".to_owned(),
            lease_wait_ms: 1000,
        }
    }
}

/// `[robot]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// How the base pose is given.
    pub base: BaseMode,
    /// Base position `t_0b`, m (explicit base).
    pub base_position: [f64; 3],
    /// Base rotation `R_0b` as a rotation vector, deg (explicit base).
    pub base_rotvec_deg: [f64; 3],
    /// The reference configuration the goal is relative to, rad.
    pub q_ref: [f64; JOINTS],
    /// The arm model: a URDF or a DH table in TOML (vcc-arm), relative to the configuration's
    /// directory (else the working directory); default the built-in UR5. Its joint limits bound
    /// `[limits]` ([`LimitsConfig::check_within_model`]).
    pub model: Option<String>,
    /// The URDF tip link (default `flange`, `tool0`, else the single leaf link).
    pub tip: Option<String>,
}

/// The start configuration the automatic base placement assumes
/// ([`vcc_core::robot::placement::Q_START`]), rad.
pub const Q_REF_DEFAULT: [f64; JOINTS] = vcc_core::robot::placement::Q_START;

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            base: BaseMode::Auto,
            base_position: [0.0; 3],
            base_rotvec_deg: [0.0; 3],
            q_ref: Q_REF_DEFAULT,
            model: None,
            tip: None,
        }
    }
}

/// `[controller]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// Which controller (default `kinematic`; `classical` for rigs where the VCC model is poorly
    /// conditioned: it uses the raw corner pixels, `k_p` then acts per twist channel).
    #[serde(deserialize_with = "controller_kind")]
    pub kind: ControllerKind,
    /// Visual gain `K_p` per channel, 1/s, in (0, 100].
    pub k_p: [f64; JOINTS],
    /// SMC `kappa` (smc only), in (0, 1000].
    pub kappa: Option<f64>,
    /// SMC adaptation on/off (smc only).
    pub adaptation: bool,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            kind: ControllerKind::Kinematic,
            k_p: [2.0; JOINTS],
            kappa: None,
            adaptation: true,
        }
    }
}

/// `[goal]`: the goal marker pose relative to the marker pose at `robot.q_ref`, in its axes
/// (`p = p_ref + R_ref offset_m`, `R = R_ref exp(rotvec)`), as in `vcc scenario ur5-regulate`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GoalConfig {
    /// Translation, m, each in [-0.5, 0.5].
    pub offset_m: [f64; 3],
    /// Rotation vector, deg, norm <= 90.
    pub rotvec_deg: [f64; 3],
}

impl Default for GoalConfig {
    /// The scenario's default goal: (-0.08, -0.06, 0.05) m, 25 deg about n(0.2, 0.4, 0.9).
    fn default() -> Self {
        let n = [0.2f64, 0.4, 0.9];
        let norm = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        Self {
            offset_m: [-0.08, -0.06, 0.05],
            rotvec_deg: n.map(|x| x / norm * 25.0),
        }
    }
}

/// Joints of the largest arm vcc-rt takes (a `[limits]` array has 6 or 7 entries).
pub const MAX_JOINTS: usize = vcc_ipc::msgs::MAX_JOINTS;

/// A per-joint `[limits]` array: one entry per joint of the arm, 6 or 7 entries (entry `j` for
/// joint `j + 1`). A key not in the file holds its built-in default ([`LimitsConfig::default`],
/// 6 entries, the UR5's), which applies to a 6-joint arm only: on a 7-joint arm an absent key
/// is the arm-independent default per joint (`velocity` 1 rad/s, `acceleration` 4 rad/s^2) or
/// the model's own limit (`torque`, `position_min`, `position_max`), see
/// [`crate::redundant::Limits7`]. An array from the file must have as many entries as the arm
/// has joints ([`LimitsConfig::check_joints`]). Indexing (`v[j]`) panics beyond [`Self::len`],
/// like an array's; [`Self::as_slice`] and [`Self::six`] do not. Setting an entry (`v[j] = x`)
/// makes the values count as given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointValues {
    /// The entries; those beyond `len` are 0 and unused.
    values: [f64; MAX_JOINTS],
    /// Entries in use: 6 or 7.
    len: usize,
    /// From the configuration file (or [`Self::given`]) rather than the built-in default.
    given: bool,
}

impl JointValues {
    /// A built-in default of 6 entries (`is_given() == false`).
    pub const fn default6(values: [f64; JOINTS]) -> Self {
        let mut all = [0.0; MAX_JOINTS];
        let mut j = 0;
        while j < JOINTS {
            all[j] = values[j];
            j += 1;
        }
        Self {
            values: all,
            len: JOINTS,
            given: false,
        }
    }

    /// Values as a configuration file gives them (`is_given() == true`). Errors
    /// ([`ConfigError::Invalid`] naming `field`): not 6 or 7 entries.
    pub fn given(field: &str, values: &[f64]) -> Result<Self, ConfigError> {
        Self::from_slice(values)
            .ok_or_else(|| invalid(field, "an array of 6 or 7 entries (one per joint)", values))
    }

    fn from_slice(values: &[f64]) -> Option<Self> {
        let len = values.len();
        let mut all = [0.0; MAX_JOINTS];
        all.get_mut(..len)?.copy_from_slice(values);
        (len >= JOINTS).then_some(Self {
            values: all,
            len,
            given: true,
        })
    }

    /// The number of entries (6 or 7).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Never empty (6 or 7 entries); for clippy's `len_without_is_empty`.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Whether the values come from the configuration file (not the built-in default).
    pub fn is_given(&self) -> bool {
        self.given
    }

    /// The entries.
    pub fn as_slice(&self) -> &[f64] {
        &self.values[..self.len]
    }

    /// The first 6 entries: the values of a 6-joint arm (whose set-up checked that the file
    /// gave 6, [`LimitsConfig::check_within_model`]).
    pub fn six(&self) -> [f64; JOINTS] {
        core::array::from_fn(|j| self.values[j])
    }
}

impl core::ops::Index<usize> for JointValues {
    type Output = f64;

    /// Entry `j`; panics for `j >= len()` like an array.
    fn index(&self, j: usize) -> &f64 {
        &self.as_slice()[j]
    }
}

impl core::ops::IndexMut<usize> for JointValues {
    /// Entry `j`, to set it: the values count as given from then on ([`JointValues::is_given`],
    /// as if the file had them); panics for `j >= len()` like an array.
    fn index_mut(&mut self, j: usize) -> &mut f64 {
        self.given = true;
        &mut self.values[..self.len][j]
    }
}

impl<'de> Deserialize<'de> for JointValues {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = Vec::<f64>::deserialize(d)?;
        Self::from_slice(&v).ok_or_else(|| {
            serde::de::Error::invalid_length(
                v.len(),
                &"an array of 6 or 7 entries (one per joint of the arm)",
            )
        })
    }
}

/// `[limits]`: applied to every command. Each per-joint array has one entry per joint of the
/// arm (6 or 7, [`JointValues`]): entry `j` limits joint `j + 1`. The built-in defaults are the
/// UR5's 6 entries and apply as such to every 6-joint arm (checked against its model); on a
/// 7-joint arm a key left out means 1 rad/s (`velocity`) and 4 rad/s^2 (`acceleration`) per joint
/// and the model's own torque and position limits ([`crate::redundant::Limits7`]), and a key
/// given with 6 entries is an error ([`ConfigError::JointCount`]): which joint a 6-entry array
/// would leave out is not for vcc-rt to guess.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// Joint speed limits, rad/s, each in (0, 2 pi] (default 1 per joint).
    pub velocity: JointValues,
    /// Joint acceleration limits, rad/s^2, each in (0, 100] (default 4 per joint).
    pub acceleration: JointValues,
    /// Joint torque limits, N m, each in (0, 1000] (default the UR5's `[150, 150, 150, 28, 28,
    /// 28]` on a 6-joint arm, the model's effort limits on a 7-joint arm).
    pub torque: JointValues,
    /// Deceleration of the ramp to standstill (Holding, Fault, shutdown), rad/s^2, in (0, 100].
    pub hold_deceleration: f64,
    /// Lower joint position limits, rad, each in `[-2 pi, 2 pi]` (default on a 6-joint arm the
    /// UR5's joint range, [`vcc_core::robot::ur5::POSITION_MIN`]; on a 7-joint arm the
    /// model's). A measured joint state beyond them is rejected (`out_of_range`) and latches
    /// the fault `position_limit`.
    pub position_min: JointValues,
    /// Upper joint position limits, rad, each in `(position_min, 2 pi]` (default
    /// [`vcc_core::robot::ur5::POSITION_MAX`] on a 6-joint arm, the model's on a 7-joint arm).
    pub position_max: JointValues,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        Self {
            velocity: JointValues::default6([Self::DEFAULT_VELOCITY; JOINTS]),
            acceleration: JointValues::default6([Self::DEFAULT_ACCELERATION; JOINTS]),
            torque: JointValues::default6([150.0, 150.0, 150.0, 28.0, 28.0, 28.0]),
            hold_deceleration: 2.0,
            position_min: JointValues::default6(vcc_core::robot::ur5::POSITION_MIN),
            position_max: JointValues::default6(vcc_core::robot::ur5::POSITION_MAX),
        }
    }
}

impl LimitsConfig {
    /// The default speed limit of every joint, rad/s (also of a 7-joint arm's, below the
    /// model's where that is lower).
    pub const DEFAULT_VELOCITY: f64 = 1.0;
    /// The default acceleration limit of every joint, rad/s^2 (the model has none).
    pub const DEFAULT_ACCELERATION: f64 = 4.0;

    /// The per-joint arrays with their dotted keys.
    pub fn arrays(&self) -> [(&'static str, &JointValues); 5] {
        [
            ("limits.velocity", &self.velocity),
            ("limits.acceleration", &self.acceleration),
            ("limits.torque", &self.torque),
            ("limits.position_min", &self.position_min),
            ("limits.position_max", &self.position_max),
        ]
    }

    /// Checks that every array the file gave has one entry per joint of an arm of `joints`
    /// joints (the built-in 6-entry defaults are not checked: they apply to 6-joint arms only).
    /// Errors: [`ConfigError::JointCount`] naming the first array that does not.
    pub fn check_joints(&self, joints: usize) -> Result<(), ConfigError> {
        for (field, v) in self.arrays() {
            if v.is_given() && v.len() != joints {
                return Err(ConfigError::JointCount {
                    field,
                    entries: v.len(),
                    joints,
                });
            }
        }
        Ok(())
    }

    /// Checks that these limits fit the arm model `chain` of `N` joints and only tighten its
    /// own (speed and torque limits and joint ranges): a configuration may tighten the model's
    /// limits, never loosen them. Every array given in the file must have `N` entries
    /// ([`Self::check_joints`]); on a 6-joint arm the defaults are checked as well (they apply
    /// to it), on a 7-joint arm only the arrays given (the others are the model's,
    /// [`crate::redundant::Limits7`]). Errors: [`ConfigError::JointCount`], or
    /// [`ConfigError::Invalid`] naming the first entry beyond the model's, e.g.
    /// `limits.torque[3]`. The defaults pass for the built-in UR5.
    pub fn check_within_model<const N: usize>(
        &self,
        chain: &vcc_core::robot::Chain<N>,
    ) -> Result<(), ConfigError> {
        self.check_joints(N)?;
        let (speed, torque) = (chain.limits().speed, chain.limits().torque);
        let range = chain.position_limits();
        // an array applies to this arm if it has one entry per joint (given, or the 6-joint
        // default on a 6-joint arm)
        let applies = |v: &JointValues| v.len() == N;
        for j in 0..N {
            if applies(&self.velocity) {
                check_range(
                    &format!("limits.velocity[{j}]"),
                    self.velocity[j],
                    0.0,
                    speed[j],
                    true,
                )?;
            }
            if applies(&self.torque) {
                check_range(
                    &format!("limits.torque[{j}]"),
                    self.torque[j],
                    0.0,
                    torque[j],
                    true,
                )?;
            }
            if applies(&self.position_min) {
                check_range(
                    &format!("limits.position_min[{j}]"),
                    self.position_min[j],
                    range.min[j],
                    range.max[j],
                    false,
                )?;
            }
            if applies(&self.position_max) {
                check_range(
                    &format!("limits.position_max[{j}]"),
                    self.position_max[j],
                    range.min[j],
                    range.max[j],
                    false,
                )?;
            }
        }
        Ok(())
    }
}

/// `[safety]`: thresholds of the state machine ([`crate::safety`]).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Expected camera frame rate, Hz, in [1, 1000].
    pub frame_rate_hz: f64,
    /// Holding when no new valid frame arrived for more than this many frame periods (plus half a
    /// period of tolerance), 1..=30.
    pub feature_stale_frames: u32,
    /// Holding when no new valid joint state arrived for more than this many cycles, 1..=1000.
    pub joint_state_stale_cycles: u32,
    /// Fresh valid frames in a row needed to leave Holding, 1..=100.
    pub recovery_frames: u32,
    /// Holding when `max(cond J, cond J_X)` exceeds this, > 1. A goal whose `cond(J_X)` exceeds
    /// it is refused at start-up (exit code 64; `vcc rig tune` lowers it).
    pub cond_enter: f64,
    /// ... and leave only below this (hysteresis), in (1, cond_enter).
    pub cond_exit: f64,
    /// Fault after more than this many consecutive overruns, 1..=10000.
    pub max_consecutive_overruns: u32,
    /// Fault when a measured joint speed exceeds `overspeed_factor * limits.velocity`, in [1, 10].
    pub overspeed_factor: f64,
    /// How the torque-output controller (`controller.kind = "smc"`) holds.
    pub torque_hold: TorqueHold,
    /// Bandwidth of the joint-velocity PI of `torque_hold = "torque"`, rad/s, in
    /// `[5, rate_hz / 5]` when that hold is used (100 needs 500 Hz or more).
    pub hold_bandwidth: f64,
    /// Stereo consistency of every feature frame with the rig: the largest Sampson distance of a
    /// point pair from the rig's epipolar constraint, px, in (0, 100] (default 3: six standard
    /// deviations of 0.5 px pixel noise). A frame beyond it (or with a corner triangulating
    /// behind a camera or beyond `stereo_max_depth_m`) is rejected as `stereo_mismatch` and
    /// holds: left and right swapped, the same image twice ([`vcc_ipc::validate::StereoConsistency`]).
    pub epipolar_px: f64,
    /// The farthest triangulated corner accepted, m, in (0, 1000] (default 10). On a parallel
    /// rig the same image in both slots triangulates at infinity, or with slightly different
    /// intrinsics at tens of metres: this bound rejects it.
    pub stereo_max_depth_m: f64,
    /// The continuity bound of consecutive joint states: fault `joint_jump` when
    /// `|q_k - q_(k-1)| > overspeed_factor * limits.velocity * (t_k - t_(k-1)) + joint_jump_margin`
    /// (sample timestamps), rad, in [0, 1] (default 0.01: encoder noise and a late sample).
    pub joint_jump_margin: f64,
    /// Fault `over_acceleration` when a measured joint acceleration (the change of the measured
    /// speed over at least 10 ms of sample time) exceeds this times `limits.acceleration`, in
    /// [1, 1000] (default 10).
    pub over_acceleration_factor: f64,
    /// Fault `over_torque` when a measured joint torque exceeds this times `limits.torque`, in
    /// [1, 10] (default 1.5).
    pub over_torque_factor: f64,
}

/// How the torque-output controller stops in Holding, Fault and at shutdown (the ramp to
/// standstill at `limits.hold_deceleration` is the same in both).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TorqueHold {
    /// Switch to velocity commands that ramp from the measured speed to zero, then a hold command:
    /// for drivers that take velocity commands too (default).
    #[default]
    Velocity,
    /// Stay in torque mode: gravity feed-forward of the nominal model plus a joint-velocity PI
    /// ([`vcc_core::control::JointVelocityPi`]) that follows the same ramp and then holds the
    /// position: for torque-only drivers. The final command at shutdown is still a hold.
    Torque,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            frame_rate_hz: 30.0,
            feature_stale_frames: 2,
            joint_state_stale_cycles: 20,
            recovery_frames: 5,
            cond_enter: 500.0,
            cond_exit: 300.0,
            max_consecutive_overruns: 20,
            overspeed_factor: 1.5,
            torque_hold: TorqueHold::Velocity,
            hold_bandwidth: 100.0,
            epipolar_px: vcc_ipc::validate::StereoConsistency::DEFAULT_EPIPOLAR_PX,
            stereo_max_depth_m: vcc_ipc::validate::StereoConsistency::DEFAULT_MAX_DEPTH_M,
            joint_jump_margin: 0.01,
            over_acceleration_factor: 10.0,
            over_torque_factor: 1.5,
        }
    }
}

/// The whole file.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The rig, in any of the forms of [`vcc_rig::FORMS`] (resolved by the binary, relative
    /// paths against the configuration file's directory): a built-in name (`o`, `a`,
    /// `tripod`), a TOML rig file, an OpenCV calibration (`.yml`, `.yaml` or `.xml`, or the pair
    /// `opencv:INTRINSICS,EXTRINSICS` of `stereo_calib.cpp`) or two ROS `camera_info` files
    /// `ros:LEFT.yaml,RIGHT.yaml`. Calibrations are read in metres; one saved in mm is imported
    /// through a rig file with `[calibration] file = "...", units = "mm"`.
    pub rig: RigName,
    /// `[loop]`.
    #[serde(rename = "loop")]
    pub loop_: LoopConfig,
    /// `[ipc]`.
    pub ipc: IpcConfig,
    /// `[robot]`.
    pub robot: RobotConfig,
    /// `[controller]`.
    pub controller: ControllerConfig,
    /// `[goal]`.
    pub goal: GoalConfig,
    /// `[limits]`.
    pub limits: LimitsConfig,
    /// `[safety]`.
    pub safety: SafetyConfig,
    /// `[marker]`: the flange marker's side length, ArUco id and flange-to-marker transform
    /// (default: today's 0.15 m square 5 cm off the flange, facing back along its z axis).
    pub marker: vcc_arm::mount::MarkerConfig,
}

/// The `rig` key (default `o`).
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(transparent)]
pub struct RigName(pub String);

impl Default for RigName {
    fn default() -> Self {
        Self("o".to_owned())
    }
}

/// The dotted key at byte `pos` of `text`: the last `[table]` header before it and the key of
/// its line (`None` if the line has no `key =`).
fn key_at(text: &str, pos: usize) -> Option<String> {
    let before = text.get(..pos)?;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line = text.get(line_start..)?.lines().next()?;
    let key = line.split_once('=')?.0.trim();
    if key.is_empty() || key.starts_with('[') {
        return None;
    }
    let table = before
        .get(..line_start)?
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('[') && l.ends_with(']'))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_owned());
    Some(match table {
        Some(t) => format!("{t}.{key}"),
        None => key.to_owned(),
    })
}

/// toml's message, prefixed with the dotted key when the error points at a value.
fn parse_message(text: &str, e: &toml::de::Error) -> String {
    let key = e.span().and_then(|s| key_at(text, s.start));
    match key {
        Some(k) if !e.message().contains("unknown field") => {
            format!("{k}: {}\n{e}", e.message().trim())
        }
        _ => e.to_string(),
    }
}

/// The allowed control rates, Hz.
pub const RATES_HZ: [u32; 3] = [125, 500, 1000];

fn check_range(field: &str, v: f64, lo: f64, hi: f64, lo_open: bool) -> Result<(), ConfigError> {
    let ok = if lo_open { v > lo } else { v >= lo } && v <= hi;
    if ok {
        Ok(())
    } else {
        let b = if lo_open { "(" } else { "[" };
        Err(invalid(field, format!("in {b}{lo}, {hi}]"), v))
    }
}

fn check_each(field: &str, v: &[f64], lo: f64, hi: f64, lo_open: bool) -> Result<(), ConfigError> {
    for (i, x) in v.iter().enumerate() {
        check_range(&format!("{field}[{i}]"), *x, lo, hi, lo_open)?;
    }
    Ok(())
}

fn check_int(field: &str, v: u64, lo: u64, hi: u64) -> Result<(), ConfigError> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(invalid(field, format!("in {lo}..={hi}"), v))
    }
}

impl Config {
    /// Parses and validates TOML text.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let c: Config =
            toml::from_str(text).map_err(|e| ConfigError::Parse(parse_message(text, &e)))?;
        c.validate()?;
        Ok(c)
    }

    /// Reads, parses and validates a file.
    pub fn load(path: &std::path::Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
            path: path.display().to_string(),
            error: e.to_string(),
        })?;
        Self::from_toml(&text).map_err(|e| match e {
            ConfigError::Parse(m) => ConfigError::Parse(format!("{}: {m}", path.display())),
            other => other,
        })
    }

    /// The control period, ns.
    pub fn period_ns(&self) -> u64 {
        1_000_000_000 / u64::from(self.loop_.rate_hz)
    }

    /// The feature staleness limit in cycles: `(feature_stale_frames + 0.5)` frame periods.
    pub fn feature_stale_cycles(&self) -> u64 {
        let frames = f64::from(self.safety.feature_stale_frames) + 0.5;
        (frames / self.safety.frame_rate_hz * f64::from(self.loop_.rate_hz)).ceil() as u64
    }

    /// The validation rules of the stereo features: the rig's image sizes and its stereo
    /// consistency check with `safety.epipolar_px` and `safety.stereo_max_depth_m`.
    pub fn feature_rules(&self, rig: &vcc_core::camera::StereoRig) -> FeatureRules {
        FeatureRules::for_rig(rig)
            .with_stereo_limits(self.safety.epipolar_px, self.safety.stereo_max_depth_m)
    }

    /// The validation rules of the joint states: the UR5's plausibility limits with the joint
    /// positions limited to `[limits.position_min, limits.position_max]`.
    pub fn joint_state_rules(&self) -> JointStateRules {
        JointStateRules::UR5.with_positions(
            self.limits.position_min.six(),
            self.limits.position_max.six(),
        )
    }

    /// Checks every value; the first violation is returned.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if let Err(e) = self.marker.validate() {
            return Err(invalid(
                "marker",
                "a side > 0 m and a finite mount",
                e.to_string(),
            ));
        }
        // DICT_4X4_50 has ids 0..50; id 1 is the target marker of sim-camera and perception
        if self.marker.aruco_id >= 50 || self.marker.aruco_id == 1 {
            return Err(invalid(
                "marker.aruco_id",
                "0 or 2..=49 (DICT_4X4_50; 1 is the target marker)",
                self.marker.aruco_id,
            ));
        }
        let l = &self.loop_;
        if !RATES_HZ.contains(&l.rate_hz) {
            return Err(invalid("loop.rate_hz", "one of 125, 500, 1000", l.rate_hz));
        }
        if !(1..=98).contains(&l.fifo_priority) {
            return Err(invalid("loop.fifo_priority", "in 1..=98", l.fifo_priority));
        }
        if let Some(cpu) = l.cpu {
            check_int("loop.cpu", cpu as u64, 0, 1023)?;
        }
        check_int(
            "loop.stack_prefault_kib",
            l.stack_prefault_kib as u64,
            16,
            4096,
        )?;
        check_int("loop.status_every", u64::from(l.status_every), 1, 100_000)?;
        check_int("loop.spin_us", u64::from(l.spin_us), 0, 500)?;
        check_int("loop.target_every", u64::from(l.target_every), 1, 1000)?;
        check_int(
            "loop.baseline_cycles",
            u64::from(l.baseline_cycles),
            0,
            100_000,
        )?;
        check_range("loop.duration_s", l.duration_s, 0.0, 1e6, false)?;
        if vcc_ipc::Domain::new(&self.ipc.domain).is_err() {
            return Err(invalid(
                "ipc.domain",
                "1 to 48 characters of [A-Za-z0-9-]",
                &self.ipc.domain,
            ));
        }
        check_int(
            "ipc.lease_wait_ms",
            u64::from(self.ipc.lease_wait_ms),
            100,
            60_000,
        )?;
        if self.rig.0.is_empty() {
            return Err(invalid(
                "rig",
                "a built-in rig name or a rig file",
                &self.rig.0,
            ));
        }
        let r = &self.robot;
        check_each("robot.base_position", &r.base_position, -10.0, 10.0, false)?;
        check_each(
            "robot.base_rotvec_deg",
            &r.base_rotvec_deg,
            -360.0,
            360.0,
            false,
        )?;
        check_each("robot.q_ref", &r.q_ref, -7.0, 7.0, false)?;
        let c = &self.controller;
        check_each("controller.k_p", &c.k_p, 0.0, 100.0, true)?;
        if let Some(k) = c.kappa {
            check_range("controller.kappa", k, 0.0, 1000.0, true)?;
        }
        let g = &self.goal;
        check_each("goal.offset_m", &g.offset_m, -0.5, 0.5, false)?;
        check_each("goal.rotvec_deg", &g.rotvec_deg, -90.0, 90.0, false)?;
        let n = g.rotvec_deg.iter().map(|x| x * x).sum::<f64>().sqrt();
        check_range("goal.rotvec_deg (norm)", n, 0.0, 90.0, false)?;
        let m = &self.limits;
        check_each(
            "limits.velocity",
            m.velocity.as_slice(),
            0.0,
            2.0 * std::f64::consts::PI,
            true,
        )?;
        check_each(
            "limits.acceleration",
            m.acceleration.as_slice(),
            0.0,
            100.0,
            true,
        )?;
        check_each("limits.torque", m.torque.as_slice(), 0.0, 1000.0, true)?;
        check_range(
            "limits.hold_deceleration",
            m.hold_deceleration,
            0.0,
            100.0,
            true,
        )?;
        // +-2 pi for every joint (the UR5's range); the model's own range is checked at set-up
        let (arm_min, arm_max) = (-2.0 * std::f64::consts::PI, 2.0 * std::f64::consts::PI);
        let (q_min, q_max) = (m.position_min.as_slice(), m.position_max.as_slice());
        for j in 0..q_min.len().max(q_max.len()) {
            if let Some(v) = q_min.get(j) {
                let field = format!("limits.position_min[{j}]");
                check_range(&field, *v, arm_min, arm_max, false)?;
            }
            let Some(hi) = q_max.get(j) else { continue };
            let field = format!("limits.position_max[{j}]");
            check_range(&field, *hi, arm_min, arm_max, false)?;
            // the ordering where both arrays have entry j (a 7-entry array beside the 6-entry
            // default is an error at set-up, LimitsConfig::check_joints)
            let Some(lo) = q_min.get(j) else { continue };
            if !(hi > lo) {
                return Err(invalid(
                    field,
                    format!("in (limits.position_min[{j}] = {lo}, {arm_max}]"),
                    hi,
                ));
            }
        }
        let s = &self.safety;
        check_range("safety.frame_rate_hz", s.frame_rate_hz, 1.0, 1000.0, false)?;
        check_int(
            "safety.feature_stale_frames",
            u64::from(s.feature_stale_frames),
            1,
            30,
        )?;
        check_int(
            "safety.joint_state_stale_cycles",
            u64::from(s.joint_state_stale_cycles),
            1,
            1000,
        )?;
        check_int(
            "safety.recovery_frames",
            u64::from(s.recovery_frames),
            1,
            100,
        )?;
        check_range("safety.cond_enter", s.cond_enter, 1.0, 1e9, true)?;
        check_range("safety.cond_exit", s.cond_exit, 1.0, s.cond_enter, true)?;
        if !(s.cond_exit < s.cond_enter) {
            return Err(invalid(
                "safety.cond_exit",
                format!("in (1, safety.cond_enter = {})", s.cond_enter),
                s.cond_exit,
            ));
        }
        check_int(
            "safety.max_consecutive_overruns",
            u64::from(s.max_consecutive_overruns),
            1,
            10_000,
        )?;
        check_range(
            "safety.overspeed_factor",
            s.overspeed_factor,
            1.0,
            10.0,
            false,
        )?;
        check_range("safety.epipolar_px", s.epipolar_px, 0.0, 100.0, true)?;
        check_range(
            "safety.stereo_max_depth_m",
            s.stereo_max_depth_m,
            0.0,
            1000.0,
            true,
        )?;
        check_range(
            "safety.joint_jump_margin",
            s.joint_jump_margin,
            0.0,
            1.0,
            false,
        )?;
        check_range(
            "safety.over_acceleration_factor",
            s.over_acceleration_factor,
            1.0,
            1000.0,
            false,
        )?;
        check_range(
            "safety.over_torque_factor",
            s.over_torque_factor,
            1.0,
            10.0,
            false,
        )?;
        if s.torque_hold == TorqueHold::Torque {
            // w dt <= 0.2 keeps the discrete PI well inside its stability region.
            let max = f64::from(l.rate_hz) / 5.0;
            check_range("safety.hold_bandwidth", s.hold_bandwidth, 5.0, max, false)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn limits_may_tighten_the_arm_model_but_not_loosen_it() {
        let ur5 = vcc_core::robot::Chain::ur5();
        let mut l = LimitsConfig::default();
        l.check_within_model(&ur5).unwrap();
        l.velocity[0] = 3.0;
        l.torque[4] = 10.0;
        l.position_min[2] = -1.0;
        l.check_within_model(&ur5).unwrap();
        l.torque[3] = 30.0; // the UR5's wrist takes 28 N m
        let e = l.check_within_model(&ur5).unwrap_err().to_string();
        assert!(e.contains("limits.torque[3]"), "{e}");
        l.torque[3] = 28.0;
        l.velocity[5] = 3.2; // above pi rad/s
        let e = l.check_within_model(&ur5).unwrap_err().to_string();
        assert!(e.contains("limits.velocity[5]"), "{e}");
    }

    use super::*;

    #[test]
    fn empty_file_is_the_default_and_valid() {
        let c = Config::from_toml("").unwrap();
        assert_eq!(c, Config::default());
        assert_eq!(c.period_ns(), 1_000_000);
        // 2.5 frames at 30 Hz = 83.3 ms = 84 cycles at 1 kHz.
        assert_eq!(c.feature_stale_cycles(), 84);
    }

    #[test]
    fn the_shipped_demo_config_is_valid() {
        let text = include_str!("../../configs/rt-demo.toml");
        let c = Config::from_toml(text).unwrap();
        assert_eq!(c.loop_.rate_hz, 1000);
        // its [limits] arrays are the defaults (left out, so that it serves 6 and 7 joints)
        assert_eq!(c.limits, LimitsConfig::default());
    }

    #[test]
    fn a_limits_array_takes_6_or_7_entries_and_each_is_checked() {
        let c = Config::from_toml(
            "[limits]\nvelocity = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.5]\n\
             position_min = [-1.0, -1.0, -1.0, -1.0, -1.0, -1.0, -0.5]\n\
             position_max = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.5]\n",
        )
        .unwrap();
        let v = c.limits.velocity;
        assert_eq!((v.len(), v.is_given(), v[6]), (7, true, 0.5));
        assert_eq!(v.six(), [1.0; JOINTS]);
        assert_eq!(c.limits.position_max.as_slice()[6], 0.5);
        // the defaults: 6 entries, not given
        let d = LimitsConfig::default();
        assert!(
            d.arrays()
                .iter()
                .all(|(_, a)| a.len() == 6 && !a.is_given())
        );
        assert_eq!(d.torque.six(), [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]);
        // the 7th entry is range-checked like the others
        for (text, want) in [
            (
                "[limits]\nvelocity = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 7.0]\n",
                "limits.velocity[6]: must be in (0, 6.283185307179586], got 7.0",
            ),
            (
                "[limits]\ntorque = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0]\n",
                "limits.torque[6]: must be in (0, 1000], got 0.0",
            ),
            (
                "[limits]\nposition_min = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5]\n\
                 position_max = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.5]\n",
                "limits.position_max[6]: must be in (limits.position_min[6] = 0.5, ",
            ),
        ] {
            let e = Config::from_toml(text).unwrap_err().to_string();
            assert!(e.starts_with(want), "{text:?}: {e}");
        }
        // on the 6-joint UR5 a 7-entry array is an error naming the key and both counts
        let ur5 = vcc_core::robot::Chain::ur5();
        let e = c.limits.check_within_model(&ur5).unwrap_err();
        assert_eq!(
            e.to_string(),
            "limits.velocity: 7 entries, but the arm (robot.model) has 6 joints: give one \
             entry per joint, or leave the key out for the arm's default"
        );
        // setting an entry makes the array the user's
        let mut l = LimitsConfig::default();
        l.acceleration[2] = 3.0;
        assert!(l.acceleration.is_given() && !l.velocity.is_given());
        assert_eq!(
            l.check_joints(7).unwrap_err().to_string().split(':').next(),
            Some("limits.acceleration")
        );
    }

    #[test]
    fn the_torque_hold_bandwidth_is_checked_against_the_rate() {
        let torque = |extra: &str| {
            Config::from_toml(&format!("{extra}[safety]\ntorque_hold = \"torque\"\n"))
        };
        assert_eq!(torque("").unwrap().safety.torque_hold, TorqueHold::Torque);
        assert!(torque("[loop]\nrate_hz = 500\n").is_ok());
        let e = torque("[loop]\nrate_hz = 125\n").unwrap_err().to_string();
        assert_eq!(
            e, "safety.hold_bandwidth: must be in [5, 25], got 100.0",
            "{e}"
        );
        // Unused with the velocity hold: not checked.
        assert!(Config::from_toml("[loop]\nrate_hz = 125\n").is_ok());
        let e = Config::from_toml("[safety]\ntorque_hold = \"brakes\"\n").unwrap_err();
        assert!(e.to_string().contains("torque_hold"), "{e}");
    }

    #[test]
    fn the_validation_rules_follow_the_configuration() {
        let c = Config::from_toml(
            "[limits]\nposition_min = [-1.0, -2.0, -3.0, -1.0, -1.0, -1.0]\n\
             position_max = [1.0, 2.0, 3.0, 1.0, 1.0, 1.0]\n\
             [safety]\nepipolar_px = 1.5\nstereo_max_depth_m = 4.0\n",
        )
        .unwrap();
        let j = c.joint_state_rules();
        assert_eq!(j.joints, 6);
        assert_eq!(j.q_min, [-1.0, -2.0, -3.0, -1.0, -1.0, -1.0, 0.0]);
        assert_eq!(j.q_max, [1.0, 2.0, 3.0, 1.0, 1.0, 1.0, 0.0]);
        let rig = vcc_core::rigs::rig_o().unwrap().rig;
        let s = c.feature_rules(&rig).stereo.expect("a stereo check");
        assert_eq!((s.epipolar_px, s.max_depth_m), (1.5, 4.0));
        // The defaults: the UR5's joint range, 3 px, 10 m.
        let d = Config::default();
        assert_eq!(
            vcc_ipc::msgs::first6(&d.joint_state_rules().q_max),
            vcc_core::robot::ur5::POSITION_MAX
        );
        let s = d.feature_rules(&rig).stereo.unwrap();
        assert_eq!((s.epipolar_px, s.max_depth_m), (3.0, 10.0));
    }

    #[test]
    fn rates() {
        for r in RATES_HZ {
            let c = Config::from_toml(&format!("[loop]\nrate_hz = {r}\n")).unwrap();
            assert_eq!(c.period_ns(), 1_000_000_000 / u64::from(r));
        }
        let e = Config::from_toml("[loop]\nrate_hz = 250\n").unwrap_err();
        assert_eq!(
            e.to_string(),
            "loop.rate_hz: must be one of 125, 500, 1000, got 250"
        );
    }

    #[test]
    fn errors_name_the_field_and_range() {
        let cases = [
            (
                "[loop]\nfifo_priority = 99\n",
                "loop.fifo_priority: must be in 1..=98",
            ),
            ("[loop]\nfifo_priority = 0\n", "loop.fifo_priority"),
            (
                "[limits]\nvelocity = [1.0, 1.0, -1.0, 1.0, 1.0, 1.0]\n",
                "limits.velocity[2]: must be in (0, ",
            ),
            (
                "[limits]\nhold_deceleration = nan\n",
                "limits.hold_deceleration",
            ),
            ("[safety]\ncond_exit = 600.0\n", "safety.cond_exit"),
            (
                "[safety]\nrecovery_frames = 0\n",
                "safety.recovery_frames: must be in 1..=100, got 0",
            ),
            (
                "[controller]\nk_p = [1.0, 1.0, 1.0, 1.0, 1.0, 0.0]\n",
                "controller.k_p[5]",
            ),
            ("[ipc]\ndomain = \"a_b\"\n", "ipc.domain"),
            (
                "[ipc]\nlease_wait_ms = 50\n",
                "ipc.lease_wait_ms: must be in 100..=60000, got 50",
            ),
            (
                "[safety]\nepipolar_px = 0.0\n",
                "safety.epipolar_px: must be in (0, 100], got 0.0",
            ),
            (
                "[safety]\nstereo_max_depth_m = -1.0\n",
                "safety.stereo_max_depth_m: must be in (0, 1000]",
            ),
            (
                "[safety]\njoint_jump_margin = nan\n",
                "safety.joint_jump_margin: must be in [0, 1]",
            ),
            (
                "[safety]\nover_acceleration_factor = 0.5\n",
                "safety.over_acceleration_factor: must be in [1, 1000], got 0.5",
            ),
            (
                "[safety]\nover_torque_factor = 11.0\n",
                "safety.over_torque_factor: must be in [1, 10], got 11.0",
            ),
            (
                "[limits]\nposition_max = [6.0, 6.0, 6.0, 6.0, 6.0, 7.0]\n",
                "limits.position_max[5]: must be in [-6.283185307179586, 6.283185307179586], got 7.0",
            ),
            (
                "[limits]\nposition_min = [-6.0, -6.0, -6.0, -6.0, -6.5, -6.0]\n",
                "limits.position_min[4]: must be in [-6.283185307179586, 6.283185307179586], got -6.5",
            ),
            (
                "[limits]\nposition_min = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]\n\
                 position_max = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n",
                "limits.position_max[2]: must be in (limits.position_min[2] = 1, 6.283185307179586], got 1.0",
            ),
            (
                "[goal]\noffset_m = [0.0, 0.0, 0.9]\n",
                "goal.offset_m[2]: must be in [-0.5, 0.5], got 0.9",
            ),
        ];
        for (text, want) in cases {
            let e = Config::from_toml(text).unwrap_err().to_string();
            assert!(e.starts_with(want), "{text:?}: {e}");
        }
    }

    #[test]
    fn unknown_keys_and_bad_enums_are_rejected_with_the_key() {
        let e = Config::from_toml("[limits]\ntorque = [1.0, 2.0]\n")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("limits.torque: invalid length 2"), "{e}");
        let e = Config::from_toml("[loop]\nrate_hz = \"fast\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("loop.rate_hz: "), "{e}");
        let e = Config::from_toml("[loop]\nrate = 1000\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("rate"), "{e}");
        let e = Config::from_toml("[controller]\nkind = \"pid\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("kind") || e.contains("pid"), "{e}");
        let e = Config::from_toml("[loop]\nrealtime = \"maybe\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("maybe"), "{e}");
    }
}
