//! `/etc/capstan/viz.toml`: where the live view listens, at which rates it
//! sends, how much it buffers per client, and its certificate when it
//! listens beyond this machine. Every field is checked; an error names it.

use serde::Deserialize;
use std::net::SocketAddr;
use std::path::PathBuf;

/// Where Foxglove looks first.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VizConfig {
    /// HOST:PORT of the WebSocket server.
    #[serde(default = "default_addr")]
    pub addr: String,
    /// The plots' and state's rate, Hz: what a screen needs, not the loop's.
    #[serde(default = "default_rate_hz")]
    pub rate_hz: f64,
    /// The 3D scene's rate, Hz.
    #[serde(default = "default_scene_rate_hz")]
    pub scene_rate_hz: f64,
    /// Messages queued per client before the oldest are dropped.
    #[serde(default = "default_backlog")]
    pub backlog: usize,
    /// Required when `addr` is not a loopback address: the server then
    /// speaks `wss://` only.
    #[serde(default)]
    pub tls: Option<Tls>,
}

/// The server's certificate and its PKCS#8 key (PEM files).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tls {
    pub certificate: PathBuf,
    pub key: PathBuf,
}

fn default_addr() -> String {
    DEFAULT_ADDR.into()
}
fn default_rate_hz() -> f64 {
    100.0
}
fn default_scene_rate_hz() -> f64 {
    30.0
}
fn default_backlog() -> usize {
    256
}

impl Default for VizConfig {
    fn default() -> Self {
        Self {
            addr: default_addr(),
            rate_hz: default_rate_hz(),
            scene_rate_hz: default_scene_rate_hz(),
            backlog: default_backlog(),
            tls: None,
        }
    }
}

/// A field out of its range: which, and what was expected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct VizConfigError {
    pub field: String,
    pub message: String,
}

fn invalid(field: &str, message: impl Into<String>) -> VizConfigError {
    VizConfigError {
        field: field.into(),
        message: message.into(),
    }
}

impl VizConfig {
    /// The server's address, checked.
    pub fn socket_addr(&self) -> Result<SocketAddr, VizConfigError> {
        self.addr.parse().map_err(|_| {
            invalid(
                "addr",
                format!(
                    "{:?}: expected HOST:PORT with a numeric host (127.0.0.1:8765)",
                    self.addr
                ),
            )
        })
    }

    pub fn validate(&self) -> Result<(), VizConfigError> {
        let addr = self.socket_addr()?;
        if !addr.ip().is_loopback() && self.tls.is_none() {
            return Err(invalid(
                "tls",
                format!("{addr} is reachable from other machines: give tls.certificate and tls.key (or listen on 127.0.0.1)"),
            ));
        }
        for (field, rate) in [
            ("rate_hz", self.rate_hz),
            ("scene_rate_hz", self.scene_rate_hz),
        ] {
            if !(rate.is_finite() && (0.1..=1000.0).contains(&rate)) {
                return Err(invalid(field, format!("{rate}: expected 0.1 to 1000 Hz")));
            }
        }
        if !(16..=65_536).contains(&self.backlog) {
            return Err(invalid(
                "backlog",
                format!("{}: expected 16 to 65536 messages", self.backlog),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<VizConfig, VizConfigError> {
        let c: VizConfig = toml::from_str(text).map_err(|e| invalid("toml", e.to_string()))?;
        c.validate().map(|()| c)
    }

    #[test]
    fn the_defaults_serve_loopback_at_a_screen_s_rate() {
        let c = parse("").unwrap();
        assert_eq!(c.socket_addr().unwrap().to_string(), DEFAULT_ADDR);
        assert_eq!((c.rate_hz, c.scene_rate_hz, c.backlog), (100.0, 30.0, 256));
    }

    #[test]
    fn another_machine_s_reach_needs_tls() {
        let e = parse("addr = \"0.0.0.0:8765\"").unwrap_err();
        assert_eq!(e.field, "tls");
        let ok = "addr = \"0.0.0.0:8765\"\n[tls]\ncertificate = \"c.pem\"\nkey = \"k.pem\"";
        assert!(parse(ok).is_ok());
    }

    #[test]
    fn every_bad_field_is_named() {
        for (text, field) in [
            ("addr = \"localhost\"", "addr"),
            ("rate_hz = 0.0", "rate_hz"),
            ("scene_rate_hz = 5000.0", "scene_rate_hz"),
            ("backlog = 1", "backlog"),
        ] {
            assert_eq!(parse(text).unwrap_err().field, field, "{text}");
        }
        assert!(parse("colour = 1").is_err());
    }
}
