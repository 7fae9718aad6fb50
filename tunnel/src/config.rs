//! The tunnel configuration: one TOML file read by both ends.
//!
//! ```toml
//! clock = "shared"            # shared | arrival (see crate::clock)
//! poll_us = 100               # µs between polls of the local subscribers and the Zenoh relays
//! wire_domain = "vcc"         # the service names on the wire (default `vcc`)
//!
//! [services]                  # service key = the end whose local process publishes it
//! stereo_features = "camera"
//! target = "camera"
//! controller_status = "controller"
//!
//! [ends.camera]               # exactly two ends
//! domain = "vcc"              # the vcc-ipc domain of this end (service names `vcc/...`)
//! listen = ["tcp/0.0.0.0:7447"]
//!
//! [ends.controller]
//! domain = "vcc"
//! connect = ["tcp/camera-host:7447"]
//! ```
//!
//! **Names on the wire.** iceoryx2's Zenoh backend keys a service by the hash of its name
//! (`iox2/publish_subscribe/<hash>`), so both ends must agree on the names. They are those of the
//! domain `wire_domain` (`vcc/camera/stereo_features`, ...); an end whose own domain has another
//! name (e.g. two domains on one machine, `cam` and `ctl`) carries its local
//! `cam/camera/stereo_features` under the wire name of `vcc/camera/stereo_features`.
//!
//! Per end: `listen` / `connect` (Zenoh endpoints, e.g. `tcp/192.168.1.20:7447`), or
//! `zenoh_config` (a Zenoh JSON5 configuration file, for TLS, QUIC, ...; relative to this file)
//! to which `listen`/`connect` are added; `domain` (default `vcc`) the end's vcc-ipc domain,
//! `iceoryx2_prefix` (optional) another iceoryx2 file prefix for it than the one its name
//! implies (processes started by the `vcc` tool always use the implied one). Zenoh's multicast
//! scouting is switched off: an end only talks to the endpoints written here.
//!
//! Services: the keys of [`vcc_ipc::ServiceKind::key`]. `joint_command` is refused unless
//! `allow_joint_command = true`: motion commands from another host bypass the command lease's
//! one-host assumptions and the tunnel adds latency the controller does not see.

use crate::clock::ClockMode;
use crate::error::{Result, TunnelError};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use vcc_ipc::{Domain, ServiceKind};

/// Default of `poll_us`, µs.
pub const DEFAULT_POLL_US: u64 = 100;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    #[serde(default)]
    clock: ClockMode,
    #[serde(default = "default_poll")]
    poll_us: u64,
    #[serde(default)]
    allow_joint_command: bool,
    #[serde(default = "default_domain")]
    wire_domain: String,
    services: BTreeMap<String, String>,
    ends: BTreeMap<String, RawEnd>,
}

fn default_poll() -> u64 {
    DEFAULT_POLL_US
}

