//! The logger's configuration file (`/etc/capstan/logger.toml`).

use serde::Deserialize;
use std::path::PathBuf;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Folder of the log files when `--out` is not given.
    #[serde(default = "default_dir")]
    pub dir: PathBuf,
    /// A chunk is closed (and readable after a crash) at least this often.
    #[serde(default = "default_flush_ms")]
    pub flush_ms: u64,
    /// Messages queued for the disk before new ones are dropped (counted).
    #[serde(default = "default_queue")]
    pub queue: usize,
}

fn default_dir() -> PathBuf {
    PathBuf::from("logs")
}
fn default_flush_ms() -> u64 {
    1000
}
fn default_queue() -> usize {
    16_384
}

impl Default for Config {
    fn default() -> Self {
        Self {
            dir: default_dir(),
            flush_ms: default_flush_ms(),
            queue: default_queue(),
        }
    }
}

pub fn validate(c: &Config) -> Result<(), (String, String)> {
    if !(10..=60_000).contains(&c.flush_ms) {
        return Err(("flush_ms".into(), "expected 10..=60000 ms".into()));
    }
    if !(16..=1_000_000).contains(&c.queue) {
        return Err(("queue".into(), "expected 16..=1000000 messages".into()));
    }
    Ok(())
}
