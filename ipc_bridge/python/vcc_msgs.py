"""vcc-servo iceoryx2 wire contract for Python producers and consumers (ctypes).

Mirror of the Rust crate vcc-ipc (ipc_bridge/src/msgs, qos.rs, services.rs) and of
ipc_bridge/include/vcc_msgs.h; ipc_bridge/tests/layout.rs runs ``python3 vcc_msgs.py --layout``
and compares every size, alignment, field offset, constant, service name and QoS value with
the Rust definitions. Change all three together.

Importing this module needs only the standard library; the iceoryx2 helpers at the bottom
import ``iceoryx2`` (pinned: ``iceoryx2==0.9.3``, the version of the Rust side; 0.9 and 0.10
do not interoperate) when they are called. Like the Rust side, they refuse a domain with a
broken or foreign iceoryx2 file (``check_domain_files``, ``UnusableFile``) and a service created
by another process with other QoS settings (``verify_service``, ``QosMismatch``). A Python
controller must put its own random non-zero session id in every JointCommand (for example
``int.from_bytes(os.urandom(8), "little") | 1``): the robot applies only the commands of the
session holding its lease and names it in ``JointState.lease_session``.

Times are CLOCK_MONOTONIC in ns (``time.monotonic_ns()``); ``seq`` increases by one per
published sample. Pixels are px, joint angles rad, speeds rad/s, torques N m, positions m,
rotations row-major 3x3.
"""

import ctypes
import sys
import time

ICEORYX2_VERSION = "0.9.3"

MAX_POINTS = 8
JOINTS = 6
MAX_JOINTS = 7

MODE_HOLD = 0
MODE_TORQUE = 1
MODE_VELOCITY = 2

STATE_STARTING = 0
STATE_WAITING = 1
STATE_RUNNING = 2
STATE_HOLDING = 3
STATE_FAULT = 4
STATE_STOPPED = 5

TARGET_FEATURES = 1
TARGET_POSE = 2
FRAME_RIG = 0
FRAME_TASK = 1

FAULT_FEATURES_STALE = 1 << 0
FAULT_JOINT_STATE_STALE = 1 << 1
FAULT_FEATURES_INVALID = 1 << 2
FAULT_JOINT_STATE_INVALID = 1 << 3
FAULT_OVERRUN_LIMIT = 1 << 4
FAULT_SINGULAR = 1 << 5
FAULT_LIMIT = 1 << 6
FAULT_IPC = 1 << 7
FAULT_RT_SETUP = 1 << 8
FAULT_TARGET_INVALID = 1 << 9

IMAGE_MAX_WIDTH = 1280
IMAGE_MAX_HEIGHT = 720
IMAGE_CAPACITY = IMAGE_MAX_WIDTH * IMAGE_MAX_HEIGHT * 3
PIXEL_MONO8 = 1
PIXEL_BGR8 = 2

CAUSE_NAMES = [
    "none",
    "inputs_ready",
    "recovered",
    "features_stale",
    "features_invalid",
    "stereo_mismatch",
    "joint_state_stale",
    "joint_state_invalid",
    "near_singular",
    "overrun_limit",
    "limit_violated",
    "position_limit",
    "joint_jump",
    "over_acceleration",
    "over_torque",
    "non_finite_output",
    "fault_reset",
]
CONTROLLER_NAMES = ["kinematic", "classical", "smc", "smc-velocity"]
REJECT_NAMES = [
    "non_finite",
    "out_of_range",
    "stale",
    "timestamp",
    "sequence",
    "duplicate",
    "stereo_mismatch",
    "malformed",
    "unusable",
    "other",
]
REJECT_CAUSES = len(REJECT_NAMES)
for _i, _n in enumerate(CAUSE_NAMES):
    globals()[f"CAUSE_{_n.upper()}"] = _i
for _i, _n in enumerate(CONTROLLER_NAMES):
    globals()[f"CONTROLLER_{_n.upper().replace('-', '_')}"] = _i
for _i, _n in enumerate(REJECT_NAMES):
    globals()[f"REJECT_{_n.upper()}"] = _i

