//! Why received samples were rejected: [`RejectCause`] groups the validation errors of
//! [`crate::validate`] into the few causes an operator acts on, and [`RejectCounts`] counts them
//! per input without allocating (one `u64` per cause).
//!
//! A consumer that only counted "rejected" could not tell a camera that sends NaN from a
//! controller that reads its inputs too late: the first is the producer's bug, the second a
//! scheduling problem of the consumer's machine.

use crate::error::IpcError;

/// The cause of a rejected sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RejectCause {
    /// A NaN or infinite value ([`IpcError::NonFinite`]).
    NonFinite,
    /// A value outside its physical or image limit, or a matrix that is not a rotation
    /// ([`IpcError::OutOfRange`], [`IpcError::PixelOutsideImage`], [`IpcError::NotARotation`]).
    OutOfRange,
    /// Older than the input's age limit when it was read ([`IpcError::Stale`]): the producer was
    /// late, or the consumer did not run for longer than the limit.
    Stale,
    /// Timestamps that cannot be true ([`IpcError::TimestampInFuture`],
    /// [`IpcError::PublishedBeforeCapture`]).
    Timestamp,
    /// `seq` went back within one publisher ([`IpcError::SequenceNotIncreasing`]). Carries
    /// nothing new: a consumer treats it as a missing sample, not as a bad one
    /// ([`RejectCause::is_repeat`]).
    Sequence,
    /// The same `seq` again from the same publisher ([`IpcError::DuplicateSequence`]): a
    /// duplicated sample, treated as a missing one ([`RejectCause::is_repeat`]).
    Duplicate,
    /// The two images of a stereo frame do not fit the rig's geometry: off the epipolar
    /// constraint, triangulating behind a camera or at infinity, or identical
    /// ([`IpcError::EpipolarMismatch`], [`IpcError::DepthImplausible`],
    /// [`IpcError::IdenticalImages`]). Left and right swapped, the same image twice, the wrong
    /// rig, or corners matched to the wrong corners.
    StereoMismatch,
    /// A malformed message: counts, masks, enumeration values or fault bits that mean nothing
    /// ([`IpcError::PointCountExceedsCapacity`], [`IpcError::ValidityMaskOutOfRange`],
    /// [`IpcError::JointCountOutOfRange`], [`IpcError::JointCountMismatch`],
    /// [`IpcError::UnusedJointNotZero`], [`IpcError::UnknownValue`],
    /// [`IpcError::UnknownFaultBits`]).
    Malformed,
    /// A valid message the consumer cannot use: a needed point is missing
    /// ([`IpcError::PointMissing`]), a pixel cannot be undistorted
    /// ([`IpcError::NotUndistortable`]) or, reported by the consumer itself, the model rejected
    /// it (e.g. a marker corner behind a camera or beyond the virtual focal plane).
    Unusable,
    /// Any other error (transport errors do not reach validation; counted for completeness).
    Other,
}

impl RejectCause {
    /// All causes, index order.
    pub const ALL: [RejectCause; 10] = [
        RejectCause::NonFinite,
        RejectCause::OutOfRange,
        RejectCause::Stale,
        RejectCause::Timestamp,
        RejectCause::Sequence,
        RejectCause::Duplicate,
        RejectCause::StereoMismatch,
        RejectCause::Malformed,
        RejectCause::Unusable,
        RejectCause::Other,
    ];

    /// The cause of a validation error.
    pub const fn of(e: &IpcError) -> Self {
        match e {
            IpcError::NonFinite { .. } => Self::NonFinite,
            IpcError::OutOfRange { .. }
            | IpcError::PixelOutsideImage { .. }
            | IpcError::NotARotation { .. } => Self::OutOfRange,
            IpcError::Stale { .. } => Self::Stale,
            IpcError::TimestampInFuture { .. } | IpcError::PublishedBeforeCapture { .. } => {
                Self::Timestamp
            }
            IpcError::SequenceNotIncreasing { .. } => Self::Sequence,
            IpcError::DuplicateSequence { .. } => Self::Duplicate,
            IpcError::EpipolarMismatch { .. }
            | IpcError::DepthImplausible { .. }
            | IpcError::IdenticalImages => Self::StereoMismatch,
            IpcError::PointCountExceedsCapacity { .. }
            | IpcError::JointCountOutOfRange { .. }
            | IpcError::JointCountMismatch { .. }
            | IpcError::UnusedJointNotZero { .. }
            | IpcError::ValidityMaskOutOfRange { .. }
            | IpcError::UnknownValue { .. }
            | IpcError::UnknownFaultBits { .. } => Self::Malformed,
            IpcError::PointMissing { .. } | IpcError::NotUndistortable { .. } => Self::Unusable,
            _ => Self::Other,
        }
    }

    /// Whether the sample only repeats what the stream already delivered (a duplicate, or a
    /// sequence number that went back): it carries nothing new, so it is not a bad input for
    /// the safety machine. Only the absence of new valid samples (staleness) counts.
    pub const fn is_repeat(self) -> bool {
        matches!(self, Self::Sequence | Self::Duplicate)
    }

