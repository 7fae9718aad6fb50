#!/usr/bin/env python3
"""The simulated arm on MuJoCo: a ``vcc sim-robot`` plant that nobody in this project wrote.

Loads the arm's URDF with MuJoCo's own URDF compiler (a ``<mujoco><compiler .../></mujoco>``
extension element is inserted at start-up: static bodies are not fused, so the tip link keeps
its frame), adds what URDF has no element for and runs the plant at ``--rate`` (default 1 kHz,
``--substeps`` MuJoCo steps per tick, ``implicitfast`` integrator), on iceoryx2:

* takes ``<domain>/robot/joint_command`` (JointCommand) with the semantics of the built-in plant
  (src/cli/sim_robot.rs): the command lease of ipc_bridge/src/lease.rs (the first valid command's
  session and publisher take it while it is free; it ends after ``--lease-timeout-ms`` without a
  command of the holder or when the holder's node is gone; a publisher that commands while the
  holder is active is banned), the validation of ``JointCommandRules`` (known mode, finite values
  within the torque / speed limits, not older than 50 ms nor more than 1 ms ahead) and the
  ``Validator``'s sequence policy (``Sequences``: seq newer per publisher in 64-bit serial-number
  arithmetic, duplicates rejected, a counter restarted within one publisher accepted at its second
  lower seq), modes torque (N m, held over the tick, clamped to the effort limits), velocity
  (rad/s clamped to the speed limits, through the driver's joint-velocity PI on the *nominal*
  model: ``tau = g(q) + diag(M(q) + armature) (w e + w^2/4 E)``, w = 100 rad/s, or ideal
  tracking) and hold (the PI with zero command); without a valid command for
  ``--command-timeout-ms`` it falls back to hold;
* publishes every tick ``<domain>/robot/joint_state`` (JointState: q, qdot, the applied torque,
  the last applied command's seq, the lease's session, the mode) and ``<domain>/sim/marker_pose``
  (MarkerPose: the marker pose in frame 0 = ``--base`` * MuJoCo's pose of the tip body *
  ``--mount``, for ``vcc sim-camera``).

The arm has ``--joints`` moving joints from the root to the tip (6, or 7 for the Franka Panda:
``JointState.v3`` / ``JointCommand.v3`` carry ``joints`` and arrays of ``MAX_JOINTS = 7``); every
per-joint list below has that many numbers.

The model: the URDF's inertials, joint axes, limits (``range``; the effort limits become the
motors' ``ctrlrange``) and ``<dynamics damping friction>`` (MuJoCo ``damping`` and
``frictionloss``); ``--armature`` (kg m^2, URDF has none) on each joint; ``--gravity`` (m/s^2, base
frame). The *true* arm differs from the nominal one as ``--mass-scale`` (every body's mass and
inertia), ``--payload`` (a body fixed to the tip) and ``--viscous`` / ``--coulomb`` (added to
damping / frictionloss) say; ``vcc sim-robot --backend mujoco`` passes the values of the built-in
plant (vcc_sim::ur5::PlantParams::default()). MuJoCo's dry friction is a constraint
(``frictionloss``), not the built-in plant's ``tanh(qdot / 0.01)``: a different plant by design.

``--print-dynamics`` prints the nominal model's ``M(q)`` (kg m^2, with armature), ``g(q)`` (N m)
and the tip body's pose in the base frame (m, rotation rows) as JSON for each ``--q`` and exits
(no iceoryx2; tests/mujoco_plant.rs compares them with the project's model of the same URDF).

The plant asks for ``SCHED_FIFO`` at ``--priority`` (default 60, below vcc-rt's 80), as a robot
controller runs: a Python tick costs ~0.15 ms, and at normal priority a loaded machine delays it
past the controller's joint-state staleness limit. Late ticks run back to back to catch up
(at most 50, then skipped and counted as missed).

Needs ``mujoco`` and ``iceoryx2`` (``ipc_bridge/python/setup_venv.sh`` pins both). Stops on
SIGINT/SIGTERM or after ``--duration``; prints a status line every second unless ``--quiet``.
"""

import argparse
import json
import math
import os
import re
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vcc_msgs  # noqa: E402

