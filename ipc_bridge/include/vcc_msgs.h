/*
 * vcc_msgs.h: the vcc-servo iceoryx2 wire contract for C and C++ producers and consumers.
 *
 * Hand-written mirror of the Rust crate vcc-ipc (ipc_bridge/src/msgs, qos.rs, services.rs);
 * ipc_bridge/tests/layout.rs compiles tests/c/layout.c against this header (as C11 and C++17)
 * and compares every size, alignment, field offset, constant, service name and QoS value with
 * the Rust definitions and the Python ctypes classes. Change all three together.
 *
 * Rules: iceoryx2 0.9.3 (Rust, C++ and Python must use the same version: 0.9 and 0.10 do not
 * interoperate). Every struct is plain data with explicit padding (`reserved` fields, write 0),
 * alignment 8, no implicit padding. Times are CLOCK_MONOTONIC in ns
 * (clock_gettime(CLOCK_MONOTONIC, ..)); `seq` increases by one per published sample. Pixels are
 * px of the as-imaged (distorted) picture, joint angles rad, speeds rad/s, torques N m,
 * positions m, rotations row-major 3x3.
 *
 * Service names are "<domain>/<suffix>" with the default domain "vcc", e.g.
 * "vcc/camera/stereo_features". A non-default domain also sets iceoryx2's global.prefix to
 * "vcc_<domain>_"; the default domain keeps iceoryx2's own prefix.
 *
 * In C++ (iceoryx2-cxx) each struct carries `IOX2_TYPE_NAME`, the versioned iceoryx2 type name
 * the Rust side expects; a static member does not change the layout.
 */
#ifndef VCC_MSGS_H
#define VCC_MSGS_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
#define VCC_STATIC_ASSERT(cond, msg) static_assert(cond, msg)
#define VCC_TYPE_NAME_MEMBER(name) static constexpr const char *IOX2_TYPE_NAME = name;
#else
#define VCC_STATIC_ASSERT(cond, msg) _Static_assert(cond, msg)
#define VCC_TYPE_NAME_MEMBER(name)
#endif

/* ---- capacities and enumeration values ---- */
#define VCC_MAX_POINTS 8
#define VCC_JOINTS 6     /* the 6-joint arms; ControllerStatus joint arrays */
#define VCC_MAX_JOINTS 7 /* capacity of JointState / JointCommand (field `joints` = active count) */

/* JointCommand.mode / JointState.mode */
#define VCC_MODE_HOLD 0u
#define VCC_MODE_TORQUE 1u
#define VCC_MODE_VELOCITY 2u

/* ControllerStatus.state */
#define VCC_STATE_STARTING 0u
#define VCC_STATE_WAITING 1u
#define VCC_STATE_RUNNING 2u
#define VCC_STATE_HOLDING 3u
#define VCC_STATE_FAULT 4u
#define VCC_STATE_STOPPED 5u

/* Target.kind and Target.frame */
#define VCC_TARGET_FEATURES 1u
#define VCC_TARGET_POSE 2u
#define VCC_FRAME_RIG 0u
#define VCC_FRAME_TASK 1u

/* ControllerStatus.faults bits */
#define VCC_FAULT_FEATURES_STALE (1u << 0)
#define VCC_FAULT_JOINT_STATE_STALE (1u << 1)
#define VCC_FAULT_FEATURES_INVALID (1u << 2)
#define VCC_FAULT_JOINT_STATE_INVALID (1u << 3)
#define VCC_FAULT_OVERRUN_LIMIT (1u << 4)
#define VCC_FAULT_SINGULAR (1u << 5)
#define VCC_FAULT_LIMIT (1u << 6)
#define VCC_FAULT_IPC (1u << 7)
#define VCC_FAULT_RT_SETUP (1u << 8)
#define VCC_FAULT_TARGET_INVALID (1u << 9)

/* StereoImages capacity and pixel formats */
#define VCC_IMAGE_MAX_WIDTH 1280
#define VCC_IMAGE_MAX_HEIGHT 720
#define VCC_IMAGE_CAPACITY (1280 * 720 * 3) /* bytes per image array */
#define VCC_PIXEL_MONO8 1u
#define VCC_PIXEL_BGR8 2u

