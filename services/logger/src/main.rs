//! `logger`: subscribes to every topic and writes one MCAP file. Receiving
//! and writing are two threads joined by a bounded queue: a slow disk fills
//! the queue and costs log samples (counted), never a publisher's cycle
//! (iceoryx2 publishers overwrite the oldest sample of a full subscriber).
//! Gaps in each publisher's sequence numbers are counted and reported.

mod config;
mod logbook;
mod receive;
mod writer;

use anyhow::{Context, Result};
use clap::Parser;
use mcap_log::Channel;
use std::path::PathBuf;
use std::sync::mpsc::sync_channel;
use std::time::{Duration, SystemTime};
use tap::Open;

#[derive(Parser)]
#[command(name = "logger", about = "Writes every topic to an MCAP file")]
struct Args {
    #[command(flatten)]
    service: node::ServiceArgs,
    /// The MCAP file (default: `<dir>/<domain>-<unix seconds>.mcap`).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// How often the subscribers are drained: well inside their 64-sample
/// buffers at 1 kHz.
const POLL: Duration = Duration::from_millis(2);

fn main() -> Result<()> {
    node::init_tracing();
    let args = Args::parse();
    let config = match &args.service.config {
        Some(p) => node::load_toml(p, config::validate)?,
        None => config::Config::default(),
    };
    let domain = args.service.domain()?;
    let node = node::open_node(&domain, "logger")?;
    let taps = msgs::service::TOPICS
        .iter()
        .map(|t| tap::open(&node, t, Open::OrCreate))
        .collect::<Result<Vec<_>, _>>()?;
    let channels: Vec<Channel> = taps
        .iter()
        .map(|t| Channel {
            topic: t.topic().into(),
            type_name: t.type_name().into(),
            schema_json: t.schema_json(),
        })
        .collect();
    let path = args.out.clone().unwrap_or_else(|| {
        let secs = SystemTime::now()
            .duration_since(SystemTime::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        config.dir.join(format!("{domain}-{secs}.mcap"))
    });
    let log = writer::create_log(&path, &channels)?;
    let (tx, rx) = sync_channel::<writer::Record>(config.queue);
    let flush_every = Duration::from_millis(config.flush_ms);
    let writer = std::thread::Builder::new()
        .name("mcap-writer".into())
        .spawn(move || writer::write_all(log, rx, flush_every))
        .context("starting the writer thread")?;

    tracing::info!(file = %path.display(), domain = %domain, "logger ready");
    let core = logbook::Logbook::new(taps.len(), node::monotonic_ns());
    let mut process = node::Process::new(core, receive::Ports::new(taps, tx));
    node::shell::run_loop(&node, || {
        process.cycle(node::monotonic_ns());
        if let Some(e) = process.ports.failure.take() {
            return Err(e);
        }
        Ok(match node::keep_running(&node, POLL) {
            true => node::shell::Pass::Cycled(0),
            false => node::shell::Pass::Stop,
        })
    })?;
    process.ports.report(process.core.counts());
    // The queue closes: the writer finishes the file.
    drop(process);
    let written = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the writer thread panicked"))??;
    tracing::info!(file = %path.display(), written, "logger stopped; log complete");
    Ok(())
}
