//! A textual description of the wire contract (struct layouts, constants, service names, QoS)
//! in a line format that the C test program (`tests/c/layout.c`) and the Python module
//! (`python/vcc_msgs.py --layout`) print too, so `tests/layout.rs` can compare all three line
//! by line:
//!
//! ```text
//! struct StereoFeatures vcc.StereoFeatures.v1 296 8
//! field StereoFeatures.t_capture_ns 0 8
//! const MAX_POINTS 8
//! service stereo_features camera/stereo_features vcc.StereoFeatures.v1
//! qos stereo_features overflow=1 history=1 buffer=16 borrowed=2 publishers=1 subscribers=8 nodes=16 loaned=2
//! ```

use super::status::{CAUSE_NAMES, CONTROLLER_NAMES, REJECT_CAUSES, REJECT_NAMES};
use super::{
    CommandMode, ControllerState, ControllerStatus, FaultReasons, IMAGE_CAPACITY, IMAGE_MAX_HEIGHT,
    IMAGE_MAX_WIDTH, JOINTS, JointCommand, JointState, MAX_JOINTS, MAX_POINTS, MarkerPose, Message,
    PixelFormat, StereoFeatures, StereoImages, Target, TargetFrame, TargetKind, TrueCorners,
};
use crate::services::ServiceKind;

/// One field: name, byte offset, byte size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldLayout {
    /// Field name (the same in Rust, C and Python).
    pub name: &'static str,
    /// Byte offset.
    pub offset: usize,
    /// Byte size.
    pub size: usize,
}

/// One struct: name, iceoryx2 type name, size, alignment and fields in declaration order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StructLayout {
    /// Struct name.
    pub name: &'static str,
    /// iceoryx2 type name.
    pub type_name: &'static str,
    /// `size_of`.
    pub size: usize,
    /// `align_of`.
    pub align: usize,
    /// The fields.
    pub fields: Vec<FieldLayout>,
}

const fn size_of_field<T, F>(_: fn(&T) -> &F) -> usize {
    core::mem::size_of::<F>()
}

macro_rules! layout {
    ($t:ident, [$($f:ident),* $(,)?]) => {
        StructLayout {
            name: stringify!($t),
            type_name: <$t as Message>::TYPE_NAME,
            size: core::mem::size_of::<$t>(),
            align: core::mem::align_of::<$t>(),
            fields: vec![$(FieldLayout {
                name: stringify!($f),
                offset: core::mem::offset_of!($t, $f),
                size: size_of_field(|s: &$t| &s.$f),
            }),*],
        }
    };
}

/// The layouts of all message types.
pub fn structs() -> Vec<StructLayout> {
    vec![
        layout!(
            StereoFeatures,
            [
                t_capture_ns,
                t_publish_ns,
                seq,
                frame_id,
                n_points,
                valid_mask,
                left,
                right
            ]
        ),
        layout!(
            JointState,
            [
                t_ns,
                seq,
                joints,
                mode,
                q,
                qdot,
                tau,
                last_command_seq,
                lease_session
            ]
        ),
        layout!(
            JointCommand,
            [t_ns, seq, session, cycle, state_seq, mode, joints, values]
        ),
        layout!(
            ControllerStatus,
            [
                t_ns,
                seq,
                state,
                faults,
                cycles,
                overruns,
                consecutive_overruns,
                max_consecutive_overruns,
                features_accepted,
                features_rejected,
                joint_states_accepted,
                joint_states_rejected,
                commands_sent,
                commands_failed,
                period_ns,
                compute_last_ns,
                compute_max_ns,
                lateness_last_ns,
                lateness_max_ns,
                feature_age_last_ns,
                feature_age_max_ns,
                last_features_seq,
                last_joint_state_seq,
                controller,
                command_mode,
                last_cause,
                last_from,
                last_to,
                wait_cause,
                transitions,
                last_transition_cycle,
                target_seq,
                command_seq,
                e,
                e_lin_px,
                e_ang_rad,
                cond_jx,
                cond_j,
                conditioning,
                reference_xs,
                reference_rotvec,
                command,
                theta_count,
                reserved,
                theta_dev_norm,
                theta_rel_dev,
                theta_max_abs_dev,
                theta_masses,
                feature_rejects,
                joint_state_rejects,
                target_rejects,
                targets_accepted,
                compute_p50_ns,
                compute_p99_ns,
                compute_p999_ns,
                lateness_p50_ns,
                lateness_p99_ns,
                lateness_p999_ns,
                joint_state_age_ns,
                cycles_since_features,
                cycles_since_joint_state
            ]
        ),
        layout!(
            Target,
            [
                t_ns, seq, kind, frame, n_points, valid_mask, left, right, position, rotation
            ]
        ),
        layout!(MarkerPose, [t_ns, seq, position, rotation]),
        layout!(
            StereoImages,
            [
                t_capture_ns,
                t_publish_ns,
                seq,
                frame_id,
                exposure_ns,
                width,
                height,
                pixel_format,
                stride,
                left,
                right
            ]
        ),
        layout!(
            TrueCorners,
            [
                t_capture_ns,
                t_publish_ns,
                seq,
                frame_id,
                n_points,
                valid_mask,
                left,
                right
            ]
        ),
    ]
}

