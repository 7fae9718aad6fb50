//! Service names and the domain they live in.
//!
//! A **domain** is a name (default `vcc`) that separates independent deployments (or tests) on
//! one machine. It selects both
//! * the service names: `<domain>/<suffix>`, e.g. `vcc/camera/stereo_features`, and
//! * iceoryx2's file prefix (`global.prefix`): `iox2_` (iceoryx2's default, so the standard
//!   tooling sees the deployment) for the default domain, `vcc_<domain>_` for any other. Nodes,
//!   dead-node clean-up and shared memory of different domains therefore never touch each other.
//!
//! Domain names are 1 to 48 characters of `[A-Za-z0-9-]`; without `_` no domain's prefix can be
//! a prefix of another's (iceoryx2 lists nodes by file prefix).

use crate::error::{IpcError, Result};
use crate::qos::Qos;
use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, SemanticString, ServiceName};

/// The services of vcc-servo.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ServiceKind {
    /// [`crate::msgs::StereoFeatures`] from the perception process (or `vcc sim-camera`).
    StereoFeatures,
    /// [`crate::msgs::JointState`] from the robot driver (or `vcc sim-robot`).
    JointState,
    /// [`crate::msgs::JointCommand`] from the controller to the robot driver.
    JointCommand,
    /// [`crate::msgs::ControllerStatus`] from the controller.
    ControllerStatus,
    /// [`crate::msgs::Target`] to the controller.
    Target,
    /// [`crate::msgs::MarkerPose`], simulation only: the true marker pose from `vcc sim-robot`.
    MarkerPose,
    /// [`crate::msgs::StereoImages`] from a camera driver (or `vcc sim-camera --render`) to the
    /// perception process.
    StereoImages,
    /// [`crate::msgs::TrueCorners`], simulation only: the true corner pixels of the markers
    /// `vcc sim-camera --render` drew (for scoring a detector).
    TrueCorners,
}

impl ServiceKind {
    /// All services.
    pub const ALL: [ServiceKind; 8] = [
        Self::StereoFeatures,
        Self::JointState,
        Self::JointCommand,
        Self::ControllerStatus,
        Self::Target,
        Self::MarkerPose,
        Self::StereoImages,
        Self::TrueCorners,
    ];

    /// Short key (`stereo_features`, ...), used on the command line and in layout dumps.
    pub const fn key(self) -> &'static str {
        match self {
            Self::StereoFeatures => "stereo_features",
            Self::JointState => "joint_state",
            Self::JointCommand => "joint_command",
            Self::ControllerStatus => "controller_status",
            Self::Target => "target",
            Self::MarkerPose => "marker_pose",
            Self::StereoImages => "stereo_images",
            Self::TrueCorners => "true_corners",
        }
    }

    /// The service name below the domain.
    pub const fn suffix(self) -> &'static str {
        match self {
            Self::StereoFeatures => "camera/stereo_features",
            Self::JointState => "robot/joint_state",
            Self::JointCommand => "robot/joint_command",
            Self::ControllerStatus => "controller/status",
            Self::Target => "controller/target",
            Self::MarkerPose => "sim/marker_pose",
            Self::StereoImages => "camera/stereo_images",
            Self::TrueCorners => "sim/true_corners",
        }
    }

    /// The iceoryx2 payload type name carried by the service.
    pub const fn type_name(self) -> &'static str {
        use crate::msgs::{self, Message};
        match self {
            Self::StereoFeatures => msgs::StereoFeatures::TYPE_NAME,
            Self::JointState => msgs::JointState::TYPE_NAME,
            Self::JointCommand => msgs::JointCommand::TYPE_NAME,
            Self::ControllerStatus => msgs::ControllerStatus::TYPE_NAME,
            Self::Target => msgs::Target::TYPE_NAME,
            Self::MarkerPose => msgs::MarkerPose::TYPE_NAME,
            Self::StereoImages => msgs::StereoImages::TYPE_NAME,
            Self::TrueCorners => msgs::TrueCorners::TYPE_NAME,
        }
    }

    /// The service's QoS.
    pub const fn qos(self) -> Qos {
        Qos::of(self)
    }

    /// The service with key `key`, if any.
    pub fn from_key(key: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.key() == key)
    }
}

impl core::fmt::Display for ServiceKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.suffix())
    }
}

/// A deployment domain: service-name prefix plus iceoryx2 configuration (module docs).
#[derive(Debug, Clone)]
pub struct Domain {
    name: String,
    config: Config,
}

impl Domain {
    /// The default domain's name.
    pub const DEFAULT: &'static str = "vcc";
    /// Longest domain name.
    pub const MAX_LEN: usize = 48;