_CONSTANTS = [
    "MAX_POINTS",
    "JOINTS",
    "MAX_JOINTS",
    "MODE_HOLD",
    "MODE_TORQUE",
    "MODE_VELOCITY",
    "STATE_STARTING",
    "STATE_WAITING",
    "STATE_RUNNING",
    "STATE_HOLDING",
    "STATE_FAULT",
    "STATE_STOPPED",
    "TARGET_FEATURES",
    "TARGET_POSE",
    "FRAME_RIG",
    "FRAME_TASK",
    "FAULT_FEATURES_STALE",
    "FAULT_JOINT_STATE_STALE",
    "FAULT_FEATURES_INVALID",
    "FAULT_JOINT_STATE_INVALID",
    "FAULT_OVERRUN_LIMIT",
    "FAULT_SINGULAR",
    "FAULT_LIMIT",
    "FAULT_IPC",
    "FAULT_RT_SETUP",
    "FAULT_TARGET_INVALID",
    "IMAGE_MAX_WIDTH",
    "IMAGE_MAX_HEIGHT",
    "IMAGE_CAPACITY",
    "PIXEL_MONO8",
    "PIXEL_BGR8",
]
_CONSTANTS += [f"CAUSE_{n.upper()}" for n in CAUSE_NAMES]
_CONSTANTS += [f"CONTROLLER_{n.upper().replace('-', '_')}" for n in CONTROLLER_NAMES]
_CONSTANTS += ["REJECT_CAUSES"] + [f"REJECT_{n.upper()}" for n in REJECT_NAMES]

_u32 = ctypes.c_uint32
_u64 = ctypes.c_uint64
_f64 = ctypes.c_double
_Points = (_f64 * 2) * MAX_POINTS
_Joints = _f64 * JOINTS
_JointsMax = _f64 * MAX_JOINTS
_Vec3 = _f64 * 3
_Mat3 = (_f64 * 3) * 3
_Rejects = _u64 * REJECT_CAUSES


class StereoFeatures(ctypes.Structure):
    """Stereo features of one frame (296 bytes). Point i = (left[i], right[i]), valid if
    i < n_points and bit i of valid_mask is set."""

    _fields_ = [
        ("t_capture_ns", _u64),
        ("t_publish_ns", _u64),
        ("seq", _u64),
        ("frame_id", _u64),
        ("n_points", _u32),
        ("valid_mask", _u32),
        ("left", _Points),
        ("right", _Points),
    ]

    @staticmethod
    def type_name() -> str:
        return "vcc.StereoFeatures.v1"


class JointState(ctypes.Structure):
    """Measured joint state (208 bytes; v2 added ``lease_session``: the session of the
    controller holding the robot's command lease, 0 = none; v3 carries up to MAX_JOINTS joints,
    ``joints`` of them active, the entries beyond 0)."""

    _fields_ = [
        ("t_ns", _u64),
        ("seq", _u64),
        ("joints", _u32),
        ("mode", _u32),
        ("q", _JointsMax),
        ("qdot", _JointsMax),
        ("tau", _JointsMax),
        ("last_command_seq", _u64),
        ("lease_session", _u64),
    ]

    @staticmethod
    def type_name() -> str:
        return "vcc.JointState.v3"


class JointCommand(ctypes.Structure):
    """Joint command (104 bytes; v2 added ``session``: the controller instance's random non-zero
    session id. A robot driver applies only the commands of the session and publisher holding
    its lease, see ipc_bridge/src/lease.rs; v3 carries up to MAX_JOINTS joints, ``joints`` of
    them active (in place of v2's reserved word), the entries beyond 0)."""

    _fields_ = [
        ("t_ns", _u64),
        ("seq", _u64),
        ("session", _u64),
        ("cycle", _u64),
        ("state_seq", _u64),
        ("mode", _u32),
        ("joints", _u32),
        ("values", _JointsMax),
    ]

    @staticmethod
    def type_name() -> str:
        return "vcc.JointCommand.v3"


