//! What `motor/state` tells of the control loop, watched from outside:
//! each sample is stamped when `motor-io` read the board's frame (the
//! cycle's start) and carries the last cycle's answer time and the count
//! of missed answers.

use super::summary::Summary;
use serde::Serialize;

/// The loop over a window of `motor/state` samples.
#[derive(Debug, Default)]
pub struct LoopProbe {
    last: Option<(u64, u64)>,
    /// |cycle period - 1 ms|, ns.
    jitter_ns: Vec<u64>,
    answers_ns: Vec<u64>,
    missed: Option<(u32, u32)>,
    /// Samples missing from the window (by sequence number).
    unseen: u64,
}

/// The board's period.
const PERIOD_NS: u64 = 1_000_000;

#[derive(Debug, Clone, Serialize)]
pub struct LoopReport {
    pub cycles: usize,
    /// Deviation of each cycle's period from 1 ms.
    pub period_jitter: Option<Summary>,
    /// Board frame read -> command frame written, through the controller.
    pub frame_to_command: Option<Summary>,
    /// Cycles whose command went out without the controller's answer.
    pub deadline_misses: u32,
    /// `motor/state` samples this probe did not see (its own loss, not the
    /// loop's).
    pub unseen_samples: u64,
    /// CPU time the hypervisor took during the window, % (see `host`).
    pub steal_percent: Option<f64>,
}

impl LoopProbe {
    pub fn observe(&mut self, s: &msgs::MotorState) {
        let (seq, t_ns) = (s.header.seq, s.header.sample_time_ns);
        if let Some((last_seq, last_t)) = self.last {
            // A period is only measured between consecutive samples.
            if seq == last_seq + 1 {
                self.jitter_ns
                    .push(t_ns.saturating_sub(last_t).abs_diff(PERIOD_NS));
            } else {
                self.unseen += seq.saturating_sub(last_seq + 1);
            }
        }
        self.last = Some((seq, t_ns));
        if s.last_answer_ns > 0 {
            self.answers_ns.push(u64::from(s.last_answer_ns));
        }
        let first = self.missed.map_or(s.missed_answers, |m| m.0);
        self.missed = Some((first, s.missed_answers));
    }

    pub fn report(self, steal_percent: Option<f64>) -> LoopReport {
        LoopReport {
            steal_percent,
            cycles: self.jitter_ns.len(),
            period_jitter: Summary::of(self.jitter_ns),
            frame_to_command: Summary::of(self.answers_ns),
            deadline_misses: self.missed.map_or(0, |(a, b)| b.saturating_sub(a)),
            unseen_samples: self.unseen,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(seq: u64, t_us: u64, answer_us: u32, missed: u32) -> msgs::MotorState {
        msgs::MotorState {
            header: msgs::Header {
                seq,
                sample_time_ns: t_us * 1000,
            },
            last_answer_ns: answer_us * 1000,
            missed_answers: missed,
            ..Default::default()
        }
    }

    #[test]
    fn periods_answers_and_misses_over_the_window() {
        let mut p = LoopProbe::default();
        p.observe(&state(10, 0, 0, 3));
        p.observe(&state(11, 1_050, 40, 3));
        p.observe(&state(12, 1_980, 45, 4));
        // Sample 13 not seen: no period across the gap.
        p.observe(&state(14, 4_000, 50, 4));
        let r = p.report(None);
        assert_eq!(r.cycles, 2);
        let j = r.period_jitter.unwrap();
        assert_eq!((j.p50_ns, j.max_ns), (50_000, 70_000));
        let a = r.frame_to_command.unwrap();
        assert_eq!((a.samples, a.max_ns), (3, 50_000));
        assert_eq!(r.deadline_misses, 1);
        assert_eq!(r.unseen_samples, 1);
    }
}
