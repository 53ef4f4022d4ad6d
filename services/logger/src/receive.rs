//! The logger's ports: every topic's samples drained, their bytes onto
//! the writer's queue (a full queue costs the sample, counted), what
//! arrived handed to the core, and its reports logged.

use crate::logbook::{Arrival, Inputs, Logbook, Outputs};
use crate::writer::Record;
use std::sync::mpsc::{SyncSender, TrySendError};
use std::time::SystemTime;
use tap::{SeqTracker, Tap};

pub struct Ports {
    taps: Vec<Box<dyn Tap>>,
    tx: SyncSender<Record>,
    /// This poll's samples, until the write hands them to the queue.
    staged: Vec<Record>,
    dropped: u64,
    /// A topic that could not be read: the logger stops with it.
    pub failure: Option<tap::TapError>,
}

impl Ports {
    pub fn new(taps: Vec<Box<dyn Tap>>, tx: SyncSender<Record>) -> Self {
        Self {
            taps,
            tx,
            staged: vec![],
            dropped: 0,
            failure: None,
        }
    }

    /// Logs every topic's counts, and the samples the queue dropped.
    pub fn report(&self, seqs: &[SeqTracker]) {
        for (t, s) in self.taps.iter().zip(seqs) {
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
        if self.dropped > 0 {
            tracing::warn!(
                dropped = self.dropped,
                "messages dropped: the disk is slower than the topics"
            );
        }
    }
}

impl node::Ports<Logbook> for Ports {
    fn read(&mut self, inputs: &mut Inputs) {
        inputs.arrivals.clear();
        let log_time_ns = wall_clock_ns();
        for (channel, t) in self.taps.iter_mut().enumerate() {
            let staged = &mut self.staged;
            let drained = t.drain(&mut |r| {
                inputs.arrivals.push(Arrival {
                    channel,
                    publisher: r.publisher,
                    seq: r.header.seq,
                });
                staged.push(Record {
                    channel,
                    seq: r.header.seq,
                    log_time_ns,
                    publish_time_ns: r.header.sample_time_ns,
                    json: r.json.to_vec(),
                });
            });
            if let Err(e) = drained {
                self.failure.get_or_insert(e);
            }
        }
    }

    fn write(&mut self, out: &Outputs) {
        for record in self.staged.drain(..) {
            if let Err(TrySendError::Full(_)) = self.tx.try_send(record) {
                self.dropped += 1;
            }
        }
        if let Some(seqs) = &out.report {
            self.report(seqs);
        }
    }
}

pub fn wall_clock_ns() -> u64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}
