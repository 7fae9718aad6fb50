//! `vcc sim-robot`: the simulated arm as a process. Runs a plant at a fixed rate (default 1 kHz),
//! takes [`JointCommand`]s, publishes [`JointState`] and, on the simulation-only service, the
//! true [`MarkerPose`] of the marker on its flange.
//!
//! One process loop ([`serve`]) for any joint count `N` (6 or 7: the wire carries `joints` and
//! arrays of `MAX_JOINTS`), over a [`JointPlant`]: the 6-joint rigid-body plant of
//! `vcc_sim::ur5` ([`RigidPlant`]) or the kinematic plant ([`KinematicPlant`], the 7-joint arm's);
//! or either arm on MuJoCo ([`run_mujoco`]).

use std::io::Write;
use std::time::Duration;

use clap::{Args, ValueEnum};
use vcc_core::control::MarkerMount;
use vcc_core::pose::Pose;
use vcc_core::robot::{Chain, JointVec};
use vcc_core::{Vec3, Vec6};
use vcc_ipc::Message;
use vcc_ipc::clock::monotonic_ns;
use vcc_ipc::lease::{CommandLease, LeaseConfig, LeaseEnd};
use vcc_ipc::msgs::{CommandMode, JOINTS, JointCommand, JointState, MarkerPose};
use vcc_ipc::validate::{JointCommandRules, Validator};
use vcc_rt::redundant::{JOINTS7, RedundantSetup};
use vcc_sim::ur5::{PlantParams, Q_START, Ur5Plant, VelocityLoop, VelocityServo};

use super::ipc_common::{self, DomainArg, Ticker, deadline, ipc, period_of};
use super::{Failure, SetupArg};

/// Long help of `vcc sim-robot`.
pub const LONG_ABOUT: &str = "\
The simulated UR5 robot driver as a process (iceoryx2).

Runs the true UR5 plant (vcc_sim::ur5: rigid-body dynamics with armature, 20 % heavier links, a \
1 kg payload and joint friction, RK4 at the tick rate, default 1 kHz). The arm starts at rest at \
Q_START on the base of --config (a vcc-rt configuration: its rig and [robot] base, `auto` or \
`explicit`, exactly as vcc-rt places it, so that one file serves vcc-rt, sim-robot and \
sim-camera) or, with --rig only, on the automatic base for that rig and the default goal: the \
flange marker faces the rig's cameras at the rig's workspace centre (the built-in rigs) or \
wherever the marker is in both images at the start and at the goal. --config and --rig conflict.

Subscribes to <domain>/robot/joint_command (JointCommand) and applies only the commands of the \
controller that holds the robot's command lease (vcc_ipc::lease): the first valid command's \
session id and publisher take the lease while it is free; the lease ends after \
--lease-timeout-ms without a command from the holder, or as soon as its publisher is gone. \
Commands of any other session or publisher are refused and counted; a publisher that sent \
commands while the holder was active is banned (never granted the lease). The holder's session \
is echoed in every JointState (lease_session, 0 = free). Every applied command is validated \
(known mode, finite values within the UR5 limits, seq increasing, not older than 50 ms). Modes: \
torque (N m, held over the tick, clamped to the torque limits), velocity (rad/s, through the \
arm's inner joint-velocity PI loop, or ideal tracking with --velocity-loop ideal), hold (the \
velocity loop with zero command). Without a valid command for --command-timeout-ms the arm \
falls back to hold, like a real robot controller whose command stream stops.

Publishes every tick: <domain>/robot/joint_state (JointState: q rad, qdot rad/s, the applied \
torque N m, the seq of the last applied command, the active mode) and \
<domain>/sim/marker_pose (MarkerPose: the true marker pose in frame 0, for vcc sim-camera).

Stops on SIGINT/SIGTERM (or after --duration), removing its iceoryx2 resources; on start it \
removes the stale resources of dead nodes of its domain. Prints a status line every second.

--backend mujoco: a plant nobody in this project wrote. The set-up is resolved as above, then this \
process replaces itself with ipc_bridge/python/mujoco_plant.py (run by --python, default the venv \
of ipc_bridge/python/setup_venv.sh): MuJoCo compiles the arm's URDF (robot.model / --robot, the \
built-in UR5 as robots/ur5.urdf; a DH table in TOML is first written as a URDF of the same links, inertials and joints to $TMPDIR/vcc-mujoco-<pid>-<name>.urdf, frames in arm/src/export.rs, deleted once compiled), with the model's armature, the URDF's damping, friction and \
effort limits (motor ctrlrange) and the same mismatch as the built-in plant (links 20 % heavier, \
the 1 kg payload, viscous and dry friction as MuJoCo damping and frictionloss); the same \
services, lease, validation, modes and command timeout; SCHED_FIFO 60 when allowed.