    /// A domain, validated (see the module docs). The iceoryx2 configuration starts from
    /// iceoryx2's global one (its config file, if any) with the domain's file prefix.
    pub fn new(name: &str) -> Result<Self> {
        if name.is_empty() {
            return Err(IpcError::InvalidDomain { reason: "empty" });
        }
        if name.len() > Self::MAX_LEN {
            return Err(IpcError::InvalidDomain {
                reason: "longer than 48 characters",
            });
        }
        if !name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-') {
            return Err(IpcError::InvalidDomain {
                reason: "only A-Z, a-z, 0-9 and - are allowed",
            });
        }
        let mut config = Self::base_config();
        if let Some(prefix) = Self::file_prefix_of(name) {
            config.global.prefix =
                FileName::new(prefix.as_bytes()).map_err(IpcError::InvalidName)?;
        }
        Ok(Self {
            name: name.to_owned(),
            config,
        })
    }

    /// A domain `name` (validated as in [`Domain::new`]) with an explicit iceoryx2 file prefix
    /// instead of the one the name implies: the same service names in separate shared memory.
    /// Used by `vcc-tunnel` to bridge two domains of one machine whose services must carry the
    /// same names (the tunnel's wire keys derive from them). `prefix`: `[A-Za-z0-9]` ending in
    /// one `_`, at most 32 characters, not `vcc_`: it is then never a prefix of a vcc domain's
    /// prefix (`vcc_<name>_`) nor one of those a prefix of it.
    pub fn with_prefix(name: &str, prefix: &str) -> Result<Self> {
        let mut d = Self::new(name)?;
        let body = prefix.strip_suffix('_').unwrap_or("");
        if body.is_empty()
            || body == "vcc"
            || prefix.len() > 32
            || !body.bytes().all(|b| b.is_ascii_alphanumeric())
        {
            return Err(IpcError::InvalidDomain {
                reason: "iceoryx2 prefix: 1 to 31 of A-Z, a-z, 0-9 (not `vcc`) followed by one _",
            });
        }
        d.config.global.prefix = FileName::new(prefix.as_bytes()).map_err(IpcError::InvalidName)?;
        Ok(d)
    }

    /// The default domain `vcc` (iceoryx2's default configuration, see
    /// [`Domain::base_config`]).
    pub fn default_domain() -> Self {
        Self {
            name: Self::DEFAULT.to_owned(),
            config: Self::base_config(),
        }
    }

    /// The iceoryx2 configuration every domain starts from: iceoryx2's built-in defaults,
    /// explicitly (the same as the Python side's `iox2.config.default()`). iceoryx2's own config
    /// files (`config/iceoryx2.toml`, `~/.config/iceoryx2/iceoryx2.toml`,
    /// `/etc/iceoryx2/iceoryx2.toml`) are not read: the vcc processes of a domain must agree on
    /// it whatever their working directory, and iceoryx2's global lookup warns "No config file
    /// was loaded" on every start, which read as if vcc's own `--config` were ignored.
    pub fn base_config() -> Config {
        Config::default()
    }

    /// The iceoryx2 file prefix a domain name sets: `None` for `vcc` (iceoryx2's own, `iox2_`
    /// unless its config file says otherwise), `vcc_<name>_` for any other.
    pub fn file_prefix_of(name: &str) -> Option<String> {
        (name != Self::DEFAULT).then(|| format!("vcc_{name}_"))
    }

    /// The domain's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The iceoryx2 configuration of the domain (pass it to every node).
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The full service name string `<domain>/<suffix>`.
    pub fn service_name_string(&self, kind: ServiceKind) -> String {
        format!("{}/{}", self.name, kind.suffix())
    }

    /// The iceoryx2 service name of `kind` in this domain.
    pub fn service_name(&self, kind: ServiceKind) -> Result<ServiceName> {
        ServiceName::new(&self.service_name_string(kind)).map_err(IpcError::InvalidServiceName)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn with_prefix_keeps_the_names_and_changes_only_the_prefix() {
        let d = Domain::with_prefix("vcc", "vcccam_").unwrap();
        assert_eq!(d.name(), "vcc");
        assert_eq!(d.config().global.prefix.as_bytes(), b"vcccam_");
        assert_eq!(
            d.service_name_string(ServiceKind::StereoFeatures),
            "vcc/camera/stereo_features"
        );
        for bad in [
            "",
            "_",
            "vcc_",
            "a-b_",
            "abc",
            "a_b_",
            &format!("{}_", "x".repeat(32)),
        ] {
            assert!(
                matches!(
                    Domain::with_prefix("vcc", bad),
                    Err(IpcError::InvalidDomain { .. })
                ),
                "{bad:?}"
            );
        }
        assert!(Domain::with_prefix("a_b", "ok_").is_err());
    }
}
