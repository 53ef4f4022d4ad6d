//! `/etc/capstan/gateway.toml`: which system, where it listens, whose
//! certificates, who may command, what goes out at which rate, and how
//! old operator input may be. Every field is checked; an error names it.

use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::PathBuf;

use crate::keys::Keys;

/// A field that is out of its range: which, and what was expected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct GatewayConfigError {
    pub field: String,
    pub message: String,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GatewayConfig {
    /// The system's name: its keys are `capstan/<system>/...`.
    #[serde(default = "default_system")]
    pub system: String,
    /// zenoh endpoints to listen on; TLS only.
    #[serde(default = "default_listen")]
    pub listen: Vec<String>,
    /// How long a peer may be silent before its session is closed (ms).
    #[serde(default = "default_lease_ms")]
    pub lease_ms: u64,
    /// zenoh's own config (JSON5), read first; this file's fields win.
    #[serde(default)]
    pub zenoh_config: Option<PathBuf>,
    pub tls: Tls,
    #[serde(default)]
    pub access: Access,
    #[serde(default)]
    pub input: Input,
    /// Hz per topic (`motor/state = 100`); topics not named are not sent.
    #[serde(default = "default_telemetry")]
    pub telemetry: BTreeMap<String, f64>,
}

/// The system's own CA and the SBC's certificate (PEM files).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tls {
    pub ca: PathBuf,
    pub certificate: PathBuf,
    pub key: PathBuf,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Access {
    /// Common names of the console certificates that may command. Every
    /// other certificate of the CA may only read telemetry and status.
    #[serde(default)]
    pub consoles: Vec<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Input {
    /// The FIFO the teleop process reads as its master device.
    pub device: PathBuf,
    /// Operator input older than this is dropped (ms).
    pub max_age_ms: u64,
    /// A console silent for longer is an unplugged device (ms).
    pub silence_ms: u64,
    /// How long a command waits for its process's answer (ms).
    pub answer_within_ms: u64,
}

impl Default for Input {
    fn default() -> Self {
        Self {
            device: "/run/capstan/master.fifo".into(),
            max_age_ms: 150,
            silence_ms: 300,
            answer_within_ms: 2000,
        }
    }
}

fn default_system() -> String {
    "capstan".into()
}

fn default_listen() -> Vec<String> {
    vec!["tls/0.0.0.0:7447".into()]
}

fn default_lease_ms() -> u64 {
    1000
}

/// What a monitor needs to follow a run, at a screen's rates.
pub fn default_telemetry() -> BTreeMap<String, f64> {
    [
        ("motor/state", 100.0),
        ("reference", 100.0),
        ("ads/shape", 50.0),
        ("config/state", 20.0),
        ("controller/status", 10.0),
        ("teleop/state", 20.0),
        ("truth/state", 100.0),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

fn invalid(field: impl Into<String>, message: impl Into<String>) -> GatewayConfigError {
    GatewayConfigError {
        field: field.into(),
        message: message.into(),
    }
}

impl GatewayConfig {
    pub fn from_toml(text: &str) -> Result<Self, GatewayConfigError> {
        let c: Self = toml::from_str(text).map_err(|e| invalid("gateway.toml", e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    pub fn keys(&self) -> Keys {
        Keys::new(&self.system).expect("validated")
    }

    /// The iceoryx2 topics to send and their rates.
    pub fn telemetry_topics(&self) -> Vec<(&'static str, f64)> {
        self.telemetry
            .iter()
            .filter_map(|(short, &hz)| Some((topic_named(short)?, hz)))
            .collect()
    }

    pub fn validate(&self) -> Result<(), GatewayConfigError> {
        Keys::new(&self.system).map_err(|e| invalid("system", e.to_string()))?;
        if self.listen.is_empty() {
            return Err(invalid("listen", "expected at least one endpoint"));
        }
        if let Some(bad) = self.listen.iter().find(|l| !l.starts_with("tls/")) {
            return Err(invalid(
                "listen",
                format!("{bad:?}: expected tls/HOST:PORT (the gateway takes mutually authenticated TLS only)"),
            ));
        }
        if !(200..=60_000).contains(&self.lease_ms) {
            return Err(invalid("lease_ms", "expected 200 to 60000"));
        }
        if let Some(bad) = self.access.consoles.iter().find(|c| c.trim().is_empty()) {
            return Err(invalid(
                "access.consoles",
                format!("{bad:?}: expected a certificate's common name"),
            ));
        }
        let i = &self.input;
        if !(1..=10_000).contains(&i.max_age_ms) {
            return Err(invalid("input.max_age_ms", "expected 1 to 10000"));
        }
        if !(i.max_age_ms..=60_000).contains(&i.silence_ms) {
            return Err(invalid(
                "input.silence_ms",
                format!("expected {} (input.max_age_ms) to 60000", i.max_age_ms),
            ));
        }
        if !(10..=60_000).contains(&i.answer_within_ms) {
            return Err(invalid("input.answer_within_ms", "expected 10 to 60000"));
        }
        for (short, &hz) in &self.telemetry {
            let field = format!("telemetry.\"{short}\"");
            if topic_named(short).is_none() {
                let known: Vec<_> = msgs::service::TOPICS
                    .iter()
                    .map(|t| t.trim_start_matches("capstan/"))
                    .collect();
                return Err(invalid(
                    field,
                    format!("no such topic; expected one of {}", known.join(", ")),
                ));
            }
            if !(hz.is_finite() && hz > 0.0 && hz <= 1000.0) {
                return Err(invalid(
                    field,
                    format!("{hz} Hz: expected above 0 and at most 1000"),
                ));
            }
        }
        Ok(())
    }
}

/// The topic `capstan/<short>`, if the system has it.
fn topic_named(short: &str) -> Option<&'static str> {
    msgs::service::TOPICS
        .iter()
        .copied()
        .find(|t| t.strip_prefix("capstan/") == Some(short))
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = "[tls]\nca = \"ca.pem\"\ncertificate = \"sbc.pem\"\nkey = \"sbc.key\"\n";

    #[test]
    fn the_minimal_file_takes_the_defaults() {
        let c = GatewayConfig::from_toml(MINIMAL).unwrap();
        assert_eq!(c.system, "capstan");
        assert_eq!(c.input.max_age_ms, 150);
        let topics = c.telemetry_topics();
        assert!(
            topics.contains(&("capstan/motor/state", 100.0)),
            "{topics:?}"
        );
        assert_eq!(
            topics.len(),
            default_telemetry().len(),
            "every default is a topic"
        );
    }

    #[test]
    fn bad_values_name_their_field() {
        let cases = [
            ("system = \"a/b\"\n", "system"),
            ("listen = [\"tcp/0.0.0.0:7447\"]\n", "listen"),
            ("lease_ms = 5\n", "lease_ms"),
            ("[access]\nconsoles = [\" \"]\n", "access.consoles"),
            ("[input]\ndevice = \"f\"\nmax_age_ms = 0\nsilence_ms = 300\nanswer_within_ms = 100\n", "input.max_age_ms"),
            ("[input]\ndevice = \"f\"\nmax_age_ms = 200\nsilence_ms = 100\nanswer_within_ms = 100\n", "input.silence_ms"),
            ("[telemetry]\n\"motor/stat\" = 10.0\n", "telemetry.\"motor/stat\""),
            ("[telemetry]\n\"motor/state\" = 0.0\n", "telemetry.\"motor/state\""),
            ("colour = 1\n", "unknown field"),
        ];
        for (extra, field) in cases {
            let e = GatewayConfig::from_toml(&format!("{extra}{MINIMAL}")).unwrap_err();
            assert!(e.to_string().contains(field), "{extra}: {e}");
        }
    }
}

#[cfg(test)]
mod shipped {
    #[test]
    fn the_deployed_file_is_valid_and_says_what_the_defaults_say() {
        let text = include_str!("../../../deploy/etc/capstan/gateway.toml");
        let c = super::GatewayConfig::from_toml(text).unwrap();
        assert_eq!(c.telemetry, super::default_telemetry());
        let d = super::Input::default();
        assert_eq!(
            (c.input.max_age_ms, c.input.silence_ms),
            (d.max_age_ms, d.silence_ms)
        );
        assert_eq!(c.input.device, d.device);
    }
}