A 7-joint model (e.g. --robot robots/panda.urdf or robots/panda-dh.toml) starts at \
vcc_rt::redundant::Q_START_7 on the base vcc-rt resolves for it and publishes JointState with \
joints = 7. Built-in backend: a kinematic plant (qdot = the velocity command clamped to the \
model's speed limits, q stopped at its position limits; hold = zero velocity; torque commands \
refused and counted, tau = 0). --backend mujoco: the MuJoCo plant above with 7 joints (the \
built-in mismatch's friction of joint 6 also on joint 7).";

/// How velocity commands reach the joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LoopArg {
    /// The arm's joint-velocity PI (bandwidth 100 rad/s) on the plant dynamics.
    Pi,
    /// Exact tracking: qdot = command, q += command dt.
    Ideal,
}

/// Which plant `vcc sim-robot` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BackendArg {
    /// The project's own plant (vcc_sim::ur5, RK4), in this process.
    Builtin,
    /// MuJoCo (the `mujoco` package from PyPI) loading the arm's URDF: this process resolves the
    /// set-up and replaces itself with ipc_bridge/python/mujoco_plant.py (same services, same
    /// command semantics, the built-in plant's mass/payload/friction mismatch).
    Mujoco,
}

/// Arguments of `vcc sim-robot`.
#[derive(Debug, Clone, Args)]
pub struct SimRobotArgs {
    #[command(flatten)]
    pub(super) domain: DomainArg,
    #[command(flatten)]
    setup: SetupArg,
    /// Tick rate, Hz (plant step, command intake and publication).
    #[arg(long, default_value_t = 1000.0, value_name = "HZ")]
    pub(super) rate: f64,
    /// Fall back to hold after this long without a valid command, ms.
    #[arg(long, default_value_t = 50.0, value_name = "MS")]
    command_timeout_ms: f64,
    /// The command lease ends after this long without a command from its holder, ms (then the
    /// next controller's first valid command takes it).
    #[arg(long, default_value_t = 200.0, value_name = "MS")]
    lease_timeout_ms: f64,
    /// Inner velocity loop.
    #[arg(long, value_enum, default_value_t = LoopArg::Pi)]
    velocity_loop: LoopArg,
    /// Stop after this many seconds (0 = run until SIGINT/SIGTERM).
    #[arg(long, default_value_t = 0.0, value_name = "S")]
    pub(super) duration: f64,
    /// No status lines.
    #[arg(long)]
    pub(super) quiet: bool,
    /// The plant: `builtin` (vcc_sim::ur5, RK4) or `mujoco` (ipc_bridge/python/mujoco_plant.py
    /// on the arm's URDF; needs the venv of ipc_bridge/python/setup_venv.sh).
    #[arg(long, value_enum, default_value_t = BackendArg::Builtin)]
    pub(super) backend: BackendArg,
    /// Python of the MuJoCo plant (default: $VCC_PYTHON, else this checkout's
    /// target/iceoryx2-venv).
    #[arg(long, value_name = "FILE")]
    python: Option<std::path::PathBuf>,
}

/// The MuJoCo plant script of this checkout.
pub const MUJOCO_PLANT_SCRIPT: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/ipc_bridge/python/mujoco_plant.py"
);

/// The URDF of the built-in UR5 (the same model as `Chain::ur5()`).
const UR5_URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/robots/ur5.urdf");

fn list(v: impl IntoIterator<Item = f64>) -> String {
    v.into_iter()
        .map(|x| format!("{x:e}"))
        .collect::<Vec<_>>()
        .join(",")
}

/// A pose as the plant's 12 numbers: position (m), then the rotation's rows.
fn pose_arg(r: &vcc_core::Mat3, t: &Vec3) -> String {
    let mut v: Vec<f64> = t.iter().copied().collect();
    for i in 0..3 {
        v.extend((0..3).map(|k| r[(i, k)]));
    }
    list(v)
}

