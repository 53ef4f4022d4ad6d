//! The zenoh session at either end of Capstan's network edge. The gateway
//! listens, as a router, with mutual TLS and the access control that
//! `remote::acl` makes; a console or a monitor connects as a client with a
//! certificate of the same CA. Nothing else is configured: no scouting
//! (the network is told, not searched), no plain TCP.

use remote::GatewayConfig;
use std::path::{Path, PathBuf};

pub use zenoh;

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("{what} {path}: {source}")]
    File {
        what: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{what} {path}: expected a PEM file ({expected})")]
    NotPem {
        what: &'static str,
        path: PathBuf,
        expected: &'static str,
    },
    #[error("{endpoint:?}: expected tls/HOST:PORT")]
    Endpoint { endpoint: String },
    #[error("zenoh config {key}: {message}")]
    Config { key: String, message: String },
    #[error("zenoh config {path}: {message}")]
    ConfigFile { path: PathBuf, message: String },
    #[error("opening the zenoh session: {0}")]
    Open(String),
    #[error("publishing {key}: {message}")]
    Publish { key: String, message: String },
}

/// A peer's certificate chain: the CA's certificate, its own, its key.
#[derive(Debug, Clone)]
pub struct Certificates {
    pub ca: PathBuf,
    pub certificate: PathBuf,
    pub key: PathBuf,
}

impl Certificates {
    /// Each file readable and PEM of its kind, so that a wrong path is
    /// named here rather than lost in a TLS handshake.
    pub fn check(&self) -> Result<(), LinkError> {
        pem("CA certificate", &self.ca, "CERTIFICATE")?;
        pem("certificate", &self.certificate, "CERTIFICATE")?;
        pem("private key", &self.key, "PRIVATE KEY")
    }
}

fn pem(what: &'static str, path: &Path, expected: &'static str) -> Result<(), LinkError> {
    let text = std::fs::read_to_string(path).map_err(|source| LinkError::File {
        what,
        path: path.into(),
        source,
    })?;
    if !text.contains("-----BEGIN ") || !text.contains(expected) {
        return Err(LinkError::NotPem {
            what,
            path: path.into(),
            expected,
        });
    }
    Ok(())
}

fn set(config: &mut zenoh::Config, key: &str, value: serde_json::Value) -> Result<(), LinkError> {
    config
        .insert_json5(key, &value.to_string())
        .map_err(|e| LinkError::Config {
            key: key.into(),
            message: e.to_string(),
        })
}

fn path_value(p: &Path) -> serde_json::Value {
    serde_json::Value::String(p.to_string_lossy().into_owned())
}

/// What both ends set: no discovery, the link's lease, TLS with mutual
/// authentication from `certs`, names checked on connect.
fn common(
    config: &mut zenoh::Config,
    certs: &Certificates,
    lease_ms: u64,
) -> Result<(), LinkError> {
    use serde_json::json;
    set(config, "scouting/multicast/enabled", json!(false))?;
    set(config, "transport/link/tx/lease", json!(lease_ms))?;
    set(
        config,
        "transport/link/tls/root_ca_certificate",
        path_value(&certs.ca),
    )?;
    set(config, "transport/link/tls/enable_mtls", json!(true))?;
    set(
        config,
        "transport/link/tls/verify_name_on_connect",
        json!(true),
    )?;
    set(
        config,
        "transport/link/tls/close_link_on_expiration",
        json!(true),
    )
}