NODE_NAME = "vcc-sim-robot"
# JointCommandRules::UR5 freshness: age up to 50 ms, lead up to 1 ms.
MAX_AGE_NS = 50_000_000
MAX_FUTURE_NS = 1_000_000
# Banned publishers kept (lease.rs BANNED).
BANNED = 16
# The driver's velocity loop bandwidth, rad/s (vcc_sim::ur5::VelocityLoop::default()).
BANDWIDTH = 100.0
# The lease holder's node is checked every this many ticks.
NODE_CHECK = 100
# Ticks run back to back to catch up with the clock before late ticks are skipped instead.
CATCH_UP = 50
COMPILER = (
    '<mujoco><compiler fusestatic="false" discardvisual="true" balanceinertia="false" '
    'autolimits="true" angle="radian"/></mujoco>'
)


def floats(text: str, n: int, what: str):
    """``n`` floats from a comma- or space-separated string (exits naming ``what``)."""
    try:
        v = [float(x) for x in re.split(r"[,\s]+", text.strip()) if x]
    except ValueError:
        sys.exit(f"mujoco_plant: {what}: not numbers: {text!r}")
    if len(v) != n or not all(math.isfinite(x) for x in v):
        sys.exit(f"mujoco_plant: {what}: expected {n} finite numbers, got {text!r}")
    return v


def load_spec(mujoco, urdf_path: str):
    """The MjSpec of the URDF with the compiler extension inserted after ``<robot ...>``."""
    try:
        text = open(urdf_path, encoding="utf-8").read()
    except OSError as e:
        sys.exit(f"mujoco_plant: --urdf {urdf_path}: {e}")
    text, n = re.subn(r"(<robot\b[^>]*>)", r"\1" + COMPILER, text, count=1)
    if n != 1:
        sys.exit(f"mujoco_plant: --urdf {urdf_path}: no <robot> element")
    try:
        return mujoco.MjSpec.from_string(text)
    except Exception as e:  # noqa: BLE001 (MuJoCo raises ValueError or its own errors)
        sys.exit(f"mujoco_plant: --urdf {urdf_path}: MuJoCo cannot load it: {e}")


def build(mujoco, args, true_arm: bool):
    """The compiled model (nominal, or the true arm with the mismatch), the tip body's id and the
    effort limits (N m) of the joints on the path from the root to the tip (exactly
    ``--joints``: 6, or 7 for the Franka Panda)."""
    spec = load_spec(mujoco, args.urdf)
    spec.option.timestep = 1.0 / (args.rate * args.substeps)
    spec.option.gravity = args.gravity
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    tip = spec.body(args.tip)
    if tip is None:
        sys.exit(f"mujoco_plant: --tip {args.tip}: no such link in {args.urdf}")
    chain = []
    b = tip
    while b is not None and b.name != "world":
        chain.append(b)
        b = b.parent
    chain.reverse()
    joints = [j for body in chain for j in body.joints]
    if len(joints) != args.joints:
        sys.exit(
            f"mujoco_plant: {args.urdf}: {len(joints)} moving joints from the root to "
            f"{args.tip}, --joints says {args.joints}"
        )
    effort = []
    for i, j in enumerate(joints):
        # MuJoCo's URDF reader puts <limit effort> into the joint's actuator force range
        e = float(j.actfrcrange[1])
        if not (e > 0 and math.isfinite(e)):
            sys.exit(f"mujoco_plant: {args.urdf}: joint {j.name} has no <limit effort> > 0")
        effort.append(e)
        j.armature = args.armature[i]
        if true_arm:
            j.damping = [j.damping[0] + args.viscous[i]] + list(j.damping[1:])
            j.frictionloss = j.frictionloss + args.coulomb[i]
        a = spec.add_actuator()
        a.name = f"motor_{j.name}"
        a.target = j.name
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.ctrllimited = True
        a.ctrlrange = [-e, e]
    if true_arm:
        for body in spec.bodies:
            if body.name == "world":
                continue
            body.mass = body.mass * args.mass_scale
            body.inertia = [x * args.mass_scale for x in body.inertia]
        m, cx, cy, cz, ixx, iyy, izz = args.payload
        if m > 0:
            p = tip.add_body()
            p.name = "payload"
            p.mass = m
            p.ipos = [cx, cy, cz]
            p.inertia = [ixx, iyy, izz]
            p.explicitinertial = True
    try:
        model = spec.compile()
    except Exception as e:  # noqa: BLE001
        sys.exit(f"mujoco_plant: {args.urdf}: MuJoCo cannot compile it: {e}")
    jids = [model.joint(j.name).id for j in joints]
    dofs = [int(model.jnt_dofadr[i]) for i in jids]
    if dofs != list(range(args.joints)) or model.nv != args.joints:
        sys.exit(f"mujoco_plant: {args.urdf}: the arm's joints are not the model's only dofs")
    return model, model.body(args.tip).id, effort


