//! The one error type of `vcc-ipc`.
//!
//! Every variant is `Copy` and owns no heap data, so a real-time consumer can return, count and
//! report a rejected sample without allocating. [`IpcError::kind`] gives the variant's name (for
//! logs and machine-readable output).

use crate::services::ServiceKind;
use iceoryx2::node::{NodeCleanupFailure, NodeCreationFailure, NodeListFailure, NodeWaitFailure};
use iceoryx2::port::update_connections::ConnectionFailure;
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::prelude::SemanticStringError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;

/// Result alias of `vcc-ipc`.
pub type Result<T> = core::result::Result<T, IpcError>;

/// Which image a pixel error refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Image {
    /// The left camera's image.
    Left,
    /// The right camera's image.
    Right,
}

impl core::fmt::Display for Image {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::Left => "left",
            Self::Right => "right",
        })
    }
}

/// Everything that can go wrong in `vcc-ipc`: setting up iceoryx2 nodes, services and ports,
/// moving samples, and validating what was received.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum IpcError {
    /// A domain name is not 1 to 48 characters of `[A-Za-z0-9-]` (it becomes part of file and
    /// service names; `_` is excluded so that no domain's file prefix is a prefix of another's).
    #[error("invalid domain name: {reason}")]
    InvalidDomain {
        /// What is wrong with it.
        reason: &'static str,
    },
    /// iceoryx2 rejected a node name or file prefix built from the domain.
    #[error("iceoryx2 rejected a name: {0:?}")]
    InvalidName(SemanticStringError),
    /// iceoryx2 rejected a service name built from the domain.
    #[error("iceoryx2 rejected a service name: {0:?}")]
    InvalidServiceName(iceoryx2::service::service_name::ServiceNameError),
    /// The iceoryx2 node could not be created.
    #[error("cannot create the iceoryx2 node: {0:?}")]
    NodeCreate(NodeCreationFailure),
    /// The list of iceoryx2 nodes could not be read.
    #[error("cannot list iceoryx2 nodes: {0:?}")]
    NodeList(NodeListFailure),
    /// The stale resources of a dead node could not be removed.
    #[error("cannot remove the resources of a dead node: {0:?}")]
    NodeCleanup(NodeCleanupFailure),
    /// A publish-subscribe service could not be opened or created (for example
    /// `IncompatibleTypes` when a peer uses another message version, or a QoS mismatch).
    #[error("cannot open or create service {service}: {cause:?}")]
    ServiceOpen {
        /// The service.
        service: ServiceKind,
        /// iceoryx2's reason.
        cause: PublishSubscribeOpenOrCreateError,
    },
    /// An opened service's static configuration differs from the one QoS definition
    /// ([`crate::qos::Qos::of`]): a process created it first with other settings (iceoryx2 takes
    /// an opener's settings as minimums, so it would otherwise be accepted). `field` is the
    /// iceoryx2 setting (`max_publishers`, `history_size`, `payload_size`, ...).
    #[error(
        "service {service} has {field} = {found}, the QoS definition says {expected}: it was \
         created by another process with other settings (stop that process; the service goes \
         when its last user does)"
    )]
    QosMismatch {
        /// The service.
        service: ServiceKind,
        /// The setting that differs.
        field: &'static str,
        /// Its value in the QoS definition (booleans as 0/1).
        expected: u64,
        /// Its value in the opened service.
        found: u64,
    },
    /// An opened service carries another payload type name than this side's.
    #[error("service {service} carries payload type `{found}`, expected `{expected}`")]
    PayloadTypeMismatch {
        /// The service.
        service: ServiceKind,
        /// This side's type name.
        expected: &'static str,
        /// The service's type name.
        found: &'static str,
    },
    /// A file of the domain would make iceoryx2 wait (forever, for an empty segment) or belongs
    /// to another user ([`crate::files`]). Nothing of the domain is opened.
    #[error(
        "unusable iceoryx2 file {path}: {problem}; remove it if no process of this domain runs \
         (or run with another --domain)"
    )]
    UnusableFile {
        /// The file.
        path: &'static str,
        /// What is wrong with it.
        problem: FileProblem,
    },
    /// A start-up step did not finish within its time limit (and no broken file explains it).
    #[error("{step} did not finish within {timeout_ms} ms")]
    StartupTimeout {
        /// What was being done.
        step: StartupStep,
        /// The limit, ms.
        timeout_ms: u64,
    },
    /// A [`crate::msgs::JointCommand`] was refused by the robot's command lease
    /// ([`crate::lease`]): another controller holds the robot, or the command carries no
    /// session.
    #[error("command of session {session:#018x} refused: {reason} (lease holder {holder:#018x})")]
    LeaseDenied {
        /// The command's session id.
        session: u64,
        /// The lease holder's session id (0 = none).
        holder: u64,
        /// Why.
        reason: LeaseDenial,
    },
    /// A publisher could not be created (for example because the service's single publisher
    /// slot is taken by another live producer).
    #[error("cannot create a publisher on {service}: {cause:?}")]
    PublisherCreate {
        /// The service.
        service: ServiceKind,
        /// iceoryx2's reason.
        cause: iceoryx2::port::publisher::PublisherCreateError,
    },
    /// A subscriber could not be created.
    #[error("cannot create a subscriber on {service}: {cause:?}")]
    SubscriberCreate {
        /// The service.
        service: ServiceKind,
        /// iceoryx2's reason.
        cause: iceoryx2::port::subscriber::SubscriberCreateError,
    },
    /// No sample could be loaned from the publisher's shared memory.
    #[error("cannot loan a sample: {0:?}")]
    Loan(LoanError),
    /// A sample could not be sent.
    #[error("cannot send a sample: {0:?}")]
    Send(SendError),
    /// Receiving failed.
    #[error("cannot receive: {0:?}")]
    Receive(ReceiveError),
    /// Connections to new or departed peers could not be updated.
    #[error("cannot update connections: {0:?}")]
    Connection(ConnectionFailure),
    /// SIGINT or SIGTERM was received: the process should release its ports and exit.
    #[error("termination requested ({0:?})")]
    TerminationRequested(NodeWaitFailure),
    /// A value that must be finite is NaN or infinite. `index` is the array index (point or
    /// joint), 0 for scalars.
    #[error("{field}[{index}] is not finite")]
    NonFinite {
        /// The message field.
        field: &'static str,
        /// Index within the field.
        index: u8,
    },
    /// A joint message's joint count is 0 or above the capacity.
    #[error("{field} = {count} is outside 1..={capacity}")]
    JointCountOutOfRange {
        /// The field (`joints`).
        field: &'static str,
        /// The count that was sent.
        count: u32,
        /// The capacity ([`crate::msgs::MAX_JOINTS`]).
        capacity: u32,
    },
    /// A joint message's joint count is not the receiver's arm's.
    #[error("{field} = {count}, this receiver's arm has {expected} joints")]
    JointCountMismatch {
        /// The field (`joints`).
        field: &'static str,
        /// The count that was sent.
        count: u32,
        /// The receiver's joint count.
        expected: u32,
    },
    /// A joint array entry at or beyond the joint count is not 0 (or not finite).
    #[error("{field}[{index}] = {value} is beyond the joint count and must be 0")]
    UnusedJointNotZero {
        /// The message field.
        field: &'static str,
        /// Index within the field.
        index: u8,
        /// The value.
        value: f64,
    },
    /// `n_points` exceeds the point capacity of the message.
    #[error("point count {count} exceeds the capacity {capacity}")]
    PointCountExceedsCapacity {
        /// The count that was sent.
        count: u32,
        /// The capacity ([`crate::msgs::MAX_POINTS`]).
        capacity: u32,
    },
    /// The validity mask has bits set at or above `n_points`.
    #[error("validity mask {mask:#x} has bits at or above the point count {count}")]
    ValidityMaskOutOfRange {
        /// The mask that was sent.
        mask: u32,
        /// The point count that was sent.
        count: u32,
    },
    /// A valid point's pixel lies outside the image `[0, width] x [0, height]`.
    #[error("{image} point {index} at ({u}, {v}) px is outside the image")]
    PixelOutsideImage {
        /// Which image.
        image: Image,
        /// The point index.
        index: u8,
        /// Horizontal pixel coordinate, px.
        u: f64,
        /// Vertical pixel coordinate, px.
        v: f64,
    },
    /// `seq` went back: lower than the last accepted `seq` of the same publisher (a replayed
    /// sample, or a producer that restarted its counter without a new publisher; see
    /// [`crate::validate`] for when the new sequence is taken).
    #[error("sequence number {got} does not follow {last}")]
    SequenceNotIncreasing {
        /// The last accepted sequence number.
        last: u64,
        /// The one received.
        got: u64,
    },
    /// The same `seq` again from the same publisher: a duplicated sample.
    #[error("sequence number {seq} was already accepted (duplicate)")]
    DuplicateSequence {
        /// The repeated sequence number.
        seq: u64,
    },
    /// A point pair violates the rig's epipolar constraint: its Sampson distance (the
    /// first-order distance, in px, of the pair of undistorted pixels from the nearest pair that
    /// satisfies `x_r^T F x_l = 0`) exceeds the limit. Swapped or duplicated cameras, a wrong
    /// calibration, or a corner matched to another corner.
    #[error(
        "point {index} is off the epipolar geometry of the rig by {distance_px} px (limit {limit_px} px)"
    )]
    EpipolarMismatch {
        /// The point index.
        index: u8,
        /// The Sampson distance, px (NaN if undefined).
        distance_px: f64,
        /// The limit, px.
        limit_px: f64,
    },
    /// A point pair triangulates to a depth outside `(0, max_depth_m]` in one camera: behind the
    /// camera (left and right swapped on a parallel rig), or at infinity (the same image twice).
    #[error(
        "point {index} triangulates to depth {depth_m} m in the {image} camera (allowed (0, {max_depth_m}] m)"
    )]
    DepthImplausible {
        /// The point index.
        index: u8,
        /// The camera whose depth is wrong.
        image: Image,
        /// The depth along that camera's optical axis, m (infinite or NaN for parallel rays).
        depth_m: f64,
        /// The largest accepted depth, m.
        max_depth_m: f64,
    },
    /// The left and right pixels of every valid point are identical: the same camera's
    /// detections in both slots.
    #[error("the left and right images are identical (the same camera twice)")]
    IdenticalImages,
    /// A valid pixel could not be undistorted with the camera's calibration (the inverse
    /// distortion did not converge).
    #[error("{image} point {index} cannot be undistorted")]
    NotUndistortable {
        /// Which image.
        image: Image,
        /// The point index.
        index: u8,
    },
    /// A timestamp lies in the future by more than the allowed clock tolerance.
    #[error("timestamp {t_ns} ns is in the future (now {now_ns} ns)")]
    TimestampInFuture {
        /// The timestamp, ns `CLOCK_MONOTONIC`.
        t_ns: u64,
        /// The receiver's clock, ns `CLOCK_MONOTONIC`.
        now_ns: u64,
    },
    /// The sample is older than its input's limit (capture time for features).
    #[error("sample is {age_ns} ns old, limit {max_age_ns} ns")]
    Stale {
        /// Its age, ns.
        age_ns: u64,
        /// The limit, ns.
        max_age_ns: u64,
    },
    /// A feature sample claims to have been published before it was captured.
    #[error("publish time {publish_ns} ns precedes capture time {capture_ns} ns")]
    PublishedBeforeCapture {
        /// Capture time, ns.
        capture_ns: u64,
        /// Publish time, ns.
        publish_ns: u64,
    },
    /// An enumeration field holds a value with no meaning (`field` names it: `mode`, `state`,
    /// `kind`, `frame`).
    #[error("{field} = {value} is not a known value")]
    UnknownValue {
        /// The field.
        field: &'static str,
        /// The raw value.
        value: u32,
    },
    /// Fault bits outside the defined set are set.
    #[error("unknown fault bits {bits:#x}")]
    UnknownFaultBits {
        /// The undefined bits that were set.
        bits: u32,
    },
    /// A value is outside its physical limit (joint position, speed or torque).
    #[error("{field}[{index}] = {value} exceeds the limit {limit}")]
    OutOfRange {
        /// The field.
        field: &'static str,
        /// Index within the field.
        index: u8,
        /// The value.
        value: f64,
        /// The limit crossed: the limit on its magnitude, or for a range (joint positions) the
        /// lower or upper bound.
        limit: f64,
    },
    /// A 3x3 matrix that must be a rotation is not (`|R R^T - I|_max` or `|det R - 1|` above
    /// 1e-6).
    #[error("{field} is not a rotation (error {error})")]
    NotARotation {
        /// The field.
        field: &'static str,
        /// The largest deviation found.
        error: f64,
    },
    /// A point that the consumer needs (for example a marker corner) is not valid in the sample.
    #[error("point {index} is missing (not valid in the sample)")]
    PointMissing {
        /// The point index.
        index: u8,
    },
}

