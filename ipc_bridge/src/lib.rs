//! # vcc-ipc
//!
//! Zero-copy inter-process messages of vcc-servo over [iceoryx2] **0.9.3** (pinned; the Python
//! side pins `iceoryx2==0.9.3`; `README.md` gives the reason): the controller is one process
//! among several (perception publishing marker features, a robot driver publishing joint states
//! and taking commands, simulators, recorders).
//!
//! * [`msgs`]: the `#[repr(C)]` payloads with versioned type names, mirrored byte for byte by
//!   `include/vcc_msgs.h` (C/C++) and `python/vcc_msgs.py` (ctypes).
//! * [`services`]: service names and domains; [`qos`]: the one QoS table every process uses.
//! * [`ports`]: typed services, publishers and subscribers; [`node`]: node creation with
//!   dead-node clean-up and SIGINT/SIGTERM handling, node listing.
//! * [`validate`]: every received message is checked and turned into a typed [`IpcError`],
//!   never a panic; [`reject`] groups the errors into causes and counts them per input.
//! * [`clock`]: `CLOCK_MONOTONIC` nanoseconds, the time base of every message.
//! * [`files`]: the domain's iceoryx2 files, checked before node creation and service opening
//!   (empty, half-created or foreign files are reported by name, never waited on).
//! * [`lease`]: one controller per robot: session ids and the command lease a robot driver
//!   checks for every `JointCommand`.
//!
//! Every service a process opens is verified against the one QoS definition
//! ([`ports::Topic::open`]); node creation is bounded in time ([`node::create_node`]).
//!
//! Units and frames follow docs/method.md §1 (m, rad, s, px; frame 0 unless stated).
//!
//! [iceoryx2]: https://docs.rs/iceoryx2/0.9.3
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

pub mod clock;
pub mod error;
pub mod files;
pub mod lease;
pub mod msgs;
pub mod node;
pub mod ports;
pub mod qos;
pub mod reject;
pub mod services;
pub mod validate;

pub use error::{Image, IpcError, Result};
pub use msgs::Message;
pub use node::{IpcNode, create_node};
pub use ports::{Publisher, Received, Subscriber, Topic};
pub use qos::Qos;
pub use services::{Domain, ServiceKind};
pub use validate::{Validate, Validator};

/// Re-export of the pinned iceoryx2, for callers that need its types (log levels, configs).
pub use iceoryx2;
