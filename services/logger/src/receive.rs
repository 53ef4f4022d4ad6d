//! The receiving side: every topic's samples onto the writer's queue, with
//! each publisher's gaps counted.

use crate::writer::Record;
use anyhow::Result;
use std::sync::mpsc::TrySendError;
use std::time::SystemTime;
use tap::{SeqTracker, Tap};

/// Moves one topic's buffered samples to the writer's queue.
pub fn drain(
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

pub fn report(taps: &[Box<dyn Tap>], seqs: &[SeqTracker], dropped: u64) {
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

pub fn wall_clock_ns() -> u64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}
