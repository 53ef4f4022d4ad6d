//! The command line and the configuration file.

use anyhow::Result;
use clap::Parser;
use guard::Limits;
use serde::Deserialize;
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "motor-io", about = "Motor board I/O with the command guard")]
pub struct Args {
    #[command(flatten)]
    pub service: node::ServiceArgs,
    /// Serial port of the board (overrides the config file).
    #[arg(long)]
    port: Option<PathBuf>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub port: Option<PathBuf>,
    #[serde(default = "default_baud")]
    pub baud: u32,
    #[serde(default)]
    pub limits: Option<Limits>,
    #[serde(default)]
    pub realtime: node::Realtime,
}

fn default_baud() -> u32 {
    board::DEFAULT_BAUD
}

/// The configuration file (if any), checked, with `--port` over its port.
pub fn load(args: &Args) -> Result<Config> {
    let mut config = match &args.service.config {
        Some(p) => node::load_toml::<Config>(p, |c: &Config| {
            if let Some(l) = &c.limits {
                l.validate()
                    .map_err(|e| ("limits".to_string(), e.to_string()))?;
            }
            c.realtime
                .validate()
                .map_err(|e| ("realtime".to_string(), e.to_string()))
        })?,
        None => Config {
            port: None,
            baud: default_baud(),
            limits: None,
            realtime: node::Realtime::default(),
        },
    };
    if let Some(p) = &args.port {
        config.port = Some(p.clone());
    }
    Ok(config)
}