fn default_domain() -> String {
    Domain::DEFAULT.to_owned()
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEnd {
    #[serde(default = "default_domain")]
    domain: String,
    #[serde(default)]
    iceoryx2_prefix: Option<String>,
    #[serde(default)]
    listen: Vec<String>,
    #[serde(default)]
    connect: Vec<String>,
    #[serde(default)]
    zenoh_config: Option<PathBuf>,
}

/// One end of the tunnel, validated.
#[derive(Debug, Clone)]
pub struct EndConfig {
    /// The end's name (its `[ends.NAME]` table).
    pub name: String,
    /// The vcc-ipc domain name.
    pub domain: String,
    /// Explicit iceoryx2 file prefix of the domain (`None`: the one the name implies).
    pub iceoryx2_prefix: Option<String>,
    /// Zenoh endpoints this end listens on.
    pub listen: Vec<String>,
    /// Zenoh endpoints this end connects to.
    pub connect: Vec<String>,
    /// A Zenoh configuration file (absolute, or relative to the working directory).
    pub zenoh_config: Option<PathBuf>,
}

impl EndConfig {
    /// The end's vcc-ipc domain.
    pub fn domain(&self) -> Result<Domain> {
        let d = match &self.iceoryx2_prefix {
            Some(p) => Domain::with_prefix(&self.domain, p),
            None => Domain::new(&self.domain),
        };
        d.map_err(|e| TunnelError::ConfigValue {
            key: format!("ends.{}.domain", self.name),
            reason: e.to_string(),
        })
    }

    /// The Zenoh configuration of the end: `zenoh_config` (or Zenoh's defaults) in peer mode,
    /// multicast scouting off, plus `listen` and `connect`.
    pub fn zenoh(&self) -> Result<zenoh::Config> {
        let err = |reason: String| TunnelError::ZenohConfig {
            end: self.name.clone(),
            reason,
        };
        let mut c = match &self.zenoh_config {
            Some(p) => {
                zenoh::Config::from_file(p).map_err(|e| err(format!("{}: {e}", p.display())))?
            }
            None => zenoh::Config::default(),
        };
        let json = |v: &[String]| serde_json::to_string(v).map_err(|e| err(e.to_string()));
        if self.zenoh_config.is_none() {
            c.insert_json5("mode", "\"peer\"")
                .map_err(|e| err(e.to_string()))?;
        }
        c.insert_json5("scouting/multicast/enabled", "false")
            .map_err(|e| err(e.to_string()))?;
        if !self.listen.is_empty() {
            c.insert_json5("listen/endpoints", &json(&self.listen)?)
                .map_err(|e| err(format!("listen: {e}")))?;
        }
        if !self.connect.is_empty() {
            c.insert_json5("connect/endpoints", &json(&self.connect)?)
                .map_err(|e| err(format!("connect: {e}")))?;
        }
        Ok(c)
    }
}

/// The tunnel configuration (module docs), validated.
#[derive(Debug, Clone)]
pub struct TunnelConfig {
    /// How capture times are carried across (crate::clock).
    pub clock: ClockMode,
    /// Poll period of an end, µs.
    pub poll_us: u64,
    /// The domain whose service names travel on the wire (module docs).
    pub wire_domain: String,
    /// The tunneled services and the end that produces each.
    pub services: Vec<(ServiceKind, String)>,
    /// The two ends.
    pub ends: Vec<EndConfig>,
}

/// The services one end forwards.
#[derive(Debug, Clone)]
pub struct EndPlan {
    /// The end.
    pub end: EndConfig,
    /// Produced here: local subscriber -> Zenoh.
    pub outbound: Vec<ServiceKind>,
    /// Produced at the other end: Zenoh -> local publisher (this end is their producer here).
    pub inbound: Vec<ServiceKind>,
}

fn value(key: impl Into<String>, reason: impl Into<String>) -> TunnelError {
    TunnelError::ConfigValue {
        key: key.into(),
        reason: reason.into(),
    }
}

impl TunnelConfig {
    /// Parses and validates a configuration; relative `zenoh_config` paths are resolved
    /// against `dir`.
    pub fn from_toml(text: &str, dir: &Path) -> Result<Self> {
        let raw: RawConfig = toml::from_str(text)?;
        if !(1..=100_000).contains(&raw.poll_us) {
            return Err(value(
                "poll_us",
                format!("1..=100000 µs, got {}", raw.poll_us),
            ));
        }
        Domain::new(&raw.wire_domain).map_err(|e| value("wire_domain", e.to_string()))?;
        if raw.ends.len() != 2 {
            return Err(value(
                "ends",
                format!("exactly two [ends.NAME] tables, got {}", raw.ends.len()),
            ));
        }
        let mut ends = Vec::new();
        for (name, e) in raw.ends {
            if e.listen.is_empty() && e.connect.is_empty() && e.zenoh_config.is_none() {
                return Err(value(
                    format!("ends.{name}"),
                    "needs `listen`, `connect` or `zenoh_config` (multicast scouting is off)",
                ));
            }
            let end = EndConfig {
                zenoh_config: e.zenoh_config.map(|p| dir.join(p)),
                name,
                domain: e.domain,
                iceoryx2_prefix: e.iceoryx2_prefix,
                listen: e.listen,
                connect: e.connect,
            };
            end.domain()?;
            ends.push(end);
        }
        let prefix = |e: &EndConfig| {
            e.iceoryx2_prefix
                .clone()
                .or_else(|| Domain::file_prefix_of(&e.domain))
        };
        let local = |e: &EndConfig| {
            e.listen
                .iter()
                .chain(&e.connect)
                .all(|x| x.contains("127.0.0.1") || x.contains("localhost"))
        };
        if let [a, b] = ends.as_slice()
            && a.domain == b.domain
            && prefix(a) == prefix(b)
            && local(a)
            && local(b)
        {
            return Err(value(
                "ends",
                "both ends use the same domain and iceoryx2 prefix on this machine: give them \
                 different `domain`s (the tunnel would feed its own shared memory)",
            ));
        }
        if raw.services.is_empty() {
            return Err(value("services", "no service to tunnel"));
        }
        let mut services = Vec::new();
        for (key, producer) in raw.services {
            let kind = ServiceKind::from_key(&key).ok_or_else(|| {
                value(
                    format!("services.{key}"),
                    format!(
                        "unknown service, expected one of: {}",
                        ServiceKind::ALL.map(ServiceKind::key).join(", ")
                    ),
                )
            })?;
            if kind == ServiceKind::JointCommand && !raw.allow_joint_command {
                return Err(value(
                    format!("services.{key}"),
                    "joint commands are not tunneled unless `allow_joint_command = true`",
                ));
            }
            if !ends.iter().any(|e| e.name == producer) {
                return Err(value(
                    format!("services.{key}"),
                    format!("`{producer}` is not one of the ends"),
                ));
            }
            services.push((kind, producer));
        }
        Ok(Self {
            clock: raw.clock,
            poll_us: raw.poll_us,
            wire_domain: raw.wire_domain,
            services,
            ends,
        })
    }

    /// Reads and validates a configuration file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| TunnelError::ConfigRead {
            path: path.display().to_string(),
            source,
        })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::from_toml(&text, dir)
    }

    /// What end `name` forwards.
    pub fn plan(&self, name: &str) -> Result<EndPlan> {
        let end = self
            .ends
            .iter()
            .find(|e| e.name == name)
            .cloned()
            .ok_or_else(|| TunnelError::UnknownEnd(name.to_owned()))?;
        let (mut outbound, mut inbound) = (Vec::new(), Vec::new());
        for (kind, producer) in &self.services {
            if *producer == end.name {
                outbound.push(*kind);
            } else {
                inbound.push(*kind);
            }
        }
        Ok(EndPlan {
            end,
            outbound,
            inbound,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = r#"
        [services]
        stereo_features = "camera"
        controller_status = "controller"
        [ends.camera]
        iceoryx2_prefix = "vcctesta_"
        listen = ["tcp/127.0.0.1:7447"]
        [ends.controller]
        connect = ["tcp/127.0.0.1:7447"]
    "#;

    #[test]
    fn plans_split_the_services_by_producer() {
        let c = TunnelConfig::from_toml(OK, Path::new(".")).unwrap();
        let cam = c.plan("camera").unwrap();
        assert_eq!(cam.outbound, vec![ServiceKind::StereoFeatures]);
        assert_eq!(cam.inbound, vec![ServiceKind::ControllerStatus]);
        let ctl = c.plan("controller").unwrap();
        assert_eq!(ctl.outbound, vec![ServiceKind::ControllerStatus]);
        assert_eq!(ctl.inbound, vec![ServiceKind::StereoFeatures]);
        assert!(matches!(c.plan("x"), Err(TunnelError::UnknownEnd(_))));
        assert_eq!(cam.end.iceoryx2_prefix.as_deref(), Some("vcctesta_"));
        assert!(cam.end.domain().is_ok());
        let z = ctl.end.zenoh().unwrap();
        assert!(
            z.get_json("connect/endpoints")
                .unwrap()
                .contains("127.0.0.1:7447")
        );
        assert_eq!(z.get_json("scouting/multicast/enabled").unwrap(), "false");
    }

    fn err_key(text: &str) -> String {
        match TunnelConfig::from_toml(text, Path::new(".")) {
            Err(TunnelError::ConfigValue { key, .. }) => key,
            other => panic!("expected a value error, got {other:?}"),
        }
    }

    #[test]
    fn refuses_joint_commands_unknown_services_and_bad_ends() {
        let jc = OK.replace(
            "stereo_features = \"camera\"",
            "joint_command = \"controller\"",
        );
        assert_eq!(err_key(&jc), "services.joint_command");
        let allowed = format!("allow_joint_command = true\n{jc}");
        assert!(TunnelConfig::from_toml(&allowed, Path::new(".")).is_ok());
        assert_eq!(
            err_key(&OK.replace("stereo_features", "images")),
            "services.images"
        );
        assert_eq!(
            err_key(&OK.replace(
                "= \"controller\"\n        [ends",
                "= \"robot\"\n        [ends"
            )),
            "services.controller_status"
        );
        // Same domain and prefix on loopback: the tunnel would loop into itself.
        assert_eq!(
            err_key(&OK.replace("iceoryx2_prefix = \"vcctesta_\"", "")),
            "ends"
        );
        assert_eq!(
            err_key(&OK.replace(
                "iceoryx2_prefix = \"vcctesta_\"",
                "iceoryx2_prefix = \"vcc_\""
            )),
            "ends.camera.domain"
        );
        assert_eq!(err_key(&format!("poll_us = 0\n{OK}")), "poll_us");
        assert_eq!(
            err_key(&format!("wire_domain = \"a_b\"\n{OK}")),
            "wire_domain"
        );
        let unknown = format!("{OK}\nfoo = 1\n");
        assert!(matches!(
            TunnelConfig::from_toml(&unknown, Path::new(".")),
            Err(TunnelError::ConfigSyntax(_))
        ));
    }

    #[test]
    fn the_shipped_configurations_load() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        let l = TunnelConfig::load(&root.join("tunnel-loopback.toml")).unwrap();
        assert_eq!(l.clock, ClockMode::Shared);
        assert_eq!(l.wire_domain, "vcc");
        let cam = l.plan("camera").unwrap();
        assert_eq!(cam.outbound.len(), 2);
        assert_ne!(cam.end.domain, l.plan("controller").unwrap().end.domain);
        let t = TunnelConfig::load(&root.join("tunnel-two-hosts.toml")).unwrap();
        assert_eq!(t.clock, ClockMode::Arrival);
        assert!(
            t.services
                .iter()
                .all(|(k, _)| *k != ServiceKind::JointCommand)
        );
    }
}
