//! `logger`: subscribes to every topic and writes one MCAP file. Receiving
//! and writing are two threads joined by a bounded queue: a slow disk fills
//! the queue and costs log samples (counted), never a publisher's cycle
//! (iceoryx2 publishers overwrite the oldest sample of a full subscriber).
//! Gaps in each publisher's sequence numbers are counted and reported.

use anyhow::{Context, Result};
use clap::Parser;
use mcap_log::{Channel, McapLog};
use serde::Deserialize;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, TrySendError};
use std::time::{Duration, Instant, SystemTime};
use tap::{Open, SeqTracker, Tap};

#[derive(Parser)]
#[command(name = "logger", about = "Writes every topic to an MCAP file")]
struct Args {
    #[command(flatten)]
    service: node::ServiceArgs,
    /// The MCAP file (default: `<dir>/<domain>-<unix seconds>.mcap`).
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    /// Folder of the log files when `--out` is not given.
    #[serde(default = "default_dir")]
    dir: PathBuf,
    /// A chunk is closed (and readable after a crash) at least this often.
    #[serde(default = "default_flush_ms")]
    flush_ms: u64,
    /// Messages queued for the disk before new ones are dropped (counted).
    #[serde(default = "default_queue")]
    queue: usize,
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

fn validate(c: &Config) -> Result<(), (String, String)> {
    if !(10..=60_000).contains(&c.flush_ms) {
        return Err(("flush_ms".into(), "expected 10..=60000 ms".into()));
    }
    if !(16..=1_000_000).contains(&c.queue) {
        return Err(("queue".into(), "expected 16..=1000000 messages".into()));
    }
    Ok(())
}

/// How often the subscribers are drained: well inside their 64-sample
/// buffers at 1 kHz.
const POLL: Duration = Duration::from_millis(2);
const REPORT_EVERY: Duration = Duration::from_secs(10);

/// A message on its way to the disk.
struct Record {
    channel: usize,
    seq: u64,
    log_time_ns: u64,
    publish_time_ns: u64,
    json: Vec<u8>,
}

fn main() -> Result<()> {
    node::init_tracing();
    let args = Args::parse();
    let config = match &args.service.config {
        Some(p) => node::load_toml(p, validate)?,
        None => Config::default(),
    };
    let domain = args.service.domain()?;
    let node = node::open_node(&domain, "logger")?;
    let mut taps = msgs::service::TOPICS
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
    let log = create_log(&path, &channels)?;
    let (tx, rx) = sync_channel::<Record>(config.queue);
    let flush_every = Duration::from_millis(config.flush_ms);
    let writer = std::thread::Builder::new()
        .name("mcap-writer".into())
        .spawn(move || write_all(log, rx, flush_every))
        .context("starting the writer thread")?;

    node::systemd::notify_ready();
    let mut watchdog = node::Watchdog::from_env();
    tracing::info!(file = %path.display(), domain = %domain, "logger ready");
    let mut seqs = vec![SeqTracker::default(); taps.len()];
    let mut dropped = 0u64;
    let mut last_report = Instant::now();
    while node::keep_running(&node, POLL) {
        let log_time_ns = wall_clock_ns();
        for (channel, (t, seq)) in taps.iter_mut().zip(&mut seqs).enumerate() {
            drain(t.as_mut(), channel, seq, log_time_ns, &tx, &mut dropped)?;
        }
        if last_report.elapsed() >= REPORT_EVERY {
            report(&taps, &seqs, dropped);
            last_report = Instant::now();
        }
        watchdog.tick();
    }
    report(&taps, &seqs, dropped);
    drop(tx);
    let written = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the writer thread panicked"))??;
    tracing::info!(file = %path.display(), written, "logger stopped; log complete");
    Ok(())
}

fn create_log(path: &Path, channels: &[Channel]) -> Result<McapLog<BufWriter<std::fs::File>>> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating the log folder {}", dir.display()))?;
    }
    let file = std::fs::File::create(path)
        .with_context(|| format!("creating the log file {}", path.display()))?;
    McapLog::create(BufWriter::new(file), channels)
        .with_context(|| format!("starting the MCAP file {}", path.display()))
}

/// Moves one topic's buffered samples to the writer's queue.
fn drain(
    t: &mut dyn Tap,
    channel: usize,
    seq: &mut SeqTracker,
    log_time_ns: u64,
    tx: &std::sync::mpsc::SyncSender<Record>,
    dropped: &mut u64,
) -> Result<()> {
    t.drain(&mut |r| {
        let missing = seq.observe(r.publisher, r.header.seq);
        if missing > 0 {
            tracing::warn!(
                topic = t_name(channel),
                missing,
                at_seq = r.header.seq,
                "gap"
            );
        }
        let record = Record {
            channel,
            seq: r.header.seq,
            log_time_ns,
            publish_time_ns: r.header.sample_time_ns,
            json: r.json.to_vec(),
        };
        if let Err(TrySendError::Full(_)) = tx.try_send(record) {
            *dropped += 1;
        }
    })?;
    Ok(())
}

fn t_name(channel: usize) -> &'static str {
    msgs::service::TOPICS.get(channel).copied().unwrap_or("?")
}

fn report(taps: &[Box<dyn Tap>], seqs: &[SeqTracker], dropped: u64) {
    for (t, s) in taps.iter().zip(seqs) {
        if s.received() > 0 {
            tracing::info!(
                topic = t.topic(),
                received = s.received(),
                lost = s.lost(),
                gaps = s.gaps(),
                "topic"
            );
        }
    }
    if dropped > 0 {
        tracing::warn!(
            dropped,
            "messages dropped: the disk is slower than the topics"
        );
    }
}

/// Writes until the queue closes; a write error (disk full) costs that
/// message, counted, and the logger goes on.
fn write_all(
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

fn wall_clock_ns() -> u64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}