impl IpcError {
    /// The variant's name, e.g. `"PointCountExceedsCapacity"`.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::InvalidDomain { .. } => "InvalidDomain",
            Self::InvalidName(_) => "InvalidName",
            Self::InvalidServiceName(_) => "InvalidServiceName",
            Self::NodeCreate(_) => "NodeCreate",
            Self::NodeList(_) => "NodeList",
            Self::NodeCleanup(_) => "NodeCleanup",
            Self::ServiceOpen { .. } => "ServiceOpen",
            Self::PublisherCreate { .. } => "PublisherCreate",
            Self::SubscriberCreate { .. } => "SubscriberCreate",
            Self::Loan(_) => "Loan",
            Self::Send(_) => "Send",
            Self::Receive(_) => "Receive",
            Self::Connection(_) => "Connection",
            Self::TerminationRequested(_) => "TerminationRequested",
            Self::NonFinite { .. } => "NonFinite",
            Self::JointCountOutOfRange { .. } => "JointCountOutOfRange",
            Self::JointCountMismatch { .. } => "JointCountMismatch",
            Self::UnusedJointNotZero { .. } => "UnusedJointNotZero",
            Self::PointCountExceedsCapacity { .. } => "PointCountExceedsCapacity",
            Self::ValidityMaskOutOfRange { .. } => "ValidityMaskOutOfRange",
            Self::PixelOutsideImage { .. } => "PixelOutsideImage",
            Self::SequenceNotIncreasing { .. } => "SequenceNotIncreasing",
            Self::DuplicateSequence { .. } => "DuplicateSequence",
            Self::EpipolarMismatch { .. } => "EpipolarMismatch",
            Self::DepthImplausible { .. } => "DepthImplausible",
            Self::IdenticalImages => "IdenticalImages",
            Self::NotUndistortable { .. } => "NotUndistortable",
            Self::TimestampInFuture { .. } => "TimestampInFuture",
            Self::Stale { .. } => "Stale",
            Self::PublishedBeforeCapture { .. } => "PublishedBeforeCapture",
            Self::UnknownValue { .. } => "UnknownValue",
            Self::UnknownFaultBits { .. } => "UnknownFaultBits",
            Self::OutOfRange { .. } => "OutOfRange",
            Self::NotARotation { .. } => "NotARotation",
            Self::PointMissing { .. } => "PointMissing",
            Self::QosMismatch { .. } => "QosMismatch",
            Self::PayloadTypeMismatch { .. } => "PayloadTypeMismatch",
            Self::UnusableFile { .. } => "UnusableFile",
            Self::StartupTimeout { .. } => "StartupTimeout",
            Self::LeaseDenied { .. } => "LeaseDenied",
        }
    }

    /// Whether this error is about a sample's content (validation) rather than the transport.
    pub fn is_content_error(&self) -> bool {
        matches!(
            self,
            Self::NonFinite { .. }
                | Self::JointCountOutOfRange { .. }
                | Self::JointCountMismatch { .. }
                | Self::UnusedJointNotZero { .. }
                | Self::PointCountExceedsCapacity { .. }
                | Self::ValidityMaskOutOfRange { .. }
                | Self::PixelOutsideImage { .. }
                | Self::SequenceNotIncreasing { .. }
                | Self::DuplicateSequence { .. }
                | Self::EpipolarMismatch { .. }
                | Self::DepthImplausible { .. }
                | Self::IdenticalImages
                | Self::NotUndistortable { .. }
                | Self::TimestampInFuture { .. }
                | Self::Stale { .. }
                | Self::PublishedBeforeCapture { .. }
                | Self::UnknownValue { .. }
                | Self::UnknownFaultBits { .. }
                | Self::OutOfRange { .. }
                | Self::NotARotation { .. }
                | Self::PointMissing { .. }
                | Self::LeaseDenied { .. }
        )
    }
}