class Nominal:
    """The driver's model: M(q) (with armature) and g(q) of the nominal arm."""

    def __init__(self, mujoco, model):
        self.mj = mujoco
        self.m = model
        self.d = mujoco.MjData(model)

    def dynamics(self, q):
        import numpy as np

        self.d.qpos[:] = q
        self.d.qvel[:] = 0.0
        self.mj.mj_forward(self.m, self.d)
        full = np.zeros((self.m.nv, self.m.nv))
        self.mj.mj_fullM(self.m, self.d, full)
        return full, self.d.qfrc_bias.copy()


class VelocityPi:
    """The joint-velocity PI of vcc_core::control::JointVelocityPi on the nominal model."""

    def __init__(self, nominal: Nominal, limit):
        import numpy as np

        self.nominal = nominal
        self.limit = np.asarray(limit)
        self.integral = np.zeros(len(limit))

    def torque(self, q, qdot, cmd, dt):
        import numpy as np

        w = BANDWIDTH
        err = cmd - qdot
        integral = self.integral + err * dt
        full, g = self.nominal.dynamics(q)
        tau = np.clip(g + np.diag(full) * (err * w + integral * (w * w / 4.0)), -self.limit,
                      self.limit)
        if np.all(np.isfinite(tau)):
            self.integral = integral
        return tau


class Lease:
    """ipc_bridge/src/lease.rs in Python (holder = (session, publisher id, node id))."""

    def __init__(self, timeout_ns: int, active_ns: int):
        self.timeout_ns = timeout_ns
        self.active_ns = active_ns
        self.holder = None  # dict(session, origin, node, since, last)
        self.banned = [None] * BANNED
        self.next_ban = 0
        self.granted = self.expired = self.released = self.denied = self.bans = 0

    def session(self) -> int:
        return self.holder["session"] if self.holder else 0

    def expire(self, now_ns: int, node_alive):
        """Ends the lease of a holder silent for longer than the timeout, or (``node_alive``
        given) whose node is gone; returns (holder, why) then."""
        h = self.holder
        if h is None:
            return None
        if now_ns - h["last"] > self.timeout_ns:
            self.expired += 1
            why = "silent"
        elif node_alive is not None and not node_alive(h["node"]):
            self.released += 1
            why = "its publisher is gone"
        else:
            return None
        self.holder = None
        return h, why

    def admit(self, session: int, origin: int, now_ns: int) -> str:
        """'' if admitted, else why not."""
        h = self.holder
        if h is not None:
            if h["session"] == session and h["origin"] == origin:
                return ""
            if (h["origin"] != origin and now_ns - h["last"] <= self.active_ns
                    and origin not in self.banned):
                self.banned[self.next_ban] = origin
                self.next_ban = (self.next_ban + 1) % BANNED
                self.bans += 1
            self.denied += 1
            return "lease held by another session or publisher"
        if session == 0:
            self.denied += 1
            return "no session"
        if origin in self.banned:
            self.denied += 1
            return "banned publisher"
        return ""

    def commit(self, session: int, origin: int, node: int, now_ns: int) -> bool:
        h = self.holder
        if h is not None:
            if h["session"] == session and h["origin"] == origin:
                h["last"] = now_ns
            return False
        if session == 0 or origin in self.banned:
            return False
        self.holder = dict(session=session, origin=origin, node=node, since=now_ns, last=now_ns)
        self.granted += 1
        return True


# Publishers whose sequence is remembered (validate.rs PUBLISHER_SLOTS).
PUBLISHER_SLOTS = 8


def newer(seq: int, last: int) -> bool:
    """``seq`` is newer than ``last`` in 64-bit serial-number arithmetic (``0 < seq - last <
    2^63``, wrapping): validate.rs ``newer``."""
    d = (seq - last) % (1 << 64)
    return d != 0 and d < (1 << 63)


