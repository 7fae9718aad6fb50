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
//! * **One publisher per service**: a second live producer of the same input is a configuration
//!   error and fails at start-up ([`crate::IpcError::PublisherCreate`]). A dead producer's slot
//!   is freed by the dead-node clean-up every process runs on start.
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
            ServiceKind::StereoFeatures | ServiceKind::JointState | ServiceKind::MarkerPose => {
                Self::BASE
            }
            ServiceKind::JointCommand => Qos {
                history_size: 0,
                subscriber_max_buffer_size: 4,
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
        }
    }
}