/// What is wrong with a file of a domain ([`IpcError::UnusableFile`], [`crate::files`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FileProblem {
    /// Empty where iceoryx2's files never are (a shared-memory segment, a static service
    /// configuration): iceoryx2 would wait on it forever.
    Empty,
    /// Not in the mode iceoryx2 gives the file once it is complete (`mode`, the permission
    /// bits found): left behind half-created, iceoryx2 would wait on it at every open.
    NotInitialised {
        /// The permission bits.
        mode: u32,
    },
    /// Owned by another user: whoever owns it can read and change what this process shares.
    ForeignOwner {
        /// The file's owner (uid).
        owner: u32,
        /// This process's effective uid.
        user: u32,
    },
    /// A symbolic link or a device under an iceoryx2 file name.
    NotARegularFile,
}

impl FileProblem {
    /// Whether a peer creating the file right now could leave it so for a moment.
    pub const fn may_be_transient(self) -> bool {
        matches!(self, Self::Empty | Self::NotInitialised { .. })
    }
}

impl core::fmt::Display for FileProblem {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Empty => f.write_str("it is empty (iceoryx2 would wait for it forever)"),
            Self::NotInitialised { mode } => write!(
                f,
                "mode {mode:04o} is not the final one (a half-created file iceoryx2 would wait on)"
            ),
            Self::ForeignOwner { owner, user } => write!(
                f,
                "it belongs to uid {owner}, not to this user (uid {user}): that user could read \
                 and change this process's shared memory"
            ),
            Self::NotARegularFile => f.write_str("it is a link or a device, not a regular file"),
        }
    }
}