class Sequences:
    """The sequence policy of ipc_bridge/src/validate.rs ``Validator`` for commands that passed
    the content checks, per publisher (``origin``, iceoryx2's publisher id):

    * the first command of a publisher not seen before starts its sequence (up to
      ``PUBLISHER_SLOTS`` publishers are remembered, the least recently seen is forgotten);
    * from a known publisher ``seq`` must be newer than its last accepted one (``newer``: a
      64-bit counter that wraps to 0 goes on);
    * the same ``seq`` again is a duplicate: rejected;
    * a lower ``seq`` is rejected and remembered as a candidate restart; if the publisher's next
      ``seq`` is again not newer than its last accepted one but newer than that candidate, the
      controller restarted its counter (a restarted controller keeping its publisher): accepted
      (``restarts`` counts them) and the sequence continues from it.
    """

    def __init__(self):
        # origin -> [last accepted seq, pending candidate or None, clock when last seen]
        self.streams = {}
        self.clock = 0
        self.restarts = 0

    def accept(self, seq: int, origin: int):
        """``('', restarted)`` if ``seq`` is accepted from ``origin``, else ``(why, False)``."""
        self.clock += 1
        s = self.streams.get(origin)
        if s is None:
            if len(self.streams) >= PUBLISHER_SLOTS:
                del self.streams[min(self.streams, key=lambda o: self.streams[o][2])]
            self.streams[origin] = [seq, None, self.clock]
            return "", False
        s[2] = self.clock
        last, pending = s[0], s[1]
        if seq == last:
            return f"duplicate seq {seq}", False
        restarted = False
        if not newer(seq, last):
            if pending is not None and newer(seq, pending):
                restarted = True
                self.restarts += 1
            else:
                s[1] = seq
                return f"seq {seq} not increasing (last {last})", False
        s[0], s[1] = seq, None
        return "", restarted


def check_command(msg, seqs: Sequences, origin: int, torque_max, speed_max, now_ns: int) -> str:
    """JointCommandRules + the Validator's sequence policy (``Sequences``); '' if valid, else
    why not."""
    n = len(torque_max)
    if msg.joints != n:
        return f"joints = {msg.joints}, this arm has {n}"
    if any(v != 0.0 for v in list(msg.values)[n:]):
        return "values beyond the joint count must be 0"
    vals = list(msg.values)[:n]
    if msg.mode == vcc_msgs.MODE_TORQUE:
        lim = torque_max
    elif msg.mode == vcc_msgs.MODE_VELOCITY:
        lim = speed_max
    elif msg.mode == vcc_msgs.MODE_HOLD:
        lim = None
    else:
        return f"unknown mode {msg.mode}"
    if lim is not None:
        for i, (v, m) in enumerate(zip(vals, lim)):
            if not math.isfinite(v) or abs(v) > m:
                return f"values[{i}] = {v} out of +-{m}"
    if now_ns > msg.t_ns and now_ns - msg.t_ns > MAX_AGE_NS:
        return f"stale: {(now_ns - msg.t_ns) * 1e-6:.1f} ms old"
    if msg.t_ns > now_ns + MAX_FUTURE_NS:
        return "timestamp in the future"
    why, restarted = seqs.accept(int(msg.seq), origin)
    if restarted:
        print(f"sim-robot: command seq restarted at {msg.seq} (publisher {origin:#x})",
              file=sys.stderr)
    return why


def rotation(rows):
    import numpy as np

    return np.asarray(rows, dtype=float).reshape(3, 3)