/* ControllerStatus.last_cause / wait_cause: transition causes, stable codes */
#define VCC_CAUSE_NONE 0u
#define VCC_CAUSE_INPUTS_READY 1u
#define VCC_CAUSE_RECOVERED 2u
#define VCC_CAUSE_FEATURES_STALE 3u
#define VCC_CAUSE_FEATURES_INVALID 4u
#define VCC_CAUSE_STEREO_MISMATCH 5u
#define VCC_CAUSE_JOINT_STATE_STALE 6u
#define VCC_CAUSE_JOINT_STATE_INVALID 7u
#define VCC_CAUSE_NEAR_SINGULAR 8u
#define VCC_CAUSE_OVERRUN_LIMIT 9u
#define VCC_CAUSE_LIMIT_VIOLATED 10u
#define VCC_CAUSE_POSITION_LIMIT 11u
#define VCC_CAUSE_JOINT_JUMP 12u
#define VCC_CAUSE_OVER_ACCELERATION 13u
#define VCC_CAUSE_OVER_TORQUE 14u
#define VCC_CAUSE_NON_FINITE_OUTPUT 15u
#define VCC_CAUSE_FAULT_RESET 16u

/* ControllerStatus.controller */
#define VCC_CONTROLLER_KINEMATIC 0u
#define VCC_CONTROLLER_CLASSICAL 1u
#define VCC_CONTROLLER_SMC 2u
#define VCC_CONTROLLER_SMC_VELOCITY 3u

/* ControllerStatus.*_rejects: index of each rejection cause */
#define VCC_REJECT_CAUSES 10
#define VCC_REJECT_NON_FINITE 0u
#define VCC_REJECT_OUT_OF_RANGE 1u
#define VCC_REJECT_STALE 2u
#define VCC_REJECT_TIMESTAMP 3u
#define VCC_REJECT_SEQUENCE 4u
#define VCC_REJECT_DUPLICATE 5u
#define VCC_REJECT_STEREO_MISMATCH 6u
#define VCC_REJECT_MALFORMED 7u
#define VCC_REJECT_UNUSABLE 8u
#define VCC_REJECT_OTHER 9u

/* ---- iceoryx2 type names ---- */
#define VCC_STEREO_FEATURES_TYPE_NAME "vcc.StereoFeatures.v1"
#define VCC_JOINT_STATE_TYPE_NAME "vcc.JointState.v3"
#define VCC_JOINT_COMMAND_TYPE_NAME "vcc.JointCommand.v3"
#define VCC_CONTROLLER_STATUS_TYPE_NAME "vcc.ControllerStatus.v2"
#define VCC_TARGET_TYPE_NAME "vcc.Target.v1"
#define VCC_MARKER_POSE_TYPE_NAME "vcc.MarkerPose.v1"
#define VCC_STEREO_IMAGES_TYPE_NAME "vcc.StereoImages.v1"
#define VCC_TRUE_CORNERS_TYPE_NAME "vcc.TrueCorners.v1"

/* ---- service names (below the domain) ---- */
#define VCC_DEFAULT_DOMAIN "vcc"
#define VCC_SERVICE_STEREO_FEATURES "camera/stereo_features"
#define VCC_SERVICE_JOINT_STATE "robot/joint_state"
#define VCC_SERVICE_JOINT_COMMAND "robot/joint_command"
#define VCC_SERVICE_CONTROLLER_STATUS "controller/status"
#define VCC_SERVICE_TARGET "controller/target"
#define VCC_SERVICE_MARKER_POSE "sim/marker_pose"
#define VCC_SERVICE_STEREO_IMAGES "camera/stereo_images"
#define VCC_SERVICE_TRUE_CORNERS "sim/true_corners"