/// A DH table (TOML) for the MuJoCo plant, which reads URDF only: the table's [`Serial`] form
/// (vcc_arm::dh::DhTable::to_serial, the same links, inertials and joints the project's model is
/// built from) written as URDF (vcc_arm::export, frames stated there) to
/// `$TMPDIR/vcc-mujoco-<pid>-<name>.urdf` (deleted by the plant once compiled); returns that path.
///
/// [`Serial`]: vcc_arm::Serial
fn dh_as_urdf(path: &str, name: &str) -> Result<String, Failure> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Failure::usage(anyhow::anyhow!("--backend mujoco: {path}: {e}")))?;
    let serial = vcc_arm::dh::DhTable::from_toml(&text)
        .and_then(|t| t.to_serial())
        .map_err(|e| Failure::usage(anyhow::anyhow!("--backend mujoco: {path}: {e}")))?;
    let safe: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    let out = std::env::temp_dir().join(format!("vcc-mujoco-{}-{safe}.urdf", std::process::id()));
    std::fs::write(&out, vcc_arm::export::to_urdf(name, &serial)).map_err(|e| {
        Failure::other(anyhow::anyhow!(
            "--backend mujoco: writing {}: {e}",
            out.display()
        ))
    })?;
    Ok(out.display().to_string())
}

/// The arguments of the MuJoCo plant for this set-up (the model's URDF and tip, the base, the
/// mount, the start configuration, the armature, the limits and the built-in plant's mismatch,
/// its friction extended to `N` joints by [`per_joint`]; `--joints=N` unless `N` is 6).
fn mujoco_args<const N: usize>(
    args: &SimRobotArgs,
    domain: &str,
    arm: &Arm<'_, N>,
) -> Result<Vec<String>, Failure> {
    let generated = arm.spec.is_some_and(|p| p.ends_with(".toml"));
    let urdf = match arm.spec {
        None => UR5_URDF.to_owned(),
        Some(p) if generated => dh_as_urdf(p, arm.name)?,
        Some(p) => p.to_owned(),
    };
    let chain = &arm.nominal;
    let params = PlantParams::default();
    let pay = &params.payload;
    let g = chain.base().r.transpose() * chain.gravity_vector();
    let v = [
        MUJOCO_PLANT_SCRIPT.to_owned(),
        "--urdf".into(),
        urdf,
        "--tip".into(),
        arm.tip_link.to_owned(),
        "--domain".into(),
        domain.to_owned(),
        "--rate".into(),
        format!("{}", args.rate),
        "--command-timeout-ms".into(),
        format!("{}", args.command_timeout_ms),
        "--lease-timeout-ms".into(),
        format!("{}", args.lease_timeout_ms),
        "--velocity-loop".into(),
        match args.velocity_loop {
            LoopArg::Pi => "pi",
            LoopArg::Ideal => "ideal",
        }
        .into(),
        "--duration".into(),
        format!("{}", args.duration),
        "--q0".into(),
        list(arm.q0.iter().copied()),
        "--base".into(),
        pose_arg(&arm.base.r, &arm.base.t),
        "--mount".into(),
        pose_arg(&arm.mount.rot_fo, &arm.mount.r_fo),
        "--armature".into(),
        list(arm.armature.iter().copied()),
        "--speed".into(),
        list(chain.limits().speed.iter().copied()),
        "--gravity".into(),
        list(g.iter().copied()),
        "--mass-scale".into(),
        format!("{}", params.mass_scale),
        "--payload".into(),
        list([
            pay.mass,
            pay.com.x,
            pay.com.y,
            pay.com.z,
            pay.inertia_com[(0, 0)],
            pay.inertia_com[(1, 1)],
            pay.inertia_com[(2, 2)],
        ]),
        "--viscous".into(),
        list(per_joint::<N>(&params.friction.viscous)),
        "--coulomb".into(),
        list(per_joint::<N>(&params.friction.coulomb)),
    ];
    // `--flag=value`: argparse would take a value starting with `-` for an option
    let mut argv = vec![v[0].clone()];
    argv.extend(v[1..].chunks(2).map(|p| p.join("=")));
    if N != JOINTS {
        argv.push(format!("--joints={N}"));
    }
    if args.quiet {
        argv.push("--quiet".into());
    }
    if generated {
        // the plant deletes the generated URDF once MuJoCo has compiled it
        argv.push("--remove-urdf".into());
    }
    Ok(argv)
}

/// The built-in plant's 6 per-joint values for `N` joints: joint `j` takes entry `min(j, 5)` (a
/// 7th joint the wrist's).
fn per_joint<const N: usize>(v: &Vec6) -> impl Iterator<Item = f64> + '_ {
    (0..N).map(|j| v[j.min(JOINTS - 1)])
}

