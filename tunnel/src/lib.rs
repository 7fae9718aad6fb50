//! # vcc-tunnel
//!
//! The chosen vcc-servo services between two iceoryx2 domains — typically two hosts, the
//! perception computer and the real-time PC — over [Zenoh], with iceoryx2 0.9.3's Zenoh tunnel
//! backend (`iceoryx2-integrations-zenoh-tunnel-backend`) as the transport. Publish-subscribe
//! only; `JointCommand` only if the configuration asks for it.
//!
//! * [`config`]: the one TOML file both ends read (endpoints, services and their producers).
//! * [`end`]: one end (a process: `vcc-tunnel run --config FILE --end NAME`).
//! * [`clock`]: capture times across hosts (shared clock, or re-stamped on arrival).
//! * [`bench`]: one-way latency through the tunnel beside local shared memory, loss, CPU.
//!
//! [Zenoh]: https://zenoh.io
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

pub mod bench;
pub mod clock;
pub mod config;
pub mod end;
pub mod error;

pub use config::TunnelConfig;
pub use end::End;
pub use error::{Result, TunnelError};