/*
 * ---- QoS: open_or_create every service with exactly these values ----
 * (the creator defines the service; safe overflow must match exactly; publishers use
 * DiscardData backpressure and max_loaned_samples = LOANED). After opening, check the
 * service's static configuration (iox2_port_factory_pub_sub_static_config in the C API): every
 * value must be equal, not just at least these (iceoryx2 takes an opener's values as minimums;
 * the Rust and Python sides refuse a service created with other values).
 */
#define VCC_QOS_BASE_SAFE_OVERFLOW 1
#define VCC_QOS_BASE_HISTORY 1
#define VCC_QOS_BASE_BUFFER 16
#define VCC_QOS_BASE_BORROWED 2
#define VCC_QOS_BASE_PUBLISHERS 1
#define VCC_QOS_BASE_SUBSCRIBERS 8
#define VCC_QOS_BASE_NODES 16
#define VCC_QOS_BASE_LOANED 2

#define VCC_QOS_STEREO_FEATURES_SAFE_OVERFLOW VCC_QOS_BASE_SAFE_OVERFLOW
#define VCC_QOS_STEREO_FEATURES_HISTORY VCC_QOS_BASE_HISTORY
#define VCC_QOS_STEREO_FEATURES_BUFFER VCC_QOS_BASE_BUFFER
#define VCC_QOS_STEREO_FEATURES_PUBLISHERS VCC_QOS_BASE_PUBLISHERS

#define VCC_QOS_JOINT_STATE_SAFE_OVERFLOW VCC_QOS_BASE_SAFE_OVERFLOW
#define VCC_QOS_JOINT_STATE_HISTORY VCC_QOS_BASE_HISTORY
#define VCC_QOS_JOINT_STATE_BUFFER VCC_QOS_BASE_BUFFER
#define VCC_QOS_JOINT_STATE_PUBLISHERS VCC_QOS_BASE_PUBLISHERS

#define VCC_QOS_JOINT_COMMAND_SAFE_OVERFLOW VCC_QOS_BASE_SAFE_OVERFLOW
#define VCC_QOS_JOINT_COMMAND_HISTORY 0
#define VCC_QOS_JOINT_COMMAND_BUFFER 4
/* Several publishers: a restarted controller can connect while another process holds a slot;
 * the command lease (session ids) decides whose commands the robot applies. */
#define VCC_QOS_JOINT_COMMAND_PUBLISHERS 4

#define VCC_QOS_CONTROLLER_STATUS_SAFE_OVERFLOW VCC_QOS_BASE_SAFE_OVERFLOW
#define VCC_QOS_CONTROLLER_STATUS_HISTORY VCC_QOS_BASE_HISTORY
#define VCC_QOS_CONTROLLER_STATUS_BUFFER 8
#define VCC_QOS_CONTROLLER_STATUS_PUBLISHERS VCC_QOS_BASE_PUBLISHERS

#define VCC_QOS_TARGET_SAFE_OVERFLOW VCC_QOS_BASE_SAFE_OVERFLOW
#define VCC_QOS_TARGET_HISTORY VCC_QOS_BASE_HISTORY
#define VCC_QOS_TARGET_BUFFER 4
#define VCC_QOS_TARGET_PUBLISHERS VCC_QOS_BASE_PUBLISHERS

#define VCC_QOS_MARKER_POSE_SAFE_OVERFLOW VCC_QOS_BASE_SAFE_OVERFLOW
#define VCC_QOS_MARKER_POSE_HISTORY VCC_QOS_BASE_HISTORY
#define VCC_QOS_MARKER_POSE_BUFFER VCC_QOS_BASE_BUFFER
#define VCC_QOS_MARKER_POSE_PUBLISHERS VCC_QOS_BASE_PUBLISHERS

/* 5.5 MB samples: few buffered and borrowed, few subscribers, no history. */
#define VCC_QOS_STEREO_IMAGES_SAFE_OVERFLOW VCC_QOS_BASE_SAFE_OVERFLOW
#define VCC_QOS_STEREO_IMAGES_HISTORY 0
#define VCC_QOS_STEREO_IMAGES_BUFFER 2
#define VCC_QOS_STEREO_IMAGES_BORROWED 1
#define VCC_QOS_STEREO_IMAGES_PUBLISHERS VCC_QOS_BASE_PUBLISHERS
#define VCC_QOS_STEREO_IMAGES_SUBSCRIBERS 4