/// Replaces this process with the MuJoCo plant (returns only on failure).
fn exec_mujoco(python: &std::path::Path, argv: &[String]) -> Failure {
    use std::os::unix::process::CommandExt;
    let e = std::process::Command::new(python).args(argv).exec();
    Failure::other(anyhow::anyhow!(
        "--backend mujoco: cannot run {} {MUJOCO_PLANT_SCRIPT}: {e} (create the venv with \
         `bash ipc_bridge/python/setup_venv.sh`, or pass --python)",
        python.display()
    ))
}

/// The node name of `vcc sim-robot`.
pub const NODE_NAME: &str = "vcc-sim-robot";

fn core_err(what: &str, e: vcc_core::Error) -> Failure {
    Failure::other(anyhow::anyhow!("{what}: {e:?}"))
}

impl SimRobotArgs {
    /// The command timeout (ns) and the command lease of --command-timeout-ms and
    /// --lease-timeout-ms (usage errors if they are not > 0 and ordered).
    pub(super) fn timing(&self) -> Result<(u64, CommandLease), Failure> {
        if !(self.command_timeout_ms > 0.0) {
            return Err(Failure::usage(anyhow::anyhow!(
                "--command-timeout-ms: must be > 0, got {}",
                self.command_timeout_ms
            )));
        }
        if !(self.lease_timeout_ms >= self.command_timeout_ms) {
            return Err(Failure::usage(anyhow::anyhow!(
                "--lease-timeout-ms: must be >= --command-timeout-ms ({}), got {}",
                self.command_timeout_ms,
                self.lease_timeout_ms
            )));
        }
        let timeout_ns = (self.command_timeout_ms * 1e6) as u64;
        let lease = CommandLease::new(LeaseConfig {
            timeout_ns: (self.lease_timeout_ms * 1e6) as u64,
            active_ns: timeout_ns,
        });
        Ok((timeout_ns, lease))
    }

    /// The process loop's domain and timing ([`Timing`]); errors as [`SimRobotArgs::timing`].
    fn loop_timing(&self) -> Result<Timing, Failure> {
        let domain = self.domain.resolve()?;
        let period = period_of(self.rate, "--rate")?;
        let (timeout_ns, lease) = self.timing()?;
        Ok(Timing {
            domain,
            period,
            timeout_ns,
            lease,
        })
    }
}

/// What the process loop takes from a set-up of `N` joints: the scene, the nominal model and the
/// command rules.
struct Arm<'a, const N: usize> {
    /// The rig's name.
    rig: &'a str,
    /// The set-up's line on the base ([`vcc_rt::setup::Setup::base_summary`]).
    summary: String,
    /// The base pose `T_0b` (frame 0).
    base: Pose,
    /// The marker's start pose (frame 0).
    start: Pose,
    /// The marker on the flange.
    mount: MarkerMount,
    /// The start configuration, rad.
    q0: JointVec<N>,
    /// The arm model the configuration names (the built-in UR5 by default).
    nominal: Chain<N>,
    /// Reflected rotor inertia per joint, kg m^2.
    armature: JointVec<N>,
    /// The model's name and tip link, and its file (`None`: the built-in UR5).
    name: &'a str,
    tip_link: &'a str,
    spec: Option<&'a str>,
    /// How commands are validated.
    rules: JointCommandRules,
}

/// A plant of `N` joints behind the process loop of [`serve`].
trait JointPlant<const N: usize> {
    /// One tick of `dt` s under `mode` with the commanded `values` (N m or rad/s, the lease
    /// holder's last valid command; zeros in hold); returns the torque applied, N m.
    fn tick(
        &mut self,
        mode: CommandMode,
        values: &JointVec<N>,
        dt: f64,
    ) -> Result<JointVec<N>, Failure>;
    /// Joint positions, rad.
    fn q(&self) -> &JointVec<N>;
    /// Joint velocities, rad/s.
    fn qdot(&self) -> &JointVec<N>;
    /// Why a valid command of `mode` is refused (`None`: taken).
    fn refuses(&self, _mode: CommandMode) -> Option<&'static str> {
        None
    }
}

/// The 6-joint rigid-body plant (`vcc_sim::ur5`): torques clamped to the model's limits,
/// velocity and hold through the joint-velocity loop.
struct RigidPlant {
    plant: Ur5Plant,
    servo: VelocityServo,
    torque_limit: Vec6,
    speed_limit: Vec6,
}

