/* Prints the wire contract of vcc_msgs.h in the line format of vcc_ipc::msgs::layout
 * (compiled as C11 and as C++17 by ipc_bridge/tests/layout.rs). */
#include <stdio.h>

#include "vcc_msgs.h"

#ifdef __cplusplus
#define ALIGNOF(t) alignof(t)
#else
#define ALIGNOF(t) _Alignof(t)
#endif

#define STRUCT(name, tn) \
    printf("struct %s %s %zu %zu\n", #name, tn, sizeof(vcc_##name), (size_t)ALIGNOF(vcc_##name))
#define FIELD(name, f) \
    printf("field %s.%s %zu %zu\n", #name, #f, offsetof(vcc_##name, f), sizeof(((vcc_##name *)0)->f))
#define CONST(name, v) printf("const %s %llu\n", name, (unsigned long long)(v))
#define SERVICE(key, suffix, tn) printf("service %s %s %s\n", key, suffix, tn)
#define QOS(key, P)                                                                              \
    printf("qos %s overflow=%d history=%d buffer=%d borrowed=%d publishers=%d subscribers=%d "  \
           "nodes=%d loaned=%d\n",                                                               \
           key, P##_SAFE_OVERFLOW, P##_HISTORY, P##_BUFFER, VCC_QOS_BASE_BORROWED,               \
           P##_PUBLISHERS, VCC_QOS_BASE_SUBSCRIBERS, VCC_QOS_BASE_NODES,                         \
           VCC_QOS_BASE_LOANED)
#define QOS_FULL(key, P)                                                                         \
    printf("qos %s overflow=%d history=%d buffer=%d borrowed=%d publishers=%d subscribers=%d "  \
           "nodes=%d loaned=%d\n",                                                               \
           key, P##_SAFE_OVERFLOW, P##_HISTORY, P##_BUFFER, P##_BORROWED, P##_PUBLISHERS,        \
           P##_SUBSCRIBERS, VCC_QOS_BASE_NODES, VCC_QOS_BASE_LOANED)

int main(void) {
    STRUCT(StereoFeatures, VCC_STEREO_FEATURES_TYPE_NAME);
    FIELD(StereoFeatures, t_capture_ns);
    FIELD(StereoFeatures, t_publish_ns);
    FIELD(StereoFeatures, seq);
    FIELD(StereoFeatures, frame_id);
    FIELD(StereoFeatures, n_points);
    FIELD(StereoFeatures, valid_mask);
    FIELD(StereoFeatures, left);
    FIELD(StereoFeatures, right);

    STRUCT(JointState, VCC_JOINT_STATE_TYPE_NAME);
    FIELD(JointState, t_ns);
    FIELD(JointState, seq);
    FIELD(JointState, joints);
    FIELD(JointState, mode);
    FIELD(JointState, q);
    FIELD(JointState, qdot);
    FIELD(JointState, tau);
    FIELD(JointState, last_command_seq);
    FIELD(JointState, lease_session);

    STRUCT(JointCommand, VCC_JOINT_COMMAND_TYPE_NAME);
    FIELD(JointCommand, t_ns);
    FIELD(JointCommand, seq);
    FIELD(JointCommand, session);
    FIELD(JointCommand, cycle);
    FIELD(JointCommand, state_seq);
    FIELD(JointCommand, mode);
    FIELD(JointCommand, joints);
    FIELD(JointCommand, values);

    STRUCT(ControllerStatus, VCC_CONTROLLER_STATUS_TYPE_NAME);
    FIELD(ControllerStatus, t_ns);
    FIELD(ControllerStatus, seq);
    FIELD(ControllerStatus, state);
    FIELD(ControllerStatus, faults);
    FIELD(ControllerStatus, cycles);
    FIELD(ControllerStatus, overruns);
    FIELD(ControllerStatus, consecutive_overruns);
    FIELD(ControllerStatus, max_consecutive_overruns);
    FIELD(ControllerStatus, features_accepted);
    FIELD(ControllerStatus, features_rejected);
    FIELD(ControllerStatus, joint_states_accepted);
    FIELD(ControllerStatus, joint_states_rejected);
    FIELD(ControllerStatus, commands_sent);
    FIELD(ControllerStatus, commands_failed);
    FIELD(ControllerStatus, period_ns);
    FIELD(ControllerStatus, compute_last_ns);
    FIELD(ControllerStatus, compute_max_ns);
    FIELD(ControllerStatus, lateness_last_ns);
    FIELD(ControllerStatus, lateness_max_ns);
    FIELD(ControllerStatus, feature_age_last_ns);
    FIELD(ControllerStatus, feature_age_max_ns);
    FIELD(ControllerStatus, last_features_seq);
    FIELD(ControllerStatus, last_joint_state_seq);
    FIELD(ControllerStatus, controller);
    FIELD(ControllerStatus, command_mode);
    FIELD(ControllerStatus, last_cause);
    FIELD(ControllerStatus, last_from);
    FIELD(ControllerStatus, last_to);
    FIELD(ControllerStatus, wait_cause);
    FIELD(ControllerStatus, transitions);
    FIELD(ControllerStatus, last_transition_cycle);
    FIELD(ControllerStatus, target_seq);
    FIELD(ControllerStatus, command_seq);
    FIELD(ControllerStatus, e);
    FIELD(ControllerStatus, e_lin_px);
    FIELD(ControllerStatus, e_ang_rad);
    FIELD(ControllerStatus, cond_jx);
    FIELD(ControllerStatus, cond_j);
    FIELD(ControllerStatus, conditioning);
    FIELD(ControllerStatus, reference_xs);
    FIELD(ControllerStatus, reference_rotvec);
    FIELD(ControllerStatus, command);
    FIELD(ControllerStatus, theta_count);
    FIELD(ControllerStatus, reserved);
    FIELD(ControllerStatus, theta_dev_norm);
    FIELD(ControllerStatus, theta_rel_dev);
    FIELD(ControllerStatus, theta_max_abs_dev);
    FIELD(ControllerStatus, theta_masses);
    FIELD(ControllerStatus, feature_rejects);
    FIELD(ControllerStatus, joint_state_rejects);
    FIELD(ControllerStatus, target_rejects);
    FIELD(ControllerStatus, targets_accepted);
    FIELD(ControllerStatus, compute_p50_ns);
    FIELD(ControllerStatus, compute_p99_ns);
    FIELD(ControllerStatus, compute_p999_ns);
    FIELD(ControllerStatus, lateness_p50_ns);
    FIELD(ControllerStatus, lateness_p99_ns);
    FIELD(ControllerStatus, lateness_p999_ns);
    FIELD(ControllerStatus, joint_state_age_ns);
    FIELD(ControllerStatus, cycles_since_features);
    FIELD(ControllerStatus, cycles_since_joint_state);

    STRUCT(Target, VCC_TARGET_TYPE_NAME);
    FIELD(Target, t_ns);
    FIELD(Target, seq);
    FIELD(Target, kind);
    FIELD(Target, frame);
    FIELD(Target, n_points);
    FIELD(Target, valid_mask);
    FIELD(Target, left);
    FIELD(Target, right);
    FIELD(Target, position);
    FIELD(Target, rotation);

    STRUCT(MarkerPose, VCC_MARKER_POSE_TYPE_NAME);
    FIELD(MarkerPose, t_ns);
    FIELD(MarkerPose, seq);
    FIELD(MarkerPose, position);
    FIELD(MarkerPose, rotation);

    STRUCT(StereoImages, VCC_STEREO_IMAGES_TYPE_NAME);
    FIELD(StereoImages, t_capture_ns);
    FIELD(StereoImages, t_publish_ns);
    FIELD(StereoImages, seq);
    FIELD(StereoImages, frame_id);
    FIELD(StereoImages, exposure_ns);
    FIELD(StereoImages, width);
    FIELD(StereoImages, height);
    FIELD(StereoImages, pixel_format);
    FIELD(StereoImages, stride);
    FIELD(StereoImages, left);
    FIELD(StereoImages, right);

    STRUCT(TrueCorners, VCC_TRUE_CORNERS_TYPE_NAME);
    FIELD(TrueCorners, t_capture_ns);
    FIELD(TrueCorners, t_publish_ns);
    FIELD(TrueCorners, seq);
    FIELD(TrueCorners, frame_id);
    FIELD(TrueCorners, n_points);
    FIELD(TrueCorners, valid_mask);
    FIELD(TrueCorners, left);
    FIELD(TrueCorners, right);

    CONST("MAX_POINTS", VCC_MAX_POINTS);
    CONST("JOINTS", VCC_JOINTS);
    CONST("MAX_JOINTS", VCC_MAX_JOINTS);
    CONST("MODE_HOLD", VCC_MODE_HOLD);
    CONST("MODE_TORQUE", VCC_MODE_TORQUE);
    CONST("MODE_VELOCITY", VCC_MODE_VELOCITY);
    CONST("STATE_STARTING", VCC_STATE_STARTING);
    CONST("STATE_WAITING", VCC_STATE_WAITING);
    CONST("STATE_RUNNING", VCC_STATE_RUNNING);
    CONST("STATE_HOLDING", VCC_STATE_HOLDING);
    CONST("STATE_FAULT", VCC_STATE_FAULT);
    CONST("STATE_STOPPED", VCC_STATE_STOPPED);
    CONST("TARGET_FEATURES", VCC_TARGET_FEATURES);
    CONST("TARGET_POSE", VCC_TARGET_POSE);
    CONST("FRAME_RIG", VCC_FRAME_RIG);
    CONST("FRAME_TASK", VCC_FRAME_TASK);
    CONST("FAULT_FEATURES_STALE", VCC_FAULT_FEATURES_STALE);
    CONST("FAULT_JOINT_STATE_STALE", VCC_FAULT_JOINT_STATE_STALE);
    CONST("FAULT_FEATURES_INVALID", VCC_FAULT_FEATURES_INVALID);
    CONST("FAULT_JOINT_STATE_INVALID", VCC_FAULT_JOINT_STATE_INVALID);
    CONST("FAULT_OVERRUN_LIMIT", VCC_FAULT_OVERRUN_LIMIT);
    CONST("FAULT_SINGULAR", VCC_FAULT_SINGULAR);
    CONST("FAULT_LIMIT", VCC_FAULT_LIMIT);
    CONST("FAULT_IPC", VCC_FAULT_IPC);
    CONST("FAULT_RT_SETUP", VCC_FAULT_RT_SETUP);
    CONST("FAULT_TARGET_INVALID", VCC_FAULT_TARGET_INVALID);
    CONST("IMAGE_MAX_WIDTH", VCC_IMAGE_MAX_WIDTH);
    CONST("IMAGE_MAX_HEIGHT", VCC_IMAGE_MAX_HEIGHT);
    CONST("IMAGE_CAPACITY", VCC_IMAGE_CAPACITY);
    CONST("PIXEL_MONO8", VCC_PIXEL_MONO8);
    CONST("PIXEL_BGR8", VCC_PIXEL_BGR8);
    CONST("CAUSE_NONE", VCC_CAUSE_NONE);
    CONST("CAUSE_INPUTS_READY", VCC_CAUSE_INPUTS_READY);
    CONST("CAUSE_RECOVERED", VCC_CAUSE_RECOVERED);
    CONST("CAUSE_FEATURES_STALE", VCC_CAUSE_FEATURES_STALE);
    CONST("CAUSE_FEATURES_INVALID", VCC_CAUSE_FEATURES_INVALID);
    CONST("CAUSE_STEREO_MISMATCH", VCC_CAUSE_STEREO_MISMATCH);
    CONST("CAUSE_JOINT_STATE_STALE", VCC_CAUSE_JOINT_STATE_STALE);
    CONST("CAUSE_JOINT_STATE_INVALID", VCC_CAUSE_JOINT_STATE_INVALID);
    CONST("CAUSE_NEAR_SINGULAR", VCC_CAUSE_NEAR_SINGULAR);
    CONST("CAUSE_OVERRUN_LIMIT", VCC_CAUSE_OVERRUN_LIMIT);
    CONST("CAUSE_LIMIT_VIOLATED", VCC_CAUSE_LIMIT_VIOLATED);
    CONST("CAUSE_POSITION_LIMIT", VCC_CAUSE_POSITION_LIMIT);
    CONST("CAUSE_JOINT_JUMP", VCC_CAUSE_JOINT_JUMP);
    CONST("CAUSE_OVER_ACCELERATION", VCC_CAUSE_OVER_ACCELERATION);
    CONST("CAUSE_OVER_TORQUE", VCC_CAUSE_OVER_TORQUE);
    CONST("CAUSE_NON_FINITE_OUTPUT", VCC_CAUSE_NON_FINITE_OUTPUT);
    CONST("CAUSE_FAULT_RESET", VCC_CAUSE_FAULT_RESET);
    CONST("CONTROLLER_KINEMATIC", VCC_CONTROLLER_KINEMATIC);
    CONST("CONTROLLER_CLASSICAL", VCC_CONTROLLER_CLASSICAL);
    CONST("CONTROLLER_SMC", VCC_CONTROLLER_SMC);
    CONST("CONTROLLER_SMC_VELOCITY", VCC_CONTROLLER_SMC_VELOCITY);
    CONST("REJECT_CAUSES", VCC_REJECT_CAUSES);
    CONST("REJECT_NON_FINITE", VCC_REJECT_NON_FINITE);
    CONST("REJECT_OUT_OF_RANGE", VCC_REJECT_OUT_OF_RANGE);
    CONST("REJECT_STALE", VCC_REJECT_STALE);
    CONST("REJECT_TIMESTAMP", VCC_REJECT_TIMESTAMP);
    CONST("REJECT_SEQUENCE", VCC_REJECT_SEQUENCE);
    CONST("REJECT_DUPLICATE", VCC_REJECT_DUPLICATE);
    CONST("REJECT_STEREO_MISMATCH", VCC_REJECT_STEREO_MISMATCH);
    CONST("REJECT_MALFORMED", VCC_REJECT_MALFORMED);
    CONST("REJECT_UNUSABLE", VCC_REJECT_UNUSABLE);
    CONST("REJECT_OTHER", VCC_REJECT_OTHER);

    SERVICE("stereo_features", VCC_SERVICE_STEREO_FEATURES, VCC_STEREO_FEATURES_TYPE_NAME);
    QOS("stereo_features", VCC_QOS_STEREO_FEATURES);
    SERVICE("joint_state", VCC_SERVICE_JOINT_STATE, VCC_JOINT_STATE_TYPE_NAME);
    QOS("joint_state", VCC_QOS_JOINT_STATE);
    SERVICE("joint_command", VCC_SERVICE_JOINT_COMMAND, VCC_JOINT_COMMAND_TYPE_NAME);
    QOS("joint_command", VCC_QOS_JOINT_COMMAND);
    SERVICE("controller_status", VCC_SERVICE_CONTROLLER_STATUS, VCC_CONTROLLER_STATUS_TYPE_NAME);
    QOS("controller_status", VCC_QOS_CONTROLLER_STATUS);
    SERVICE("target", VCC_SERVICE_TARGET, VCC_TARGET_TYPE_NAME);
    QOS("target", VCC_QOS_TARGET);
    SERVICE("marker_pose", VCC_SERVICE_MARKER_POSE, VCC_MARKER_POSE_TYPE_NAME);
    QOS("marker_pose", VCC_QOS_MARKER_POSE);
    SERVICE("stereo_images", VCC_SERVICE_STEREO_IMAGES, VCC_STEREO_IMAGES_TYPE_NAME);
    QOS_FULL("stereo_images", VCC_QOS_STEREO_IMAGES);
    SERVICE("true_corners", VCC_SERVICE_TRUE_CORNERS, VCC_TRUE_CORNERS_TYPE_NAME);
    QOS("true_corners", VCC_QOS_TRUE_CORNERS);
    return 0;
}
