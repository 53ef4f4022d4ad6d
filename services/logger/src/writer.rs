//! The writer thread: records from the queue into the MCAP file, a chunk
//! closed every flush period so a killed logger leaves a readable file.

use anyhow::{Context, Result};
use mcap_log::{Channel, McapLog};
use std::io::BufWriter;
use std::path::Path;
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

/// A message on its way to the disk.
pub struct Record {
    pub channel: usize,
    pub seq: u64,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub json: Vec<u8>,
}

pub fn create_log(path: &Path, channels: &[Channel]) -> Result<McapLog<BufWriter<std::fs::File>>> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating the log folder {}", dir.display()))?;
    }
    let file = std::fs::File::create(path)
        .with_context(|| format!("creating the log file {}", path.display()))?;
    McapLog::create(BufWriter::new(file), channels)
        .with_context(|| format!("starting the MCAP file {}", path.display()))
}

/// Writes until the queue closes; a write error (disk full) costs that
/// message, counted, and the logger goes on.
pub fn write_all(
    mut log: McapLog<BufWriter<std::fs::File>>,
    rx: Receiver<Record>,
    flush_every: Duration,
) -> Result<u64> {
    let (mut written, mut failed) = (0u64, 0u64);
    let mut last_flush = Instant::now();
    loop {
        let record = match rx.recv_timeout(flush_every) {
            Ok(r) => Some(r),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => None,
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
        };
        if let Some(r) = record {
            match log.write(r.channel, r.seq, r.log_time_ns, r.publish_time_ns, &r.json) {
                Ok(()) => written += 1,
                Err(e) => {
                    if failed == 0 {
                        tracing::error!("writing the log: {e}; counting lost messages");
                    }
                    failed += 1;
                }
            }
        }
        if last_flush.elapsed() >= flush_every {
            if let Err(e) = log.flush() {
                tracing::error!("flushing the log: {e}");
            }
            last_flush = Instant::now();
        }
    }
    if failed > 0 {
        tracing::warn!(failed, "messages lost to write errors");
    }
    log.finish().context("finishing the MCAP file")?;
    Ok(written)
}