impl JointPlant<JOINTS> for RigidPlant {
    fn tick(&mut self, mode: CommandMode, values: &Vec6, dt: f64) -> Result<Vec6, Failure> {
        Ok(match mode {
            CommandMode::Torque => {
                let tau = values.zip_map(&self.torque_limit, |t, l| t.clamp(-l, l));
                self.plant
                    .step(&tau, dt)
                    .map_err(|e| core_err("plant step", e))?;
                tau
            }
            CommandMode::Velocity => {
                let v = values.zip_map(&self.speed_limit, |v, l| v.clamp(-l, l));
                self.servo
                    .apply(&mut self.plant, &v, dt)
                    .map_err(|e| core_err("velocity loop", e))?
            }
            CommandMode::Hold => self
                .servo
                .apply(&mut self.plant, &Vec6::zeros(), dt)
                .map_err(|e| core_err("hold loop", e))?,
        })
    }
    fn q(&self) -> &Vec6 {
        &self.plant.q
    }
    fn qdot(&self) -> &Vec6 {
        &self.plant.qdot
    }
}

/// The kinematic plant of any joint count (the 7-joint arm's, as
/// `vcc_sim::redundant_scenario`'s): the joints follow the commanded velocity exactly
/// ([`kinematic_step`]); hold is zero velocity; torque commands are refused (no dynamics).
struct KinematicPlant<const N: usize> {
    q: JointVec<N>,
    qdot: JointVec<N>,
    speed: JointVec<N>,
    q_min: JointVec<N>,
    q_max: JointVec<N>,
}

impl<const N: usize> KinematicPlant<N> {
    fn new(chain: &Chain<N>, q0: JointVec<N>) -> Self {
        let pos = chain.position_limits();
        Self {
            q: q0,
            qdot: JointVec::<N>::zeros(),
            speed: chain.limits().speed,
            q_min: pos.min,
            q_max: pos.max,
        }
    }
}

/// One tick of the kinematic plant: `q += clamp(v, +-speed) dt` within `[q_min, q_max]` (a
/// non-finite `v_i` moves nothing); returns the velocity the joints actually had (0 at a
/// position limit they push against), rad/s.
pub fn kinematic_step<const N: usize>(
    q: &mut JointVec<N>,
    v: &JointVec<N>,
    speed: &JointVec<N>,
    q_min: &JointVec<N>,
    q_max: &JointVec<N>,
    dt: f64,
) -> JointVec<N> {
    let mut qdot = JointVec::<N>::zeros();
    for j in 0..N {
        let vj = if v[j].is_finite() {
            v[j].clamp(-speed[j], speed[j])
        } else {
            0.0
        };
        let next = (q[j] + vj * dt).clamp(q_min[j], q_max[j]);
        qdot[j] = (next - q[j]) / dt;
        q[j] = next;
    }
    qdot
}

impl<const N: usize> JointPlant<N> for KinematicPlant<N> {
    fn tick(
        &mut self,
        mode: CommandMode,
        values: &JointVec<N>,
        dt: f64,
    ) -> Result<JointVec<N>, Failure> {
        let v = match mode {
            CommandMode::Velocity => *values,
            CommandMode::Hold | CommandMode::Torque => JointVec::<N>::zeros(),
        };
        self.qdot = kinematic_step(&mut self.q, &v, &self.speed, &self.q_min, &self.q_max, dt);
        Ok(JointVec::<N>::zeros())
    }
    fn q(&self) -> &JointVec<N> {
        &self.q
    }
    fn qdot(&self) -> &JointVec<N> {
        &self.qdot
    }
    fn refuses(&self, mode: CommandMode) -> Option<&'static str> {
        (mode == CommandMode::Torque).then_some("the plant is kinematic")
    }
}

/// The 7-joint set-up as the process loop takes it (the model's speed and effort limits in the
/// command rules).
fn arm7(setup: &RedundantSetup) -> Arm<'_, JOINTS7> {
    let chain = &setup.arm.chain;
    Arm {
        rig: &setup.rig.name,
        summary: setup.base_summary(),
        base: setup.base,
        start: setup.start,
        mount: setup.mount,
        q0: setup.q_start,
        nominal: *chain,
        armature: setup.arm.armature,
        name: &setup.arm.name,
        tip_link: &setup.arm.tip_link,
        spec: Some(&setup.arm_spec),
        rules: JointCommandRules::UR5
            .with_limits(chain.limits().torque.into(), chain.limits().speed.into()),
    }
}

