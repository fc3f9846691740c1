//! The bridge's configuration (a TOML file, every key optional) and the Zenoh configuration made
//! from it: the session's mode and endpoints, and the access control that keeps setpoints to the
//! allow list. Each key is declared once here, with its default and its check; `config/zenoh.toml`
//! lists them all with their defaults (a test reads it back).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::payload::MessageFormat;

/// Why a configuration cannot be used; every message names the key or the file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{path}: {source}")]
    Parse { path: PathBuf, source: Box<toml::de::Error> },
    #[error("{key}: {problem}")]
    Invalid { key: &'static str, problem: String },
    #[error("the Zenoh configuration {path}: {detail}")]
    Zenoh { path: String, detail: String },
}

fn invalid(key: &'static str, problem: impl Into<String>) -> ConfigError {
    ConfigError::Invalid { key, problem: problem.into() }
}

/// `softfinger-zenoh`'s configuration.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    /// The fingerd instance to bridge; its keys are `softfinger/<instance>/…`.
    pub instance: String,
    /// How the bridge writes its messages: "json", or "ros2-string" (the JSON in a CDR
    /// `std_msgs/msg/String`, for ROS 2 through zenoh-bridge-ros2dds).
    pub message_format: MessageFormat,
    pub zenoh: ZenohSection,
    pub telemetry: TelemetrySection,
    pub commands: CommandsSection,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohSection {
    /// "peer", "router" or "client".
    pub mode: String,
    /// Endpoints the session listens on (`tcp/HOST:PORT`, `tls/HOST:PORT`).
    pub listen: Vec<String>,
    /// Endpoints the session connects to (a router, another peer).
    pub connect: Vec<String>,
    /// Finding peers by UDP multicast on the local network.
    pub multicast_scouting: bool,
    /// A Zenoh configuration file (JSON5) read first, for what this file does not set: TLS
    /// certificates, the user-password dictionary, timeouts. The keys above and the access
    /// control replace its own.
    pub config_file: Option<PathBuf>,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct TelemetrySection {
    /// Messages per second per finger (and for the loop's timing); the loop's samples between them
    /// are skipped.
    pub rate_hz: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct CommandsSection {
    /// Zenoh users (user-password authentication) allowed to publish setpoints.
    pub allow_usernames: Vec<String>,
    /// Common names of TLS client certificates allowed to publish setpoints.
    pub allow_cert_common_names: Vec<String>,
    /// Zenoh ids allowed to publish setpoints (a session chooses its own id: weak on its own).
    pub allow_zids: Vec<String>,
    /// The longest lease a remote setpoint may ask for, ms. Every remote angle or pressure must
    /// carry a lease of 1 to this, so that a remote client that goes silent (killed, or its
    /// network lost) loses its finger to the safe action within its lease.
    pub max_lease_ms: u32,
    /// Most remote clients served at once (each is a client of the daemon of its own).
    pub max_clients: usize,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            instance: softfinger_client::service::DEFAULT_INSTANCE.to_owned(),
            message_format: MessageFormat::Json,
            zenoh: ZenohSection::default(),
            telemetry: TelemetrySection::default(),
            commands: CommandsSection::default(),
        }
    }
}

impl Default for ZenohSection {
    fn default() -> Self {
        Self {
            mode: "peer".into(),
            listen: vec!["tcp/0.0.0.0:7447".into()],
            connect: Vec::new(),
            multicast_scouting: false,
            config_file: None,
        }
    }
}

impl Default for TelemetrySection {
    fn default() -> Self {
        Self { rate_hz: 50.0 }
    }
}

impl Default for CommandsSection {
    fn default() -> Self {
        Self {
            allow_usernames: Vec::new(),
            allow_cert_common_names: Vec::new(),
            allow_zids: Vec::new(),
            max_lease_ms: 1000,
            max_clients: 8,
        }
    }
}

/// Most telemetry messages per second per finger: the loop's own rate is the real bound, this
/// one keeps a typo from flooding a network.
pub const MAX_TELEMETRY_RATE_HZ: f64 = 1000.0;