class ControllerStatus(ctypes.Structure):
    """Controller status (808 bytes; v2 added everything from ``controller`` on: the last
    transition and why it waits or holds (CAUSE_NAMES codes), the visual error (px, rad), the
    conditioning, the reference, the last command, the adaptive estimate's summary, rejections
    by cause (REJECT_NAMES order) and timing percentiles). Values that do not exist are NaN."""

    _fields_ = [
        ("t_ns", _u64),
        ("seq", _u64),
        ("state", _u32),
        ("faults", _u32),
        ("cycles", _u64),
        ("overruns", _u64),
        ("consecutive_overruns", _u32),
        ("max_consecutive_overruns", _u32),
        ("features_accepted", _u64),
        ("features_rejected", _u64),
        ("joint_states_accepted", _u64),
        ("joint_states_rejected", _u64),
        ("commands_sent", _u64),
        ("commands_failed", _u64),
        ("period_ns", _u64),
        ("compute_last_ns", _u64),
        ("compute_max_ns", _u64),
        ("lateness_last_ns", _u64),
        ("lateness_max_ns", _u64),
        ("feature_age_last_ns", _u64),
        ("feature_age_max_ns", _u64),
        ("last_features_seq", _u64),
        ("last_joint_state_seq", _u64),
        # ---- v2 ----
        ("controller", _u32),
        ("command_mode", _u32),
        ("last_cause", _u32),
        ("last_from", _u32),
        ("last_to", _u32),
        ("wait_cause", _u32),
        ("transitions", _u64),
        ("last_transition_cycle", _u64),
        ("target_seq", _u64),
        ("command_seq", _u64),
        ("e", _Joints),
        ("e_lin_px", _f64),
        ("e_ang_rad", _f64),
        ("cond_jx", _f64),
        ("cond_j", _f64),
        ("conditioning", _f64),
        ("reference_xs", _Vec3),
        ("reference_rotvec", _Vec3),
        ("command", _Joints),
        ("theta_count", _u32),
        ("reserved", _u32),
        ("theta_dev_norm", _f64),
        ("theta_rel_dev", _f64),
        ("theta_max_abs_dev", _f64),
        ("theta_masses", _Joints),
        ("feature_rejects", _Rejects),
        ("joint_state_rejects", _Rejects),
        ("target_rejects", _Rejects),
        ("targets_accepted", _u64),
        ("compute_p50_ns", _u64),
        ("compute_p99_ns", _u64),
        ("compute_p999_ns", _u64),
        ("lateness_p50_ns", _u64),
        ("lateness_p99_ns", _u64),
        ("lateness_p999_ns", _u64),
        ("joint_state_age_ns", _u64),
        ("cycles_since_features", _u64),
        ("cycles_since_joint_state", _u64),
    ]

    @staticmethod
    def type_name() -> str:
        return "vcc.ControllerStatus.v2"


class Target(ctypes.Structure):
    """Servo target (384 bytes): desired pixels (kind TARGET_FEATURES) or a 3-D goal pose
    (kind TARGET_POSE, in frame ``frame``)."""

    _fields_ = [
        ("t_ns", _u64),
        ("seq", _u64),
        ("kind", _u32),
        ("frame", _u32),
        ("n_points", _u32),
        ("valid_mask", _u32),
        ("left", _Points),
        ("right", _Points),
        ("position", _Vec3),
        ("rotation", _Mat3),
    ]

    @staticmethod
    def type_name() -> str:
        return "vcc.Target.v1"


class MarkerPose(ctypes.Structure):
    """True marker pose in frame 0, simulation only (112 bytes)."""

    _fields_ = [
        ("t_ns", _u64),
        ("seq", _u64),
        ("position", _Vec3),
        ("rotation", _Mat3),
    ]

    @staticmethod
    def type_name() -> str:
        return "vcc.MarkerPose.v1"


class StereoImages(ctypes.Structure):
    """Both images of one stereo frame (5 529 656 bytes). Row-major, ``stride`` = width *
    channels bytes per row, the first stride * height bytes of ``left``/``right`` in use; pixel
    (col, row) centred on (u, v) = (col, row) px as in OpenCV. Read it without copying with
    ``image_views`` (numpy arrays over the sample's shared memory)."""

    _fields_ = [
        ("t_capture_ns", _u64),
        ("t_publish_ns", _u64),
        ("seq", _u64),
        ("frame_id", _u64),
        ("exposure_ns", _u64),
        ("width", _u32),
        ("height", _u32),
        ("pixel_format", _u32),
        ("stride", _u32),
        ("left", ctypes.c_uint8 * IMAGE_CAPACITY),
        ("right", ctypes.c_uint8 * IMAGE_CAPACITY),
    ]

    @staticmethod
    def type_name() -> str:
        return "vcc.StereoImages.v1"


class TrueCorners(ctypes.Structure):
    """True corner pixels of the rendered markers, simulation only (296 bytes): slots 0..3 =
    c1..c4 of the flange marker (ArUco id 0), 4..7 = c1..c4 of the target marker (id 1)."""

    _fields_ = [
        ("t_capture_ns", _u64),
        ("t_publish_ns", _u64),
        ("seq", _u64),
        ("frame_id", _u64),
        ("n_points", _u32),
        ("valid_mask", _u32),
        ("left", _Points),
        ("right", _Points),
    ]

    @staticmethod
    def type_name() -> str:
        return "vcc.TrueCorners.v1"


