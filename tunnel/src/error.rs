//! The one error type of vcc-tunnel.

use vcc_ipc::ServiceKind;

/// What went wrong in vcc-tunnel.
#[derive(Debug, thiserror::Error)]
pub enum TunnelError {
    /// The tunnel configuration file could not be read.
    #[error("{path}: {source}")]
    ConfigRead {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The tunnel configuration is not valid TOML or has unknown keys.
    #[error("tunnel configuration: {0}")]
    ConfigSyntax(#[from] toml::de::Error),
    /// A value of the tunnel configuration is not acceptable.
    #[error("tunnel configuration: `{key}`: {reason}")]
    ConfigValue {
        /// The dotted key.
        key: String,
        /// Why it is refused.
        reason: String,
    },
    /// The chosen end is not in the configuration.
    #[error("no end `{0}` in the tunnel configuration (its [ends.NAME] tables)")]
    UnknownEnd(String),
    /// The Zenoh configuration of an end could not be built or loaded.
    #[error("zenoh configuration of end `{end}`: {reason}")]
    ZenohConfig {
        /// The end.
        end: String,
        /// Zenoh's message.
        reason: String,
    },
    /// iceoryx2's Zenoh backend could not open its session.
    #[error("zenoh backend: {0}")]
    Backend(String),
    /// A relay (the Zenoh publisher and subscriber of one service) could not be created.
    #[error("zenoh relay of {service}: {reason}")]
    Relay {
        /// The service.
        service: ServiceKind,
        /// The backend's reason.
        reason: String,
    },
    /// A vcc-ipc operation failed (node, service, port).
    #[error(transparent)]
    Ipc(#[from] vcc_ipc::IpcError),
    /// The static configuration of a service just opened could not be read back.
    #[error("service details of {service}: {reason}")]
    ServiceDetails {
        /// The service.
        service: ServiceKind,
        /// iceoryx2's reason.
        reason: String,
    },
    /// An iceoryx2 port of the tunnel could not be created.
    #[error("iceoryx2 {what} of {service}: {reason}")]
    Port {
        /// `service`, `publisher` or `subscriber`.
        what: &'static str,
        /// The service.
        service: ServiceKind,
        /// iceoryx2's reason.
        reason: String,
    },
    /// Forwarding a sample failed (iceoryx2 receive/send or Zenoh put).
    #[error("forwarding {service}: {reason}")]
    Forward {
        /// The service.
        service: ServiceKind,
        /// The reason.
        reason: String,
    },
    /// SIGINT/SIGTERM: the caller exits normally.
    #[error("termination requested")]
    Terminated,
    /// Other I/O (the measurement's child processes, files).
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// Result of vcc-tunnel.
pub type Result<T> = core::result::Result<T, TunnelError>;
