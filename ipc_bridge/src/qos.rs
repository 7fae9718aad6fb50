//! The one QoS definition of every service, used by every process (Rust here, C in
//! `include/vcc_msgs.h`, Python in `python/vcc_msgs.py`; `tests/layout.rs` checks that all three
//! agree).
//!
//! iceoryx2 semantics (0.9.3): the settings of the process that **creates** a service define it;
//! an opener's settings are minimums and the overflow flag must match exactly. Every process calls
//! `open_or_create` with the values below, so whoever comes first, the service is the same.
//!
//! Choices:
//! * **Safe overflow everywhere**: the newest sample overwrites the oldest in a full subscriber
//!   buffer, so a publisher never blocks on a slow or dead subscriber (a real-time publisher
//!   must not). Loss shows up as a `seq` gap at the consumer.
//! * **History 1** for state-like streams (a late joiner gets the last sample at once; its age
//!   is checked like any other), **0 for joint commands** (a robot driver that starts must not
//!   act on a command computed for an earlier run).
//! * **One publisher per input service**: a second live producer of the same input is a
//!   configuration error and fails at start-up ([`crate::IpcError::PublisherCreate`]). A dead
//!   producer's slot is freed by the dead-node clean-up every process runs on start.
//! * **Four publishers for joint commands**: a restarted controller must be able to connect
//!   while another process holds a slot (a crashed controller's until the clean-up, a second
//!   controller, a rogue producer); which publisher's commands the robot applies is decided by
//!   the command lease ([`crate::lease`]), not by the slot count.
//!
//! **Verified on open.** iceoryx2 takes an opener's settings as minimums, so a process that
//! created a service first with, say, `max_publishers = 4` would be accepted by everyone.
//! [`crate::ports::Topic::open`] therefore compares the opened service's static configuration
//! with [`Qos::of`] (every setting of [`Qos::service_settings`], plus the payload type name,
//! size and alignment) and refuses a service that differs
//! ([`crate::IpcError::QosMismatch`], naming the service and the setting).
//! * Buffers: a consumer that drains every cycle needs 1; the maxima leave room for a
//!   subscriber that polls slowly (a printing listener, a test) without loss.

use crate::services::ServiceKind;

/// QoS of one publish-subscribe service (iceoryx2 service and port settings).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Qos {
    /// `enable_safe_overflow`: a full subscriber buffer drops its oldest sample.
    pub safe_overflow: bool,
    /// `history_size`: samples a late-joining subscriber receives at connection.
    pub history_size: usize,
    /// `subscriber_max_buffer_size`: the largest buffer a subscriber may request (and the
    /// default one).
    pub subscriber_max_buffer_size: usize,
    /// `subscriber_max_borrowed_samples`: samples a subscriber may hold at once.
    pub subscriber_max_borrowed_samples: usize,
    /// `max_publishers`.
    pub max_publishers: usize,
    /// `max_subscribers`.
    pub max_subscribers: usize,
    /// `max_nodes`: nodes that may open the service.
    pub max_nodes: usize,
    /// `max_loaned_samples` of each publisher.
    pub publisher_max_loaned_samples: usize,
}

impl Qos {
    /// The common base: safe overflow, history 1, buffer 16, 2 borrowed, 1 publisher,
    /// 8 subscribers, 16 nodes, 2 loaned.
    pub const BASE: Qos = Qos {
        safe_overflow: true,
        history_size: 1,
        subscriber_max_buffer_size: 16,
        subscriber_max_borrowed_samples: 2,
        max_publishers: 1,
        max_subscribers: 8,
        max_nodes: 16,
        publisher_max_loaned_samples: 2,
    };

    /// The QoS of a service.
    pub const fn of(kind: ServiceKind) -> Qos {
        match kind {
            ServiceKind::StereoFeatures
            | ServiceKind::JointState
            | ServiceKind::MarkerPose
            | ServiceKind::TrueCorners => Self::BASE,
            ServiceKind::JointCommand => Qos {
                history_size: 0,
                subscriber_max_buffer_size: 4,
                max_publishers: 4,
                ..Self::BASE
            },
            ServiceKind::ControllerStatus => Qos {
                subscriber_max_buffer_size: 8,
                ..Self::BASE
            },
            ServiceKind::Target => Qos {
                subscriber_max_buffer_size: 4,
                ..Self::BASE
            },
            // 5.5 MB samples: the shared memory holds about
            // subscribers * (buffer + borrowed) + history + loaned samples, so keep it small
            // (4 * (2 + 1) + 0 + 2 = 14 samples, 77 MB). History 0: a late perception process
            // must not detect in an old frame.
            ServiceKind::StereoImages => Qos {
                history_size: 0,
                subscriber_max_buffer_size: 2,
                subscriber_max_borrowed_samples: 1,
                max_subscribers: 4,
                ..Self::BASE
            },
        }
    }

    /// The settings that define a service (all but the per-publisher loan count), as
    /// (iceoryx2 setting name, value) in the order they are verified; `safe_overflow` as 0/1.
    pub const fn service_settings(&self) -> [(&'static str, u64); 7] {
        [
            ("max_publishers", self.max_publishers as u64),
            ("max_subscribers", self.max_subscribers as u64),
            ("max_nodes", self.max_nodes as u64),
            ("history_size", self.history_size as u64),
            (
                "subscriber_max_buffer_size",
                self.subscriber_max_buffer_size as u64,
            ),
            (
                "subscriber_max_borrowed_samples",
                self.subscriber_max_borrowed_samples as u64,
            ),
            ("safe_overflow", self.safe_overflow as u64),
        ]
    }

    /// The first service setting in which `found` differs from `self`: (name, expected, found).
    pub fn first_difference(&self, found: &Qos) -> Option<(&'static str, u64, u64)> {
        self.service_settings()
            .into_iter()
            .zip(found.service_settings())
            .find(|((_, a), (_, b))| a != b)
            .map(|((name, a), (_, b))| (name, a, b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_service_setting_is_compared() {
        let q = Qos::of(ServiceKind::StereoFeatures);
        assert_eq!(q.first_difference(&q), None);
        let cases = [
            (
                "max_publishers",
                Qos {
                    max_publishers: 4,
                    ..q
                },
                1,
                4,
            ),
            (
                "max_subscribers",
                Qos {
                    max_subscribers: 9,
                    ..q
                },
                8,
                9,
            ),
            ("max_nodes", Qos { max_nodes: 20, ..q }, 16, 20),
            (
                "history_size",
                Qos {
                    history_size: 0,
                    ..q
                },
                1,
                0,
            ),
            (
                "subscriber_max_buffer_size",
                Qos {
                    subscriber_max_buffer_size: 2,
                    ..q
                },
                16,
                2,
            ),
            (
                "subscriber_max_borrowed_samples",
                Qos {
                    subscriber_max_borrowed_samples: 3,
                    ..q
                },
                2,
                3,
            ),
            (
                "safe_overflow",
                Qos {
                    safe_overflow: false,
                    ..q
                },
                1,
                0,
            ),
        ];
        for (name, found, a, b) in cases {
            assert_eq!(q.first_difference(&found), Some((name, a, b)), "{name}");
        }
        // The loan count is a publisher setting, not the service's.
        let loans = Qos {
            publisher_max_loaned_samples: 5,
            ..q
        };
        assert_eq!(q.first_difference(&loans), None);
    }

    #[test]
    fn only_joint_commands_allow_several_publishers() {
        for k in ServiceKind::ALL {
            let want = if k == ServiceKind::JointCommand { 4 } else { 1 };
            assert_eq!(Qos::of(k).max_publishers, want, "{k}");
        }
    }
}