def image_views(payload_ptr):
    """(header dict, left, right): numpy arrays of shape (height, width) (mono8) or (height,
    width, 3) (bgr8) over the pixel bytes of a StereoImages sample **in shared memory** (no
    copy; valid only until the sample is deleted). ``payload_ptr`` is ``sample.payload()``.
    Raises ValueError for an unknown format or a size beyond the capacity."""
    import numpy as np

    m = payload_ptr.contents
    channels = {PIXEL_MONO8: 1, PIXEL_BGR8: 3}.get(m.pixel_format)
    if channels is None:
        raise ValueError(f"unknown pixel_format {m.pixel_format}")
    w, h = m.width, m.height
    if not (0 < w <= IMAGE_MAX_WIDTH and 0 < h <= IMAGE_MAX_HEIGHT) or m.stride != w * channels:
        raise ValueError(f"bad image size {w}x{h} stride {m.stride}")
    shape = (h, w) if channels == 1 else (h, w, channels)
    n = w * h * channels
    base = ctypes.addressof(m)
    views = []
    for field in ("left", "right"):
        buf = (ctypes.c_uint8 * n).from_address(base + getattr(StereoImages, field).offset)
        views.append(np.ctypeslib.as_array(buf).reshape(shape))
    header = {k: getattr(m, k) for k, _ in StereoImages._fields_[:9]}
    return header, views[0], views[1]


# key -> (service suffix below the domain, payload class)
SERVICES = {
    "stereo_features": ("camera/stereo_features", StereoFeatures),
    "joint_state": ("robot/joint_state", JointState),
    "joint_command": ("robot/joint_command", JointCommand),
    "controller_status": ("controller/status", ControllerStatus),
    "target": ("controller/target", Target),
    "marker_pose": ("sim/marker_pose", MarkerPose),
    "stereo_images": ("camera/stereo_images", StereoImages),
    "true_corners": ("sim/true_corners", TrueCorners),
}

_BASE_QOS = {
    "overflow": 1,
    "history": 1,
    "buffer": 16,
    "borrowed": 2,
    "publishers": 1,
    "subscribers": 8,
    "nodes": 16,
    "loaned": 2,
}

# One QoS per service, identical to vcc_ipc::qos::Qos::of: open_or_create with exactly these.
QOS = {
    "stereo_features": dict(_BASE_QOS),
    "joint_state": dict(_BASE_QOS),
    "joint_command": dict(_BASE_QOS, history=0, buffer=4, publishers=4),
    "controller_status": dict(_BASE_QOS, buffer=8),
    "target": dict(_BASE_QOS, buffer=4),
    "marker_pose": dict(_BASE_QOS),
    "stereo_images": dict(_BASE_QOS, history=0, buffer=2, borrowed=1, subscribers=4),
    "true_corners": dict(_BASE_QOS),
}

DEFAULT_DOMAIN = "vcc"


def monotonic_ns() -> int:
    """CLOCK_MONOTONIC in ns: the time base of every message."""
    return time.monotonic_ns()


def service_name(domain: str, key: str) -> str:
    """The full service name ``<domain>/<suffix>``."""
    return f"{domain}/{SERVICES[key][0]}"


def file_prefix(domain: str):
    """iceoryx2 global.prefix of a domain: None (iceoryx2's own) for the default domain,
    ``vcc_<domain>_`` otherwise."""
    return None if domain == DEFAULT_DOMAIN else f"vcc_{domain}_"


def describe() -> list:
    """The contract in the line format of vcc_ipc::msgs::layout."""
    out = []
    for key in SERVICES:
        cls = SERVICES[key][1]
        out.append(
            f"struct {cls.__name__} {cls.type_name()} "
            f"{ctypes.sizeof(cls)} {ctypes.alignment(cls)}"
        )
        for name, _ in cls._fields_:
            f = getattr(cls, name)
            out.append(f"field {cls.__name__}.{name} {f.offset} {f.size}")
    for c in _CONSTANTS:
        out.append(f"const {c} {globals()[c]}")
    for key, (suffix, cls) in SERVICES.items():
        out.append(f"service {key} {suffix} {cls.type_name()}")
        q = QOS[key]
        out.append(
            f"qos {key} overflow={q['overflow']} history={q['history']} buffer={q['buffer']} "
            f"borrowed={q['borrowed']} publishers={q['publishers']} "
            f"subscribers={q['subscribers']} nodes={q['nodes']} loaned={q['loaned']}"
        )
    return out