/// The process loop's domain and timing (--domain, --rate, --command-timeout-ms,
/// --lease-timeout-ms), checked before any plant is built.
struct Timing {
    domain: vcc_ipc::Domain,
    period: Duration,
    timeout_ns: u64,
    lease: CommandLease,
}

/// Runs `vcc sim-robot` for the configuration's arm: 6 joints on the rigid-body plant
/// ([`RigidPlant`]), 7 joints on the kinematic plant ([`KinematicPlant`]), both through
/// [`serve`]; or either on MuJoCo ([`run_mujoco`]).
pub fn run(args: &SimRobotArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let (_, any) = args.setup.resolve_any()?;
    let setup = match any {
        vcc_rt::redundant::AnySetup::Six(s) => *s,
        vcc_rt::redundant::AnySetup::Seven(s) => {
            let timing = args.loop_timing()?;
            let arm = arm7(&s);
            if args.backend == BackendArg::Mujoco {
                return run_mujoco(args, &arm, out);
            }
            let mut plant = KinematicPlant::new(&arm.nominal, arm.q0);
            let note = format!(", 7-joint kinematic plant ({})", arm.name);
            return serve(args, timing, &arm, &mut plant, &note, out);
        }
    };
    let timing = args.loop_timing()?;
    // the arm model of the configuration (`robot.model`, `--robot`; default the built-in UR5)
    let arm = Arm {
        rig: &setup.rig.name,
        summary: setup.base_summary(),
        base: setup.base,
        start: setup.start,
        mount: setup.mount,
        q0: Vec6::from(Q_START),
        nominal: *setup.chain.chain(),
        armature: setup.arm.armature,
        name: &setup.arm.name,
        tip_link: &setup.arm.tip_link,
        spec: setup.arm_spec.as_deref(),
        rules: JointCommandRules::UR5,
    };
    let params = PlantParams {
        armature: arm.armature,
        ..PlantParams::default()
    };
    let truth = params
        .true_chain(&arm.nominal)
        .map_err(|e| core_err("plant", e))?;
    let plant = Ur5Plant::new(truth, params.armature, params.substeps, arm.q0)
        .map_err(|e| core_err("plant", e))?;
    let mode = match args.velocity_loop {
        LoopArg::Pi => VelocityLoop::default(),
        LoopArg::Ideal => VelocityLoop::Ideal,
    };
    let mut plant = RigidPlant {
        plant,
        servo: VelocityServo::new(arm.nominal, arm.armature, mode),
        torque_limit: arm.nominal.limits().torque,
        speed_limit: arm.nominal.limits().speed,
    };
    if args.backend == BackendArg::Mujoco {
        return run_mujoco(args, &arm, out);
    }
    serve(args, timing, &arm, &mut plant, "", out)
}

/// Replaces this process with the MuJoCo plant of `arm` (returns only on failure).
fn run_mujoco<const N: usize>(
    args: &SimRobotArgs,
    arm: &Arm<'_, N>,
    out: &mut dyn Write,
) -> Result<(), Failure> {
    Pose::new(arm.mount.rot_fo, arm.mount.r_fo).map_err(|e| core_err("mount", e))?;
    let argv = mujoco_args(args, &args.domain.domain, arm)?;
    let python = args
        .python
        .clone()
        .unwrap_or_else(vcc_servo::demo::default_python);
    writeln!(
        out,
        "sim-robot: backend mujoco: {} {}\nsim-robot: {}",
        python.display(),
        argv.join(" "),
        arm.summary
    )?;
    out.flush()?;
    Err(exec_mujoco(&python, &argv))
}