/// The gateway's session config: a router listening with mutual TLS and
/// access control, on top of the zenoh config file the gateway names.
pub fn gateway_config(c: &GatewayConfig) -> Result<zenoh::Config, LinkError> {
    use serde_json::json;
    let mut config = match &c.zenoh_config {
        Some(path) => zenoh::Config::from_file(path).map_err(|e| LinkError::ConfigFile {
            path: path.clone(),
            message: e.to_string(),
        })?,
        None => zenoh::Config::default(),
    };
    let certs = Certificates {
        ca: c.tls.ca.clone(),
        certificate: c.tls.certificate.clone(),
        key: c.tls.key.clone(),
    };
    certs.check()?;
    set(&mut config, "mode", json!("router"))?;
    set(&mut config, "listen/endpoints", json!(c.listen))?;
    set(&mut config, "connect/endpoints", json!([]))?;
    common(&mut config, &certs, c.lease_ms)?;
    set(
        &mut config,
        "transport/link/tls/listen_certificate",
        path_value(&certs.certificate),
    )?;
    set(
        &mut config,
        "transport/link/tls/listen_private_key",
        path_value(&certs.key),
    )?;
    let acl = remote::acl::access_control(&c.keys(), &c.access.consoles);
    set(&mut config, "access_control", acl)?;
    Ok(config)
}

/// How a console or monitor reaches the gateway.
#[derive(Debug, Clone)]
pub struct Remote {
    /// `tls/HOST:PORT`.
    pub endpoint: String,
    pub certs: Certificates,
    /// The link's lease (ms): how soon a cut link is noticed.
    pub lease_ms: u64,
}

impl Remote {
    pub fn new(endpoint: &str, certs: Certificates) -> Result<Self, LinkError> {
        let rest = endpoint.strip_prefix("tls/").unwrap_or("");
        if !rest
            .rsplit_once(':')
            .is_some_and(|(h, p)| !h.is_empty() && p.parse::<u16>().is_ok())
        {
            return Err(LinkError::Endpoint {
                endpoint: endpoint.into(),
            });
        }
        Ok(Self {
            endpoint: endpoint.into(),
            certs,
            lease_ms: 1000,
        })
    }

    /// A client's config: connect to the gateway, and keep trying to
    /// (`persistent`: a console that outlives a cut link) or give up
    /// after `timeout_ms` (a one-shot command).
    pub fn config(&self, persistent: bool, timeout_ms: u64) -> Result<zenoh::Config, LinkError> {
        use serde_json::json;
        self.certs.check()?;
        let mut config = zenoh::Config::default();
        set(&mut config, "mode", json!("client"))?;
        set(&mut config, "connect/endpoints", json!([self.endpoint]))?;
        set(&mut config, "listen/endpoints", json!([]))?;
        let timeout = if persistent {
            json!(-1)
        } else {
            json!(timeout_ms)
        };
        set(&mut config, "connect/timeout_ms", timeout)?;
        set(&mut config, "connect/exit_on_failure", json!(!persistent))?;
        set(
            &mut config,
            "connect/retry",
            json!({ "period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2 }),
        )?;
        common(&mut config, &self.certs, self.lease_ms)?;
        set(
            &mut config,
            "transport/link/tls/connect_certificate",
            path_value(&self.certs.certificate),
        )?;
        set(
            &mut config,
            "transport/link/tls/connect_private_key",
            path_value(&self.certs.key),
        )?;
        Ok(config)
    }

    pub fn open(&self, persistent: bool, timeout_ms: u64) -> Result<zenoh::Session, LinkError> {
        open(self.config(persistent, timeout_ms)?)
    }
}

pub fn open(config: zenoh::Config) -> Result<zenoh::Session, LinkError> {
    use zenoh::Wait;
    zenoh::open(config)
        .wait()
        .map_err(|e| LinkError::Open(e.to_string()))
}

/// A telemetry publisher as the gateway declares one: a slow network loses
/// telemetry (congestion control drops) and never holds the sender;
/// express, so no batching waits on a sample.
pub fn telemetry_publisher(
    session: &zenoh::Session,
    key: String,
) -> Result<zenoh::pubsub::Publisher<'static>, LinkError> {
    use zenoh::Wait;
    session
        .declare_publisher(key.clone())
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .express(true)
        .wait()
        .map_err(|e| LinkError::Publish {
            key,
            message: e.to_string(),
        })
}