impl BridgeConfig {
    /// Reads and checks `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: path.to_owned(), source })?;
        Self::parse(&text, path)
    }

    /// Parses and checks a configuration's text (`path` names it in errors).
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let config: Self =
            toml::from_str(text).map_err(|e| ConfigError::Parse { path: path.to_owned(), source: Box::new(e) })?;
        config.validate()?;
        Ok(config)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        softfinger_shared::iceoryx_config(&self.instance).map_err(|e| invalid("instance", e.to_string()))?;
        if !matches!(self.zenoh.mode.as_str(), "peer" | "router" | "client") {
            return Err(invalid(
                "zenoh.mode",
                format!("{:?} is not \"peer\", \"router\" or \"client\"", self.zenoh.mode),
            ));
        }
        if self.zenoh.mode == "client" && self.zenoh.connect.is_empty() {
            return Err(invalid("zenoh.connect", "a client session needs an endpoint to connect to"));
        }
        for (key, endpoints) in [("zenoh.listen", &self.zenoh.listen), ("zenoh.connect", &self.zenoh.connect)] {
            for endpoint in endpoints {
                endpoint
                    .parse::<zenoh::config::EndPoint>()
                    .map_err(|e| invalid(key, format!("{endpoint:?} is not a Zenoh endpoint: {e}")))?;
            }
        }
        let rate = self.telemetry.rate_hz;
        if !(rate > 0.0 && rate <= MAX_TELEMETRY_RATE_HZ) {
            return Err(invalid("telemetry.rate_hz", format!("{rate} is not in (0, {MAX_TELEMETRY_RATE_HZ}]")));
        }
        let commands = &self.commands;
        for (key, names) in [
            ("commands.allow_usernames", &commands.allow_usernames),
            ("commands.allow_cert_common_names", &commands.allow_cert_common_names),
        ] {
            if let Some(blank) = names.iter().find(|n| n.trim().is_empty()) {
                return Err(invalid(key, format!("{blank:?} is blank")));
            }
        }
        for zid in &commands.allow_zids {
            zid.parse::<zenoh::session::ZenohId>()
                .map_err(|e| invalid("commands.allow_zids", format!("{zid:?} is not a Zenoh id: {e}")))?;
        }
        if !(1..=60_000).contains(&commands.max_lease_ms) {
            return Err(invalid("commands.max_lease_ms", format!("{} is not in [1, 60000]", commands.max_lease_ms)));
        }
        if !(1..=16).contains(&commands.max_clients) {
            return Err(invalid("commands.max_clients", format!("{} is not in [1, 16]", commands.max_clients)));
        }
        Ok(())
    }

    /// Whether any remote client may publish setpoints.
    pub fn accepts_commands(&self) -> bool {
        let c = &self.commands;
        !(c.allow_usernames.is_empty() && c.allow_cert_common_names.is_empty() && c.allow_zids.is_empty())
    }

    /// The Zenoh configuration: the file's, then this configuration's keys and access control.
    pub fn zenoh_config(&self) -> Result<zenoh::Config, ConfigError> {
        let mut config = match &self.zenoh.config_file {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| ConfigError::Zenoh { path: path.display().to_string(), detail: e.to_string() })?,
            None => zenoh::Config::default(),
        };
        let settings = [
            ("mode", json!(self.zenoh.mode)),
            ("listen/endpoints", json!(self.zenoh.listen)),
            ("connect/endpoints", json!(self.zenoh.connect)),
            ("scouting/multicast/enabled", json!(self.zenoh.multicast_scouting)),
            ("access_control", self.access_control()),
        ];
        for (key, value) in settings {
            config
                .insert_json5(key, &value.to_string())
                .map_err(|e| ConfigError::Zenoh { path: format!("(the bridge's {key})"), detail: e.to_string() })?;
        }
        Ok(config)
    }

    /// Zenoh's access control for the bridge's session: everything is allowed but putting on the
    /// setpoint keys, which only the allow list's subjects may do. (A transport that matches
    /// several subjects is allowed when any of them allows; `anyone` matches every transport.)
    pub fn access_control(&self) -> serde_json::Value {
        let setpoints = format!("{}/**", keys::setpoint_prefix(&self.instance));
        let c = &self.commands;
        let mut subjects = vec![json!({ "id": "anyone" })];
        let mut allowed = Vec::new();
        for (id, property, values) in [
            ("allowed_usernames", "usernames", &c.allow_usernames),
            ("allowed_cert_common_names", "cert_common_names", &c.allow_cert_common_names),
            ("allowed_zids", "zids", &c.allow_zids),
        ] {
            if !values.is_empty() {
                subjects.push(json!({ "id": id, property: values }));
                allowed.push(id);
            }
        }
        let mut rules = vec![json!({
            "id": "no_setpoints", "messages": ["put", "delete"], "flows": ["ingress"],
            "permission": "deny", "key_exprs": [setpoints],
        })];
        let mut policies = vec![json!({ "rules": ["no_setpoints"], "subjects": ["anyone"] })];
        if !allowed.is_empty() {
            rules.push(json!({
                "id": "setpoints", "messages": ["put"], "flows": ["ingress"],
                "permission": "allow", "key_exprs": [setpoints],
            }));
            policies.push(json!({ "rules": ["setpoints"], "subjects": allowed }));
        }
        json!({
            "enabled": true, "default_permission": "allow",
            "rules": rules, "subjects": subjects, "policies": policies,
        })
    }
}

/// The bridge's key expressions, all under `softfinger/<instance>`.
pub mod keys {
    /// One finger's telemetry.
    pub fn telemetry(instance: &str, finger: &str) -> String {
        format!("softfinger/{instance}/telemetry/{finger}")
    }