    /// Index into [`RejectCause::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Snake-case name, as printed in summaries.
    pub const fn name(self) -> &'static str {
        match self {
            Self::NonFinite => "non_finite",
            Self::OutOfRange => "out_of_range",
            Self::Stale => "stale",
            Self::Timestamp => "timestamp",
            Self::Sequence => "sequence",
            Self::Duplicate => "duplicate",
            Self::StereoMismatch => "stereo_mismatch",
            Self::Malformed => "malformed",
            Self::Unusable => "unusable",
            Self::Other => "other",
        }
    }
}

/// Rejections of one input, by cause.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RejectCounts([u64; RejectCause::ALL.len()]);

impl RejectCounts {
    /// Counts one rejection.
    pub fn add(&mut self, cause: RejectCause) {
        if let Some(n) = self.0.get_mut(cause.index()) {
            *n = n.saturating_add(1);
        }
    }

    /// Counts the rejection of a validation error.
    pub fn add_error(&mut self, e: &IpcError) {
        self.add(RejectCause::of(e));
    }

    /// Rejections of one cause.
    pub fn get(&self, cause: RejectCause) -> u64 {
        self.0.get(cause.index()).copied().unwrap_or(0)
    }

    /// All rejections.
    pub fn total(&self) -> u64 {
        self.0.iter().fold(0u64, |a, n| a.saturating_add(*n))
    }

    /// The causes seen, with their counts, index order.
    pub fn nonzero(&self) -> impl Iterator<Item = (RejectCause, u64)> + '_ {
        RejectCause::ALL
            .iter()
            .map(|c| (*c, self.get(*c)))
            .filter(|(_, n)| *n > 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::validate::{Freshness, JointStateRules, Validate};

    #[test]
    fn indices_follow_all() {
        for (i, c) in RejectCause::ALL.iter().enumerate() {
            assert_eq!(c.index(), i);
            // Names are unique (the summaries print them).
            for d in &RejectCause::ALL[..i] {
                assert_ne!(c.name(), d.name());
            }
        }
    }

    #[test]
    fn validation_errors_map_to_their_causes() {
        let rules = JointStateRules::UR5;
        let now = 1_000_000_000_000;
        let mut js = crate::msgs::JointState {
            t_ns: now,
            joints: 6,
            ..Default::default()
        };
        assert!(js.check(&rules, now).is_ok());
        let cause = |js: &crate::msgs::JointState| {
            RejectCause::of(&js.check(&rules, now).expect_err("rejected"))
        };
        js.q[3] = f64::NAN;
        assert_eq!(cause(&js), RejectCause::NonFinite);
        js.q[3] = 0.0;
        js.joints = 7;
        assert_eq!(cause(&js), RejectCause::Malformed);
        js.joints = 6;
        js.tau[6] = 1.0;
        assert_eq!(cause(&js), RejectCause::Malformed);
        js.tau[6] = 0.0;
        js.q[3] = 10.0;
        assert_eq!(cause(&js), RejectCause::OutOfRange);
        js.q[3] = 0.0;
        js.t_ns = now - rules.freshness.max_age_ns - 1;
        assert_eq!(cause(&js), RejectCause::Stale);
        js.t_ns = now + 2 * Freshness::DEFAULT_FUTURE_NS;
        assert_eq!(cause(&js), RejectCause::Timestamp);
        assert_eq!(
            RejectCause::of(&IpcError::SequenceNotIncreasing { last: 3, got: 3 }),
            RejectCause::Sequence
        );
        assert_eq!(
            RejectCause::of(&IpcError::DuplicateSequence { seq: 3 }),
            RejectCause::Duplicate
        );
        assert_eq!(
            RejectCause::of(&IpcError::EpipolarMismatch {
                index: 0,
                distance_px: 40.0,
                limit_px: 3.0
            }),
            RejectCause::StereoMismatch
        );
        assert_eq!(
            RejectCause::of(&IpcError::DepthImplausible {
                index: 1,
                image: crate::Image::Right,
                depth_m: -1.0,
                max_depth_m: 10.0
            }),
            RejectCause::StereoMismatch
        );
        assert!(RejectCause::Duplicate.is_repeat() && RejectCause::Sequence.is_repeat());
        assert!(!RejectCause::StereoMismatch.is_repeat() && !RejectCause::Stale.is_repeat());
        assert_eq!(
            RejectCause::of(&IpcError::PointMissing { index: 2 }),
            RejectCause::Unusable
        );
        assert_eq!(
            RejectCause::of(&IpcError::UnknownFaultBits { bits: 1 << 31 }),
            RejectCause::Malformed
        );
    }

    #[test]
    fn counts_add_up() {
        let mut c = RejectCounts::default();
        c.add(RejectCause::Stale);
        c.add(RejectCause::Stale);
        c.add_error(&IpcError::NonFinite {
            field: "q",
            index: 0,
        });
        assert_eq!(c.get(RejectCause::Stale), 2);
        assert_eq!(c.get(RejectCause::NonFinite), 1);
        assert_eq!(c.total(), 3);
        let seen: Vec<_> = c.nonzero().collect();
        assert_eq!(
            seen,
            vec![(RejectCause::NonFinite, 1), (RejectCause::Stale, 2)]
        );
    }
}