/// The process loop of `vcc sim-robot` for any joint count: the command lease, validation
/// (`arm.rules`), the command timeout, one plant tick per period, `JointState` (`joints = N`)
/// and the true `MarkerPose` (the nominal model's flange times the mount, on the base)
/// published every tick, a status line every second. `note` follows the rig's name in the
/// first line (the plant, when it is not the rigid-body one).
fn serve<const N: usize>(
    args: &SimRobotArgs,
    timing: Timing,
    arm: &Arm<'_, N>,
    plant: &mut impl JointPlant<N>,
    note: &str,
    out: &mut dyn Write,
) -> Result<(), Failure> {
    let Timing {
        domain,
        period,
        timeout_ns,
        mut lease,
    } = timing;
    let dt = period.as_secs_f64();
    let t_fo = Pose::new(arm.mount.rot_fo, arm.mount.r_fo).map_err(|e| core_err("mount", e))?;

    let node = ipc_common::start_node(&domain, NODE_NAME)?;
    let state_topic = ipc_common::open::<JointState>(&node, &domain)?;
    let pose_topic = ipc_common::open::<MarkerPose>(&node, &domain)?;
    let cmd_topic = ipc_common::open::<JointCommand>(&node, &domain)?;
    let state_pub = state_topic.publisher().map_err(ipc)?;
    let pose_pub = pose_topic.publisher().map_err(ipc)?;
    let cmd_sub = cmd_topic.subscriber(None).map_err(ipc)?;
    let mut validator = Validator::<JointCommand>::new(arm.rules);

    let mut active = CommandMode::Hold;
    let mut values = JointVec::<N>::zeros();
    let mut last_cmd_ns = 0u64;
    let mut last_cmd_seq = 0u64;
    let mut timeouts = 0u64;
    let mut refused = 0u64;
    let mut rejected_shown = 0u64;
    let mut seq = 0u64;
    let end = deadline(args.duration);
    let mut ticker = Ticker::new(period);
    let mut next_status = Duration::from_secs(1);
    writeln!(
        out,
        "sim-robot: {} Hz, rig `{}`{note}, publishing {} and {}, commands on {}\n\
         sim-robot: {}\n\
         sim-robot: base at {:?} m, marker start at {:?} m",
        args.rate,
        arm.rig,
        domain.service_name_string(JointState::SERVICE),
        domain.service_name_string(MarkerPose::SERVICE),
        domain.service_name_string(JointCommand::SERVICE),
        arm.summary,
        arm.base.t.as_slice(),
        arm.start.t.as_slice(),
    )?;
    out.flush()?;

    loop {
        let now = monotonic_ns();
        if let Some(end) = lease.expire(now, |p| cmd_topic.has_publisher(p)) {
            // Nobody holds the robot: hold until the next controller takes the lease.
            active = CommandMode::Hold;
            let (h, why) = match end {
                LeaseEnd::Silent(h) => (h, "silent"),
                LeaseEnd::PublisherGone(h) => (h, "its publisher is gone"),
            };
            eprintln!(
                "sim-robot: lease of session {:#018x} ended after {:.3} s ({why}): holding",
                h.session,
                now.saturating_sub(h.since_ns) as f64 * 1e-9
            );
        }
        while let Some(r) = cmd_sub.receive().map_err(ipc)? {
            // The lease first: other controllers' commands never reach the validator's
            // sequence check.
            let checked = lease
                .admit(r.msg.session, r.origin, now)
                .and_then(|()| validator.accept(&r, now));
            let mode = r.msg.command_mode().unwrap_or(CommandMode::Hold);
            match checked.map(|_| plant.refuses(mode)) {
                Ok(Some(why)) => {
                    refused += 1;
                    if rejected_shown < 10 {
                        eprintln!(
                            "sim-robot: refused {} command seq {}: {why}",
                            mode.name(),
                            r.msg.seq
                        );
                        rejected_shown += 1;
                    }
                }
                Ok(None) => {
                    if let Some(h) = lease.commit(r.msg.session, r.origin, now) {
                        eprintln!(
                            "sim-robot: lease granted to session {:#018x} (publisher {:#x})",
                            h.session, h.origin.0
                        );
                    }
                    active = mode;
                    values = JointVec::<N>::from_fn(|j, _| r.msg.values[j]);
                    last_cmd_ns = now;
                    last_cmd_seq = r.msg.seq;
                }
                Err(e) => {
                    // Every rejection is counted; the first ten are shown.
                    if rejected_shown < 10 {
                        eprintln!("sim-robot: rejected command seq {}: {e}", r.msg.seq);
                        rejected_shown += 1;
                    }
                }
            }
        }
        if active != CommandMode::Hold && now.saturating_sub(last_cmd_ns) > timeout_ns {
            active = CommandMode::Hold;
            timeouts += 1;
        }
        let command = match active {
            CommandMode::Hold => JointVec::<N>::zeros(),
            _ => values,
        };
        let tau = plant.tick(active, &command, dt)?;
        seq += 1;
        let t_ns = monotonic_ns();
        let mut js = JointState {
            t_ns,
            seq,
            last_command_seq: last_cmd_seq,
            lease_session: lease.session(),
            mode: active as u32,
            joints: N as u32,
            ..JointState::default()
        };
        for j in 0..N {
            js.q[j] = plant.q()[j];
            js.qdot[j] = plant.qdot()[j];
            js.tau[j] = tau[j];
        }
        state_pub.publish(&js).map_err(ipc)?;
        let flange = arm
            .nominal
            .flange(plant.q())
            .map_err(|e| core_err("kinematics", e))?;
        let marker = arm.base.compose(&flange).compose(&t_fo);
        let p: Vec3 = marker.t;
        let mp = MarkerPose {
            t_ns,
            seq,
            position: [p.x, p.y, p.z],
            rotation: vcc_ipc::msgs::rotation_rows(&marker.r),
        };
        pose_pub.publish(&mp).map_err(ipc)?;

        if !args.quiet && ticker.elapsed() >= next_status {
            next_status += Duration::from_secs(1);
            let s = validator.stats();
            writeln!(
                out,
                "sim-robot: t={:.0} s seq={} mode={} q=[{}] commands={} rejected={} timeouts={} \
                 missed_ticks={} lease={:#018x} lease_denied={}{}",
                ticker.elapsed().as_secs_f64(),
                seq,
                active.name(),
                plant
                    .q()
                    .iter()
                    .map(|x| format!("{x:.3}"))
                    .collect::<Vec<_>>()
                    .join(","),
                s.accepted,
                s.rejected,
                timeouts,
                ticker.missed,
                lease.session(),
                lease.stats().denied(),
                refused_note(refused, " refused=")
            )?;
            out.flush()?;
        }
        if end.is_some_and(|e| std::time::Instant::now() >= e) || !ticker.wait(&node)? {
            break;
        }
    }
    let s = validator.stats();
    let l = lease.stats();
    writeln!(
        out,
        "sim-robot: stopped after {seq} ticks; commands accepted {} rejected {}{}; {timeouts} \
         command timeouts; {} missed ticks",
        s.accepted,
        s.rejected + l.denied(),
        refused_note(refused, " refused by the plant "),
        ticker.missed
    )?;
    writeln!(
        out,
        "sim-robot: lease: granted {} expired {} released {}; denied {} (other session {}, \
         other publisher {}, banned {}, no session {}); {} publisher(s) banned",
        l.granted,
        l.expired,
        l.released,
        l.denied(),
        l.denied_other_session,
        l.denied_other_publisher,
        l.denied_banned,
        l.denied_no_session,
        l.banned
    )?;
    Ok(())
}