/// A start-up step with a time limit ([`IpcError::StartupTimeout`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StartupStep {
    /// Removing dead nodes and creating the process's node.
    NodeCreation,
    /// Opening (or creating) a service.
    ServiceOpen(ServiceKind),
}

impl core::fmt::Display for StartupStep {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NodeCreation => f.write_str("creating the iceoryx2 node"),
            Self::ServiceOpen(k) => write!(f, "opening service {k}"),
        }
    }
}

/// Why the command lease refused a command ([`IpcError::LeaseDenied`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LeaseDenial {
    /// The command's session is 0 (every controller draws a non-zero one).
    NoSession,
    /// Another session holds the lease.
    HeldByOther,
    /// The holder's session id from another publisher (a copied session id).
    OtherPublisher,
    /// The publisher sent commands while another controller held the robot; it is never
    /// granted the lease.
    Banned,
}

impl core::fmt::Display for LeaseDenial {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::NoSession => "no session id",
            Self::HeldByOther => "another controller holds the robot",
            Self::OtherPublisher => "the holder's session id from another publisher",
            Self::Banned => {
                "this publisher commanded while another controller held the robot and is banned"
            }
        })
    }
}

/// Most distinct strings [`intern`] keeps (each leaked once); later ones share one placeholder.
const INTERN_MAX: usize = 64;

/// A `'static` copy of `s` for an error variant (which must stay `Copy` and heap-free): each
/// distinct string is leaked once, at most [`INTERN_MAX`] of them. Only start-up errors (file
/// paths, type names) use it.
pub(crate) fn intern(s: &str) -> &'static str {
    static TABLE: std::sync::Mutex<Vec<&'static str>> = std::sync::Mutex::new(Vec::new());
    let Ok(mut t) = TABLE.lock() else {
        return "(name not kept)";
    };
    if let Some(k) = t.iter().find(|k| **k == s) {
        return k;
    }
    if t.len() >= INTERN_MAX {
        return "(name not kept: too many distinct names)";
    }
    let k: &'static str = Box::leak(s.to_owned().into_boxed_str());
    t.push(k);
    k
}
