//! The logger's core: each publisher's sequence numbers followed, its gaps
//! counted and logged, and when to report. The samples' bytes wait in the
//! ports, which hand them to the writer: the core sees what arrived, not
//! what it says.

use std::time::Duration;
use tap::SeqTracker;

/// A report of every topic's counts every this long.
const REPORT_EVERY: Duration = Duration::from_secs(10);

/// One sample that arrived: on which channel, from which publisher.
#[derive(Debug, Clone, Copy)]
pub struct Arrival {
    pub channel: usize,
    pub publisher: u128,
    pub seq: u64,
}

#[derive(Debug, Default)]
pub struct Inputs {
    pub arrivals: Vec<Arrival>,
}

#[derive(Debug, Default)]
pub struct Outputs {
    /// Every channel's counts, when a report is due.
    pub report: Option<Vec<SeqTracker>>,
}

pub struct Logbook {
    seqs: Vec<SeqTracker>,
    last_report_ns: u64,
}

impl Logbook {
    pub fn new(channels: usize, now_ns: u64) -> Self {
        Self {
            seqs: vec![SeqTracker::default(); channels],
            last_report_ns: now_ns,
        }
    }

    /// Every channel's counts so far.
    pub fn counts(&self) -> &[SeqTracker] {
        &self.seqs
    }
}

impl node::Core for Logbook {
    type Inputs = Inputs;
    type Outputs = Outputs;

    fn step(&mut self, now_ns: u64, inputs: &Inputs, out: &mut Outputs) {
        for a in &inputs.arrivals {
            let Some(seq) = self.seqs.get_mut(a.channel) else {
                continue;
            };
            let missing = seq.observe(a.publisher, a.seq);
            if missing > 0 {
                let topic = msgs::service::TOPICS.get(a.channel).copied().unwrap_or("?");
                tracing::warn!(topic, missing, at_seq = a.seq, "gap");
            }
        }
        let due = now_ns.saturating_sub(self.last_report_ns) >= REPORT_EVERY.as_nanos() as u64;
        out.report = due.then(|| self.seqs.clone());
        if due {
            self.last_report_ns = now_ns;
        }
    }
}