/// `label` and the count of commands the plant refused, or nothing when it refused none (the
/// rigid-body plant refuses none: its lines stay as they were).
fn refused_note(refused: u64, label: &str) -> String {
    if refused == 0 {
        String::new()
    } else {
        format!("{label}{refused}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kinematic_plant_integrates_clamps_speed_and_stops_at_the_limits() {
        type Q = JointVec<7>;
        let speed = Q::repeat(1.0);
        let q_min = Q::repeat(-1.0);
        let q_max = Q::repeat(1.0);
        let mut q = Q::from([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.9995]);
        let v = Q::from([0.5, -2.0, 0.0, f64::NAN, 0.0, 0.0, 1.0]);
        let qdot = kinematic_step(&mut q, &v, &speed, &q_min, &q_max, 1e-3);
        assert_eq!(q[0], 0.5e-3);
        assert_eq!(q[1], -1e-3); // clamped to the speed limit
        assert_eq!(q[3], 0.0); // not finite: no motion
        assert_eq!(q[6], 1.0); // stopped at the limit
        assert!((qdot[6] - 0.5).abs() < 1e-9, "{}", qdot[6]);
        assert!((qdot[1] + 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_kinematic_plant_holds_and_refuses_torque() {
        let chain = vcc_arm::ArmModelN::<7>::load(
            std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/robots/panda.urdf")),
            None,
        )
        .unwrap()
        .chain;
        let q0 = JointVec::<7>::from(vcc_rt::redundant::Q_START_7);
        let mut p = KinematicPlant::new(&chain, q0);
        assert!(p.refuses(CommandMode::Torque).is_some());
        assert!(p.refuses(CommandMode::Velocity).is_none());
        let v = JointVec::<7>::repeat(0.1);
        let tau = p.tick(CommandMode::Torque, &v, 1e-3).unwrap();
        assert_eq!((*p.q(), tau), (q0, JointVec::<7>::zeros()));
        p.tick(CommandMode::Velocity, &v, 1e-3).unwrap();
        assert!((p.q() - q0 - v * 1e-3).abs().max() < 1e-15);
        assert!((p.qdot() - v).abs().max() < 1e-9);
        p.tick(CommandMode::Hold, &v, 1e-3).unwrap();
        assert_eq!(*p.qdot(), JointVec::<7>::zeros());
    }
}