def print_dynamics(mujoco, args) -> int:
    import numpy as np

    model, tip, _ = build(mujoco, args, true_arm=False)
    nom = Nominal(mujoco, model)
    out = []
    for q in args.q:
        full, g = nom.dynamics(np.asarray(q))
        out.append({"q": list(q), "mass_matrix": full.tolist(), "gravity": g.tolist(),
                    "armature": [float(x) for x in model.dof_armature],
                    "tip_position": nom.d.xpos[tip].tolist(),
                    "tip_rotation": nom.d.xmat[tip].reshape(3, 3).tolist()})
    print(json.dumps(out))
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--urdf", required=True, help="the arm's URDF")
    ap.add_argument("--tip", default="flange", help="tip link (the marker is mounted on it)")
    ap.add_argument("--domain", default=vcc_msgs.DEFAULT_DOMAIN)
    ap.add_argument("--rate", type=float, default=1000.0, help="tick rate, Hz")
    ap.add_argument("--substeps", type=int, default=1, help="MuJoCo steps per tick")
    ap.add_argument("--command-timeout-ms", type=float, default=50.0)
    ap.add_argument("--lease-timeout-ms", type=float, default=200.0)
    ap.add_argument("--velocity-loop", choices=["pi", "ideal"], default="pi")
    ap.add_argument("--duration", type=float, default=0.0, help="s (0 = until SIGINT/SIGTERM)")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--joints", type=int, default=vcc_msgs.JOINTS,
                    help="moving joints from the root to the tip: 6, or up to MAX_JOINTS = 7 "
                         "(the per-joint lists below have this many numbers; default zeros)")
    ap.add_argument("--q0", default=None, help="start joint angles, rad")
    ap.add_argument("--base", default="0,0,0,1,0,0,0,1,0,0,0,1",
                    help="T_0b: position (m) then rotation rows (12 numbers)")
    ap.add_argument("--mount", default="0,0,0.05,1,0,0,0,-1,0,0,0,-1",
                    help="T_fo, tip to marker: position (m) then rotation rows (12 numbers)")
    ap.add_argument("--armature", default=None, help="kg m^2 per joint")
    ap.add_argument("--speed", default=None, help="speed limits, rad/s (default pi)")
    ap.add_argument("--gravity", default="0,0,-9.81", help="m/s^2 in the base frame")
    ap.add_argument("--mass-scale", type=float, default=1.0, help="true arm: factor on inertias")
    ap.add_argument("--payload", default="0,0,0,0,0,0,0",
                    help="true arm: mass kg, CoM in the tip frame m, diagonal inertia kg m^2")
    ap.add_argument("--viscous", default=None, help="true arm: added damping, N m s")
    ap.add_argument("--coulomb", default=None, help="true arm: added frictionloss, N m")
    ap.add_argument("--priority", type=int, default=60,
                    help="SCHED_FIFO priority of the plant like a robot controller's (0 = none; "
                         "a refusal is a warning)")
    ap.add_argument("--remove-urdf", action="store_true",
                    help="delete --urdf once compiled (a file generated for this run, e.g. "
                         "from a DH table by vcc sim-robot)")
    ap.add_argument("--print-dynamics", action="store_true")
    ap.add_argument("--q", action="append", default=[], help="with --print-dynamics: a q, rad")
    args = ap.parse_args()
    n = args.joints
    if not 1 <= n <= vcc_msgs.MAX_JOINTS:
        sys.exit(f"mujoco_plant: --joints must be 1..{vcc_msgs.MAX_JOINTS}, got {n}")
    zeros = ",".join(["0"] * n)
    if not (args.rate > 0 and math.isfinite(args.rate)) or args.substeps < 1:
        sys.exit("mujoco_plant: --rate must be > 0 and --substeps >= 1")
    if not args.command_timeout_ms > 0 or not args.lease_timeout_ms >= args.command_timeout_ms:
        sys.exit("mujoco_plant: need --command-timeout-ms > 0 and --lease-timeout-ms >= it")
    args.q0 = floats(args.q0 or zeros, n, "--q0")
    args.base = floats(args.base, 12, "--base")
    args.mount = floats(args.mount, 12, "--mount")
    args.armature = floats(args.armature or zeros, n, "--armature")
    args.gravity = floats(args.gravity, 3, "--gravity")
    args.payload = floats(args.payload, 7, "--payload")
    args.viscous = floats(args.viscous or zeros, n, "--viscous")
    args.coulomb = floats(args.coulomb or zeros, n, "--coulomb")
    args.speed = floats(args.speed, n, "--speed") if args.speed else [math.pi] * n
    args.q = [floats(q, n, "--q") for q in args.q]
    if any(a < 0 for a in args.armature) or not args.mass_scale > 0:
        sys.exit("mujoco_plant: --armature must be >= 0 and --mass-scale > 0")

    try:
        import mujoco
        import numpy as np
    except ModuleNotFoundError as e:
        sys.exit(f"mujoco_plant: {e}: create the venv with ipc_bridge/python/setup_venv.sh")
    if args.print_dynamics:
        return print_dynamics(mujoco, args)

    true_model, tip_id, effort = build(mujoco, args, true_arm=True)
    nominal = Nominal(mujoco, build(mujoco, args, true_arm=False)[0])
    if args.remove_urdf:
        try:
            os.remove(args.urdf)
        except OSError as e:
            print(f"sim-robot: warning: cannot remove {args.urdf}: {e}", file=sys.stderr)
    data = mujoco.MjData(true_model)
    data.qpos[:] = args.q0
    mujoco.mj_forward(true_model, data)
    dt = 1.0 / args.rate
    effort = np.asarray(effort)
    speed = np.asarray(args.speed)
    pi = VelocityPi(nominal, effort)
    ideal = args.velocity_loop == "ideal"
    r_0b, p_0b = rotation(args.base[3:]), np.asarray(args.base[:3])
    r_fo, p_fo = rotation(args.mount[3:]), np.asarray(args.mount[:3])

    if args.priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.priority))
        except (OSError, AttributeError) as e:
            print(f"sim-robot: warning: SCHED_FIFO {args.priority} refused ({e}): normal "
                  "scheduling, ticks may run late on a loaded machine", file=sys.stderr)
    iox2 = vcc_msgs.load_iceoryx2()
    stop = vcc_msgs.stop_on_signals()
    node = vcc_msgs.create_node(iox2, args.domain, NODE_NAME)
    state_svc = vcc_msgs.open_service(iox2, node, args.domain, "joint_state")
    pose_svc = vcc_msgs.open_service(iox2, node, args.domain, "marker_pose")
    cmd_svc = vcc_msgs.open_service(iox2, node, args.domain, "joint_command")
    state_pub = vcc_msgs.create_publisher(iox2, state_svc, "joint_state")
    pose_pub = vcc_msgs.create_publisher(iox2, pose_svc, "marker_pose")
    cmd_sub = vcc_msgs.create_subscriber(cmd_svc)

    def node_alive(node_id: int) -> bool:
        try:
            for s in cmd_svc.nodes:
                if type(s).__name__ == "Alive" and int(s._0.id.value) == node_id:
                    return True
            return False
        except Exception:  # noqa: BLE001 (an API we cannot read: rely on the timeout)
            return True

    timeout_ns = int(args.command_timeout_ms * 1e6)
    lease = Lease(int(args.lease_timeout_ms * 1e6), timeout_ns)
    seqs = Sequences()
    active = vcc_msgs.MODE_HOLD
    values = np.zeros(n)
    last_cmd_ns = last_cmd_seq = 0
    accepted = rejected = timeouts = missed = shown = 0
    seq = 0
    print(
        f"sim-robot: MuJoCo {mujoco.__version__} plant of {args.urdf} (tip {args.tip}): "
        f"{args.rate:g} Hz x {args.substeps} steps, mass x{args.mass_scale:g}, payload "
        f"{args.payload[0]:g} kg; publishing {vcc_msgs.service_name(args.domain, 'joint_state')} "
        f"and {vcc_msgs.service_name(args.domain, 'marker_pose')}, commands on "
        f"{vcc_msgs.service_name(args.domain, 'joint_command')}",
        flush=True,
    )
    period_ns = int(round(1e9 / args.rate))
    t0 = time.monotonic_ns()
    next_ns = t0
    next_status = t0 + 1_000_000_000
    end_ns = t0 + int(args.duration * 1e9) if args.duration > 0 else None
    while not stop["now"]:
        now = vcc_msgs.monotonic_ns()
        # the holder's node is looked up every NODE_CHECK ticks (it reads the service's files)
        ended = lease.expire(now, node_alive if seq % NODE_CHECK == 0 else None)
        if ended:
            active = vcc_msgs.MODE_HOLD
            h, why = ended
            print(f"sim-robot: lease of session {h['session']:#018x} ended after "
                  f"{(now - h['since']) * 1e-9:.3f} s ({why}): holding", file=sys.stderr)
        while True:
            sample = cmd_sub.receive()
            if sample is None:
                break
            msg = vcc_msgs.JointCommand.from_buffer_copy(sample.payload().contents)
            header = sample.header
            origin = int(header.publisher_id.value)
            node_id = int(header.node_id.value)
            sample.delete()
            now = vcc_msgs.monotonic_ns()
            why = lease.admit(msg.session, origin, now)
            if not why:
                why = check_command(msg, seqs, origin, effort, speed, now)
            if why:
                rejected += 1
                if shown < 10:
                    print(f"sim-robot: rejected command seq {msg.seq}: {why}", file=sys.stderr)
                    shown += 1
                continue
            accepted += 1
            if lease.commit(msg.session, origin, node_id, now):
                print(f"sim-robot: lease granted to session {msg.session:#018x} "
                      f"(publisher {origin:#x})", file=sys.stderr)
            active = msg.mode
            values = np.asarray(list(msg.values)[:n])
            last_cmd_ns = now
            last_cmd_seq = msg.seq
        if active != vcc_msgs.MODE_HOLD and now - last_cmd_ns > timeout_ns:
            active = vcc_msgs.MODE_HOLD
            timeouts += 1
        q, qdot = data.qpos.copy(), data.qvel.copy()
        if active == vcc_msgs.MODE_TORQUE:
            tau = np.clip(values, -effort, effort)
        elif active == vcc_msgs.MODE_VELOCITY and ideal:
            tau = None
            v = np.clip(values, -speed, speed)
        else:
            v = np.clip(values, -speed, speed) if active == vcc_msgs.MODE_VELOCITY else np.zeros(n)
            tau = None if ideal else pi.torque(q, qdot, v, dt)
        if tau is None:
            data.qpos[:] = q + v * dt
            data.qvel[:] = v
            data.ctrl[:] = 0.0
            mujoco.mj_forward(true_model, data)
            tau = np.zeros(n)
        else:
            data.ctrl[:] = tau
            for _ in range(args.substeps):
                mujoco.mj_step(true_model, data)
            # mj_step leaves the poses of the state before its last integration: the marker
            # pose is published for the new q
            mujoco.mj_kinematics(true_model, data)
        if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
            print("sim-robot: the MuJoCo state is not finite: stopping", file=sys.stderr)
            return 1
        seq += 1
        t_ns = vcc_msgs.monotonic_ns()
        js = vcc_msgs.JointState()
        js.t_ns, js.seq, js.last_command_seq = t_ns, seq, last_cmd_seq
        js.lease_session, js.mode, js.joints = lease.session(), active, n
        for j in range(n):
            js.q[j] = float(data.qpos[j])
            js.qdot[j] = float(data.qvel[j])
            js.tau[j] = float(tau[j])
        state_pub.loan_uninit().write_payload(js).send()
        r_bf = data.xmat[tip_id].reshape(3, 3)
        p_bf = data.xpos[tip_id]
        r_0o = r_0b @ r_bf @ r_fo
        p_0o = p_0b + r_0b @ (p_bf + r_bf @ p_fo)
        mp = vcc_msgs.MarkerPose()
        mp.t_ns, mp.seq = t_ns, seq
        for i in range(3):
            mp.position[i] = float(p_0o[i])
            for k in range(3):
                mp.rotation[i][k] = float(r_0o[i, k])
        pose_pub.loan_uninit().write_payload(mp).send()

        now = vcc_msgs.monotonic_ns()
        if not args.quiet and now >= next_status:
            next_status += 1_000_000_000
            qs = ",".join(f"{x:.3f}" for x in data.qpos)
            print(f"sim-robot: t={(now - t0) * 1e-9:.0f} s seq={seq} mode={active} q=[{qs}] "
                  f"commands={accepted} rejected={rejected} timeouts={timeouts} "
                  f"missed_ticks={missed} lease={lease.session():#018x} "
                  f"lease_denied={lease.denied}", flush=True)
        if end_ns is not None and now >= end_ns:
            break
        next_ns += period_ns
        if now > next_ns + CATCH_UP * period_ns:
            # Further behind than the catch-up allows: skip those ticks (counted) and resync.
            late = (now - next_ns) // period_ns
            missed += late
            next_ns += late * period_ns
        # Less behind: the next ticks run at once, so that simulated time keeps up with the
        # clock although Python's sleep wakes late on a loaded machine.
        wait = next_ns - vcc_msgs.monotonic_ns()
        if wait > 0:
            time.sleep(wait * 1e-9)
    print(f"sim-robot: stopped after {seq} ticks; commands accepted {accepted} rejected "
          f"{rejected} ({seqs.restarts} seq restarts); {timeouts} command timeouts; {missed} missed "
          "ticks", flush=True)
    print(f"sim-robot: lease: granted {lease.granted} expired {lease.expired} released "
          f"{lease.released}; denied {lease.denied}; {lease.bans} publisher(s) banned",
          flush=True)
    state_pub.delete()
    pose_pub.delete()
    del cmd_sub, state_svc, pose_svc, cmd_svc, node
    return 0


if __name__ == "__main__":
    sys.exit(main())