# ---- iceoryx2 helpers (import iceoryx2 on use) ----


def load_iceoryx2():
    """Imports the iceoryx2 package (the pinned 0.9.3 wheel) with its log level at Warn; exits
    with a message naming the fix if it is not installed."""
    try:
        import iceoryx2 as iox2
    except ModuleNotFoundError:
        here = __file__.rsplit("/", 1)[0] if "/" in __file__ else "."
        sys.exit(
            f"the iceoryx2 Python package (iceoryx2=={ICEORYX2_VERSION}) is not installed for "
            f"{sys.executable}: create the venv with `bash {here}/setup_venv.sh` and run this "
            "script with the python it prints on its last line, e.g. "
            f"`$(bash {here}/setup_venv.sh) {here}/listener.py --service controller_status`"
        )

    iox2.set_log_level(iox2.LogLevel.Warn)
    return iox2


def stop_on_signals() -> dict:
    """A flag ``{"now": False}`` that SIGINT and SIGTERM set to True (the caller's loop checks
    it and then releases its ports and node)."""
    import signal

    stop = {"now": False}

    def on_signal(signum, frame):
        stop["now"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    return stop


def iceoryx2_config(iox2, domain: str):
    """The iceoryx2 config of a domain (the global one with the domain's file prefix)."""
    config = iox2.config.default()
    prefix = file_prefix(domain)
    if prefix is not None:
        config.global_cfg.prefix = iox2.FileName.new(prefix)
    return config


SHM_DIR = "/dev/shm"
ICEORYX2_ROOT = "/tmp/iceoryx2"
FILE_GRACE_S = 0.7


class UnusableFile(RuntimeError):
    """A file of the domain that iceoryx2 would wait on (forever, for an empty segment) or that
    belongs to another user; the message names the file (vcc_ipc::IpcError::UnusableFile)."""


class QosMismatch(RuntimeError):
    """An opened service whose static configuration differs from QOS; the message names the
    service and the setting (vcc_ipc::IpcError::QosMismatch)."""


def _file_problem(path: str, place: str):
    """(what is wrong, whether a peer creating the file now could leave it so) or None."""
    import os
    import stat

    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    if stat.S_ISLNK(st.st_mode) or stat.S_ISBLK(st.st_mode) or stat.S_ISCHR(st.st_mode):
        return ("it is a link or a device, not a regular file", False)
    if st.st_uid != os.geteuid():
        return (
            f"it belongs to uid {st.st_uid}, not to this user (uid {os.geteuid()}): that user "
            "could read and change this process's shared memory",
            False,
        )
    if not stat.S_ISREG(st.st_mode):
        return None  # sockets (event services)
    mode = st.st_mode & 0o777
    half = f"mode {mode:04o} is not the final one (a half-created file iceoryx2 would wait on)"
    if place in ("shm", "service") and st.st_size == 0:
        return ("it is empty (iceoryx2 would wait for it forever)", True)
    if place == "shm" and mode & 0o600 != 0o600:
        return (half, True)
    if place == "service" and (mode & 0o400 == 0 or mode & 0o200):
        return (half, True)
    return None


def _domain_files(prefix: str):
    import os

    out = []
    try:
        names = [f for f in os.listdir(SHM_DIR) if f.startswith(prefix)]
        out += [(os.path.join(SHM_DIR, f), "shm") for f in names]
    except OSError:
        pass
    for top, dirs, files in os.walk(ICEORYX2_ROOT):
        if top.count(os.sep) - ICEORYX2_ROOT.count(os.sep) > 2:
            continue
        place = "service" if os.path.basename(top) == "services" else "other"
        for f in files:
            if f.startswith(prefix):
                p = "service" if place == "service" and f.endswith(".service") else "other"
                out.append((os.path.join(top, f), p))
    return out


def check_domain_files(domain: str, grace_s: float = FILE_GRACE_S):
    """Raises UnusableFile naming the first file of the domain's iceoryx2 prefix (in /dev/shm
    and below /tmp/iceoryx2) that is empty where iceoryx2's files never are, not in its final
    mode, a symbolic link or device, or owned by another user. Transitional states (a peer creating the
    file now) get ``grace_s`` to settle; a foreign owner is reported at once. Same rules as
    vcc_ipc::files (ipc_bridge/src/files.rs): iceoryx2 0.9.3 waits forever on an empty
    shared-memory segment, e.g. an empty file under the management segment's name."""
    prefix = file_prefix(domain) or "iox2_"
    t0 = time.monotonic()
    while True:
        found = []
        for path, place in _domain_files(prefix):
            problem = _file_problem(path, place)
            if problem is not None:
                found.append((path, problem[0], problem[1]))
        if not found:
            return
        lasting = [f for f in found if not f[2]]
        if lasting or time.monotonic() - t0 >= grace_s:
            path, why, _ = (lasting or found)[0]
            raise UnusableFile(
                f"unusable iceoryx2 file {path}: {why}; remove it if no process of this domain "
                "runs (or use another domain)"
            )
        time.sleep(0.01)


def create_node(iox2, domain: str, name: str):
    """A node in ``domain`` after checking the domain's files (check_domain_files: a broken or
    foreign file raises UnusableFile naming it instead of hanging) and removing the stale
    resources of dead nodes; SIGINT/SIGTERM are left to Python (KeyboardInterrupt / the
    caller's handler)."""
    check_domain_files(domain)
    config = iceoryx2_config(iox2, domain)
    iox2.Node.try_cleanup_dead_nodes(iox2.ServiceType.Ipc, config)
    return (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new(name))
        .config(config)
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )


_SETTINGS = [
    ("max_publishers", "publishers"),
    ("max_subscribers", "subscribers"),
    ("max_nodes", "nodes"),
    ("history_size", "history"),
    ("subscriber_max_buffer_size", "buffer"),
    ("subscriber_max_borrowed_samples", "borrowed"),
    ("has_safe_overflow", "overflow"),
]


def verify_service(service, key: str):
    """Raises QosMismatch if the opened service's static configuration differs from QOS[key]
    in any service setting (iceoryx2 takes an opener's values as minimums, so a service created
    first by another process with, say, max_publishers = 4 would be accepted). The payload type
    is checked when the iceoryx2 Python API shows it (0.9.3 prints it in the TypeDetail's repr
    only; iceoryx2 itself refuses another type name or size on open)."""
    import re

    suffix, cls = SERVICES[key]
    sc = service.static_config
    for attr, qkey in _SETTINGS:
        found = int(getattr(sc, attr))
        if found != QOS[key][qkey]:
            field = "safe_overflow" if attr == "has_safe_overflow" else attr
            raise QosMismatch(
                f"service {suffix} has {field} = {found}, the QoS definition says "
                f"{QOS[key][qkey]}: it was created by another process with other settings "
                "(stop that process; the service goes when its last user does)"
            )
    m = re.search(
        r'data: "([^"]*)" \}, size: (\d+), alignment: (\d+)',
        repr(sc.message_type_details.payload),
    )
    if m:
        name, size, align = m.group(1), int(m.group(2)), int(m.group(3))
        want = (cls.type_name(), ctypes.sizeof(cls), ctypes.alignment(cls))
        for field, f, w in zip(("payload_type_name", "payload_size", "payload_alignment"),
                               (name, size, align), want):
            if f != w:
                raise QosMismatch(f"service {suffix} has {field} = {f}, expected {w}")


def open_service(iox2, node, domain: str, key: str):
    """Opens (or creates) a service with the shared QoS and verifies it (verify_service)."""
    check_domain_files(domain)
    suffix, cls = SERVICES[key]
    q = QOS[key]
    service = (
        node.service_builder(iox2.ServiceName.new(f"{domain}/{suffix}"))
        .publish_subscribe(cls)
        .enable_safe_overflow(bool(q["overflow"]))
        .history_size(q["history"])
        .subscriber_max_buffer_size(q["buffer"])
        .subscriber_max_borrowed_samples(q["borrowed"])
        .max_publishers(q["publishers"])
        .max_subscribers(q["subscribers"])
        .max_nodes(q["nodes"])
        .open_or_create()
    )
    verify_service(service, key)
    return service


def create_subscriber(service):
    """A subscriber (the service's buffer size)."""
    return service.subscriber_builder().create()


def create_publisher(iox2, service, key: str):
    """A publisher with the shared QoS (never blocks)."""
    return (
        service.publisher_builder()
        .max_loaned_samples(QOS[key]["loaned"])
        .backpressure_strategy(iox2.BackpressureStrategy.DiscardData)
        .create()
    )


if __name__ == "__main__":
    if sys.argv[1:] == ["--layout"]:
        print("\n".join(describe()))
    else:
        print("usage: vcc_msgs.py --layout", file=sys.stderr)
        sys.exit(2)