#define VCC_QOS_TRUE_CORNERS_SAFE_OVERFLOW VCC_QOS_BASE_SAFE_OVERFLOW
#define VCC_QOS_TRUE_CORNERS_HISTORY VCC_QOS_BASE_HISTORY
#define VCC_QOS_TRUE_CORNERS_BUFFER VCC_QOS_BASE_BUFFER
#define VCC_QOS_TRUE_CORNERS_PUBLISHERS VCC_QOS_BASE_PUBLISHERS

/* ---- messages ---- */

/* Stereo features of one frame (296 bytes). Point i = (left[i], right[i]), valid if
 * i < n_points and bit i of valid_mask is set. */
typedef struct vcc_StereoFeatures {
    VCC_TYPE_NAME_MEMBER(VCC_STEREO_FEATURES_TYPE_NAME)
    uint64_t t_capture_ns; /* capture time, ns CLOCK_MONOTONIC */
    uint64_t t_publish_ns; /* publish time, ns CLOCK_MONOTONIC (>= t_capture_ns) */
    uint64_t seq;          /* +1 per published sample */
    uint64_t frame_id;     /* +1 per captured camera frame */
    uint32_t n_points;     /* <= VCC_MAX_POINTS */
    uint32_t valid_mask;   /* bit i = point i valid; no bits >= n_points */
    double left[VCC_MAX_POINTS][2];  /* left (u, v), px */
    double right[VCC_MAX_POINTS][2]; /* right (u, v), px */
} vcc_StereoFeatures;

/* Measured joint state (208 bytes; v2 added lease_session; v3: up to VCC_MAX_JOINTS joints,
 * `joints` of them active, entries beyond it 0). */
typedef struct vcc_JointState {
    VCC_TYPE_NAME_MEMBER(VCC_JOINT_STATE_TYPE_NAME)
    uint64_t t_ns;
    uint64_t seq;
    uint32_t joints;             /* active joint count, 1..VCC_MAX_JOINTS */
    uint32_t mode;               /* VCC_MODE_* the driver is in */
    double q[VCC_MAX_JOINTS];    /* rad */
    double qdot[VCC_MAX_JOINTS]; /* rad/s */
    double tau[VCC_MAX_JOINTS];  /* N m */
    uint64_t last_command_seq; /* seq of the last JointCommand applied, 0 = none */
    uint64_t lease_session;    /* session of the controller holding the command lease, 0 = none */
} vcc_JointState;

/* Joint command (104 bytes; v2 added session; v3: up to VCC_MAX_JOINTS joints, `joints` of
 * them active (was v2's reserved word), entries beyond it 0). A robot driver applies only the commands of the
 * controller holding its lease: the first session (and publisher) it sees while free, until
 * that one is silent for 200 ms or its publisher is gone; it echoes the holder in
 * JointState.lease_session. See ipc_bridge/src/lease.rs. */
typedef struct vcc_JointCommand {
    VCC_TYPE_NAME_MEMBER(VCC_JOINT_COMMAND_TYPE_NAME)
    uint64_t t_ns;
    uint64_t seq;
    uint64_t session;   /* the controller instance's random non-zero session id */
    uint64_t cycle;     /* controller cycle this command answers */
    uint64_t state_seq; /* seq of the JointState that cycle used, 0 = none */
    uint32_t mode;      /* VCC_MODE_* */
    uint32_t joints;    /* active joint count, 1..VCC_MAX_JOINTS */
    double values[VCC_MAX_JOINTS]; /* N m (torque) or rad/s (velocity); ignored for hold */
} vcc_JointCommand;

/* Controller status (808 bytes; v2 added everything from `controller` on: what the loop is
 * doing). Values that do not exist (no frame yet, no adaptive estimate) are NaN. */
