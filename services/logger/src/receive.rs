//! The logger's ports: every topic's samples drained, their bytes onto
//! the writer's queue (a full queue costs the sample, counted), what
//! arrived handed to the core, and its reports logged.

use crate::logbook::{Arrival, Inputs, Logbook, Outputs};
use crate::writer::Record;
use std::sync::mpsc::{SyncSender, TrySendError};
use tap::{SeqTracker, Tap};

pub struct Ports {
    taps: Vec<Box<dyn Tap>>,
    tx: SyncSender<Record>,
    /// This poll's samples, until the write hands them to the queue.
    staged: Vec<Record>,
    dropped: u64,
    /// Each message's log time is its sample's own, in Unix time.
    clock: node::UnixClock,
    /// Per channel, the last log time given: never gone back (a topic
    /// with two publishers interleaves their stamps).
    last_log_ns: Vec<u64>,
    /// A topic that could not be read: the logger stops with it.
    pub failure: Option<tap::TapError>,
}

impl Ports {
    pub fn new(taps: Vec<Box<dyn Tap>>, tx: SyncSender<Record>) -> Self {
        Self {
            last_log_ns: vec![0; taps.len()],
            taps,
            tx,
            staged: vec![],
            dropped: 0,
            clock: node::UnixClock::now(),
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
        for (channel, t) in self.taps.iter_mut().enumerate() {
            let (staged, clock) = (&mut self.staged, &self.clock);
            let last_log_ns = &mut self.last_log_ns[channel];
            let drained = t.drain(&mut |r| {
                let log_time_ns = clock.unix_ns(r.header.sample_time_ns).max(*last_log_ns);
                *last_log_ns = log_time_ns;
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