/// The wire constants: capacities and enumeration values.
pub fn constants() -> Vec<(String, u64)> {
    let mut c: Vec<(String, u64)> = vec![
        ("MAX_POINTS".into(), MAX_POINTS as u64),
        ("JOINTS".into(), JOINTS as u64),
        ("MAX_JOINTS".into(), MAX_JOINTS as u64),
    ];
    for m in CommandMode::ALL {
        c.push((
            format!("MODE_{}", m.name().to_uppercase()),
            u64::from(m as u32),
        ));
    }
    for s in ControllerState::ALL {
        c.push((
            format!("STATE_{}", s.name().to_uppercase()),
            u64::from(s as u32),
        ));
    }
    c.push((
        "TARGET_FEATURES".into(),
        u64::from(TargetKind::Features as u32),
    ));
    c.push(("TARGET_POSE".into(), u64::from(TargetKind::Pose as u32)));
    c.push(("FRAME_RIG".into(), u64::from(TargetFrame::Rig as u32)));
    c.push(("FRAME_TASK".into(), u64::from(TargetFrame::Task as u32)));
    for (i, n) in FaultReasons::NAMES.iter().enumerate() {
        c.push((format!("FAULT_{}", n.to_uppercase()), 1u64 << i));
    }
    c.push(("IMAGE_MAX_WIDTH".into(), u64::from(IMAGE_MAX_WIDTH)));
    c.push(("IMAGE_MAX_HEIGHT".into(), u64::from(IMAGE_MAX_HEIGHT)));
    c.push(("IMAGE_CAPACITY".into(), IMAGE_CAPACITY as u64));
    for f in PixelFormat::ALL {
        c.push((
            format!("PIXEL_{}", f.name().to_uppercase()),
            u64::from(f as u32),
        ));
    }
    for (i, n) in CAUSE_NAMES.iter().enumerate() {
        c.push((format!("CAUSE_{}", n.to_uppercase()), i as u64));
    }
    for (i, n) in CONTROLLER_NAMES.iter().enumerate() {
        c.push((
            format!("CONTROLLER_{}", n.to_uppercase().replace('-', "_")),
            i as u64,
        ));
    }
    c.push(("REJECT_CAUSES".into(), REJECT_CAUSES as u64));
    for (i, n) in REJECT_NAMES.iter().enumerate() {
        c.push((format!("REJECT_{}", n.to_uppercase()), i as u64));
    }
    c
}

/// The whole contract in the line format of the module docs.
pub fn describe() -> Vec<String> {
    let mut out = Vec::new();
    for s in structs() {
        out.push(format!(
            "struct {} {} {} {}",
            s.name, s.type_name, s.size, s.align
        ));
        for f in &s.fields {
            out.push(format!(
                "field {}.{} {} {}",
                s.name, f.name, f.offset, f.size
            ));
        }
    }
    for (n, v) in constants() {
        out.push(format!("const {n} {v}"));
    }
    for k in ServiceKind::ALL {
        out.push(format!(
            "service {} {} {}",
            k.key(),
            k.suffix(),
            k.type_name()
        ));
        let q = k.qos();
        out.push(format!(
            "qos {} overflow={} history={} buffer={} borrowed={} publishers={} subscribers={} \
             nodes={} loaned={}",
            k.key(),
            u8::from(q.safe_overflow),
            q.history_size,
            q.subscriber_max_buffer_size,
            q.subscriber_max_borrowed_samples,
            q.max_publishers,
            q.max_subscribers,
            q.max_nodes,
            q.publisher_max_loaned_samples
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::prelude::ZeroCopySend;

    /// Every byte of every message belongs to a named field: no implicit padding, fields in
    /// declaration order, size a multiple of the alignment.
    #[test]
    fn no_implicit_padding() {
        for s in structs() {
            let mut at = 0;
            for f in &s.fields {
                assert_eq!(f.offset, at, "{}.{} starts at {}", s.name, f.name, f.offset);
                at += f.size;
            }
            assert_eq!(
                at, s.size,
                "{}: fields cover {} of {} bytes",
                s.name, at, s.size
            );
            assert_eq!(s.align, 8, "{}", s.name);
            assert_eq!(s.size % 8, 0, "{}", s.name);
        }
    }

    #[test]
    fn sizes() {
        let sizes: Vec<(&str, usize)> = structs().iter().map(|s| (s.name, s.size)).collect();
        assert_eq!(
            sizes,
            [
                ("StereoFeatures", 296),
                ("JointState", 208),
                ("JointCommand", 104),
                ("ControllerStatus", 808),
                ("Target", 384),
                ("MarkerPose", 112),
                ("StereoImages", 5_529_656),
                ("TrueCorners", 296),
            ]
        );
    }

    /// The derive's type name is the versioned constant.
    #[test]
    fn type_names_match_the_derive() {
        // SAFETY: `type_name` is `unsafe` only because implementors must return a unique name;
        // reading it is harmless.
        #[allow(unsafe_code)]
        let names = unsafe {
            [
                StereoFeatures::type_name(),
                JointState::type_name(),
                JointCommand::type_name(),
                ControllerStatus::type_name(),
                Target::type_name(),
                MarkerPose::type_name(),
                StereoImages::type_name(),
                TrueCorners::type_name(),
            ]
        };
        let consts: Vec<&str> = structs().iter().map(|s| s.type_name).collect();
        assert_eq!(names.to_vec(), consts);
        for n in names {
            // v3: the joint messages carry a joint count (issue 15; v2: the command lease's
            // session ids, issue 12); v2: the status says what the loop is doing (issue 14).
            let v = if n.starts_with("vcc.Joint") {
                ".v3"
            } else if n.starts_with("vcc.ControllerStatus") {
                ".v2"
            } else {
                ".v1"
            };
            assert!(n.starts_with("vcc.") && n.ends_with(v), "{n}");
        }
    }
}