typedef struct vcc_ControllerStatus {
    VCC_TYPE_NAME_MEMBER(VCC_CONTROLLER_STATUS_TYPE_NAME)
    uint64_t t_ns;
    uint64_t seq;
    uint32_t state;  /* VCC_STATE_* */
    uint32_t faults; /* VCC_FAULT_* bits, latched */
    uint64_t cycles;
    uint64_t overruns;
    uint32_t consecutive_overruns;
    uint32_t max_consecutive_overruns;
    uint64_t features_accepted;
    uint64_t features_rejected;
    uint64_t joint_states_accepted;
    uint64_t joint_states_rejected;
    uint64_t commands_sent;
    uint64_t commands_failed;
    uint64_t period_ns;
    uint64_t compute_last_ns;
    uint64_t compute_max_ns;
    uint64_t lateness_last_ns;
    uint64_t lateness_max_ns;
    uint64_t feature_age_last_ns;
    uint64_t feature_age_max_ns;
    uint64_t last_features_seq;
    uint64_t last_joint_state_seq;
    /* ---- v2 ---- */
    uint32_t controller; /* VCC_CONTROLLER_* */
    uint32_t command_mode; /* VCC_MODE_* of the last command */
    uint32_t last_cause; /* VCC_CAUSE_* of the last transition (0 = none yet) */
    uint32_t last_from; /* VCC_STATE_* before the last transition */
    uint32_t last_to; /* VCC_STATE_* after it */
    uint32_t wait_cause; /* VCC_CAUSE_* why waiting / holding / faulted, 0 while running */
    uint64_t transitions;
    uint64_t last_transition_cycle;
    uint64_t target_seq; /* seq of the Target in force, 0 = configuration goal */
    uint64_t command_seq;
    double e[6]; /* visual error: px (x, y, z of the VCC image), then rad (rotation vector) */
    double e_lin_px; /* |e_lin|, px */
    double e_ang_rad; /* |e_w|, rad */
    double cond_jx; /* cond(J_X(p_o)), NaN if not evaluated */
    double cond_j; /* cond(J(q)), robot Jacobian */
    double conditioning; /* max of both as the safety machine sees it */
    double reference_xs[3]; /* X_sd, px */
    double reference_rotvec[3]; /* R_sd as a rotation vector, rad */
    double command[6]; /* N m (torque) or rad/s (velocity), 0 for hold */
    uint32_t theta_count; /* parameters of the adaptive estimate, 0 = none */
    uint32_t reserved; /* write 0 */
    double theta_dev_norm; /* |Theta_hat - Theta_hat(0)| */
    double theta_rel_dev; /* the same / |Theta_hat(0)| */
    double theta_max_abs_dev; /* max_i |Theta_hat_i - Theta_hat_i(0)| */
    double theta_masses[6]; /* estimated link masses, kg */
    uint64_t feature_rejects[VCC_REJECT_CAUSES]; /* by cause, VCC_REJECT_* index */
    uint64_t joint_state_rejects[VCC_REJECT_CAUSES];
    uint64_t target_rejects[VCC_REJECT_CAUSES];
    uint64_t targets_accepted;
    uint64_t compute_p50_ns;
    uint64_t compute_p99_ns;
    uint64_t compute_p999_ns;
    uint64_t lateness_p50_ns;
    uint64_t lateness_p99_ns;
    uint64_t lateness_p999_ns;
    uint64_t joint_state_age_ns; /* UINT64_MAX = none yet */
    uint64_t cycles_since_features; /* UINT64_MAX = none yet */
    uint64_t cycles_since_joint_state; /* UINT64_MAX = none yet */
} vcc_ControllerStatus;

/* Servo target (384 bytes): desired pixels (kind = VCC_TARGET_FEATURES) or a 3-D goal pose
 * (kind = VCC_TARGET_POSE, in frame `frame`). */