    /// The loop's timing.
    pub fn loop_timing(instance: &str) -> String {
        format!("softfinger/{instance}/loop")
    }

    pub fn status(instance: &str) -> String {
        format!("softfinger/{instance}/status")
    }

    pub fn events(instance: &str) -> String {
        format!("softfinger/{instance}/events")
    }

    /// Setpoints come in on `<this>/<finger>`.
    pub fn setpoint_prefix(instance: &str) -> String {
        format!("softfinger/{instance}/setpoint")
    }

    /// Refusals of a remote client's commands.
    pub fn refused(instance: &str, client: &str) -> String {
        format!("softfinger/{instance}/refused/{client}")
    }

    /// The bridge's liveliness token: present while it runs.
    pub fn bridge(instance: &str) -> String {
        format!("softfinger/{instance}/bridge")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<BridgeConfig, ConfigError> {
        BridgeConfig::parse(text, Path::new("test.toml"))
    }

    #[test]
    fn the_shipped_file_lists_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/zenoh.toml");
        let shipped = BridgeConfig::load(&path).unwrap();
        assert_eq!(shipped, BridgeConfig::default());
        let text = std::fs::read_to_string(&path).unwrap();
        let defaults = toml::Table::try_from(BridgeConfig::default()).unwrap();
        let mut keys: Vec<String> = vec!["config_file".into()];
        for (section, value) in &defaults {
            keys.push(section.clone());
            keys.extend(value.as_table().into_iter().flat_map(|t| t.keys().cloned()));
        }
        for key in keys {
            let named = text.lines().any(|l| {
                let l = l.trim_start_matches(['#', ' ']);
                l.starts_with(&format!("{key} =")) || l == format!("[{key}]")
            });
            assert!(named, "config/zenoh.toml does not name {key}");
        }
    }

    #[test]
    fn bad_values_are_refused_by_key() {
        for (text, key) in [
            ("instance = 'a b'", "instance"),
            ("[zenoh]\nmode = 'bus'", "zenoh.mode"),
            ("[zenoh]\nmode = 'client'", "zenoh.connect"),
            ("[zenoh]\nlisten = ['nowhere']", "zenoh.listen"),
            ("[telemetry]\nrate_hz = 0", "telemetry.rate_hz"),
            ("[telemetry]\nrate_hz = nan", "telemetry.rate_hz"),
            ("[commands]\nallow_usernames = [' ']", "commands.allow_usernames"),
            ("[commands]\nallow_zids = ['not-hex']", "commands.allow_zids"),
            ("[commands]\nmax_lease_ms = 0", "commands.max_lease_ms"),
            ("[commands]\nmax_clients = 100", "commands.max_clients"),
        ] {
            let error = parse(text).unwrap_err().to_string();
            assert!(error.starts_with(&format!("{key}: ")), "{text:?} gave {error:?}");
        }
        let unknown = parse("[commands]\nallow = ['x']").unwrap_err().to_string();
        assert!(unknown.contains("unknown field `allow`"), "{unknown}");
    }

    #[test]
    fn read_only_unless_an_allow_list_names_someone() {
        assert!(!BridgeConfig::default().accepts_commands());
        let acl = BridgeConfig::default().access_control();
        assert_eq!(acl["policies"].as_array().unwrap().len(), 1);
        assert_eq!(acl["rules"][0]["permission"], "deny");
        assert_eq!(acl["rules"][0]["key_exprs"][0], "softfinger/softfinger/setpoint/**");

        let config = parse("[commands]\nallow_usernames = ['planner']\nallow_zids = ['a1b2']").unwrap();
        assert!(config.accepts_commands());
        let acl = config.access_control();
        assert_eq!(acl["subjects"][1], json!({ "id": "allowed_usernames", "usernames": ["planner"] }));
        assert_eq!(acl["subjects"][2], json!({ "id": "allowed_zids", "zids": ["a1b2"] }));
        assert_eq!(acl["policies"][1]["subjects"], json!(["allowed_usernames", "allowed_zids"]));
    }

    #[test]
    fn zenoh_takes_the_generated_configuration() {
        let config = parse("[commands]\nallow_usernames = ['planner']\n[zenoh]\nlisten = ['tcp/127.0.0.1:0']").unwrap();
        let zenoh = config.zenoh_config().unwrap();
        let acl = zenoh.get_json("access_control").unwrap();
        assert!(acl.contains("planner"), "{acl}");
        assert_eq!(zenoh.get_json("mode").unwrap(), "\"peer\"");
        let missing = BridgeConfig {
            zenoh: ZenohSection { config_file: Some("/nonexistent.json5".into()), ..ZenohSection::default() },
            ..BridgeConfig::default()
        };
        assert!(missing.zenoh_config().unwrap_err().to_string().contains("/nonexistent.json5"));
    }
}