typedef struct vcc_Target {
    VCC_TYPE_NAME_MEMBER(VCC_TARGET_TYPE_NAME)
    uint64_t t_ns;
    uint64_t seq;
    uint32_t kind;       /* VCC_TARGET_* */
    uint32_t frame;      /* VCC_FRAME_* (pose targets), else 0 */
    uint32_t n_points;   /* features targets: <= VCC_MAX_POINTS */
    uint32_t valid_mask; /* features targets */
    double left[VCC_MAX_POINTS][2];
    double right[VCC_MAX_POINTS][2];
    double position[3];    /* m */
    double rotation[3][3]; /* row-major */
} vcc_Target;

/* True marker pose in frame 0, simulation only (112 bytes). */
typedef struct vcc_MarkerPose {
    VCC_TYPE_NAME_MEMBER(VCC_MARKER_POSE_TYPE_NAME)
    uint64_t t_ns;
    uint64_t seq;
    double position[3];    /* m */
    double rotation[3][3]; /* R_0o, row-major */
} vcc_MarkerPose;

/* Both images of one stereo frame (5 529 656 bytes; write it in place in a loaned sample,
 * never on the stack). Row-major, `stride` = width * channels bytes per row, the first
 * stride * height bytes of each array in use; pixel (col, row) is centred on (u, v) = (col, row)
 * px as in OpenCV. */
typedef struct vcc_StereoImages {
    VCC_TYPE_NAME_MEMBER(VCC_STEREO_IMAGES_TYPE_NAME)
    uint64_t t_capture_ns; /* mid-exposure, ns CLOCK_MONOTONIC */
    uint64_t t_publish_ns; /* ns CLOCK_MONOTONIC (>= t_capture_ns) */
    uint64_t seq;          /* +1 per published sample */
    uint64_t frame_id;     /* +1 per captured frame */
    uint64_t exposure_ns;  /* exposure duration, ns */
    uint32_t width;        /* px, <= VCC_IMAGE_MAX_WIDTH */
    uint32_t height;       /* px, <= VCC_IMAGE_MAX_HEIGHT */
    uint32_t pixel_format; /* VCC_PIXEL_* */
    uint32_t stride;       /* bytes per row */
    uint8_t left[VCC_IMAGE_CAPACITY];
    uint8_t right[VCC_IMAGE_CAPACITY];
} vcc_StereoImages;

/* True corner pixels of the rendered markers, simulation only (296 bytes): slots 0..3 = c1..c4
 * of the flange marker (ArUco id 0), 4..7 = c1..c4 of the target marker (id 1). */
typedef struct vcc_TrueCorners {
    VCC_TYPE_NAME_MEMBER(VCC_TRUE_CORNERS_TYPE_NAME)
    uint64_t t_capture_ns;
    uint64_t t_publish_ns;
    uint64_t seq;
    uint64_t frame_id;
    uint32_t n_points;
    uint32_t valid_mask;
    double left[VCC_MAX_POINTS][2];
    double right[VCC_MAX_POINTS][2];
} vcc_TrueCorners;

VCC_STATIC_ASSERT(sizeof(vcc_StereoImages) == 5529656, "vcc_StereoImages size");
VCC_STATIC_ASSERT(sizeof(vcc_TrueCorners) == 296, "vcc_TrueCorners size");
VCC_STATIC_ASSERT(sizeof(vcc_StereoFeatures) == 296, "vcc_StereoFeatures size");
VCC_STATIC_ASSERT(sizeof(vcc_JointState) == 208, "vcc_JointState size");
VCC_STATIC_ASSERT(sizeof(vcc_JointCommand) == 104, "vcc_JointCommand size");
VCC_STATIC_ASSERT(sizeof(vcc_ControllerStatus) == 808, "vcc_ControllerStatus size");
VCC_STATIC_ASSERT(sizeof(vcc_Target) == 384, "vcc_Target size");
VCC_STATIC_ASSERT(sizeof(vcc_MarkerPose) == 112, "vcc_MarkerPose size");
VCC_STATIC_ASSERT(offsetof(vcc_StereoFeatures, left) == 40, "vcc_StereoFeatures.left");
VCC_STATIC_ASSERT(offsetof(vcc_JointCommand, values) == 48, "vcc_JointCommand.values");

#endif /* VCC_MSGS_H */
