//! What `motor/state` says of the loop itself: its timing, and what the
//! guard did with the lease holder's commands.

/// What `motor/state` reports of the loop's own timing.
#[derive(Debug, Default)]
pub struct LoopTiming {
    last_answer_ns: u32,
    missed_answers: u32,
}

impl LoopTiming {
    /// A cycle read its frame at `read_ns` and wrote its command at
    /// `written_ns`, with or without the holder's answer.
    pub fn answered(&mut self, read_ns: u64, written_ns: u64, answered: bool) {
        let ns = written_ns.saturating_sub(read_ns);
        self.last_answer_ns = u32::try_from(ns).unwrap_or(u32::MAX);
        self.missed_answers = self.missed_answers.saturating_add(u32::from(!answered));
    }

    /// The last cycle's frame-in to command-out time, ns.
    pub fn last_answer_ns(&self) -> u32 {
        self.last_answer_ns
    }

    /// Cycles sent without the holder's answer so far.
    pub fn missed_answers(&self) -> u32 {
        self.missed_answers
    }
}

/// What the guard's last output says in `motor/state`, and the log lines
/// when the lease holder starts and stops sending invalid commands.
#[derive(Debug)]
pub struct GuardReport {
    pub holding: bool,
    pub rejecting: bool,
}

impl GuardReport {
    pub fn update(&mut self, out: &guard::Output, stats: &guard::GuardStats) {
        if out.rejecting != self.rejecting {
            if out.rejecting {
                tracing::error!(
                    non_finite = stats.rejected_non_finite,
                    out_of_envelope = stats.rejected_out_of_envelope,
                    "the lease holder's commands are invalid: holding the tendons"
                );
            } else {
                tracing::info!("the lease holder's commands are valid again");
            }
        }
        (self.holding, self.rejecting) = (out.holding, out.rejecting);
    }

    pub fn io_flags(&self) -> u8 {
        let flag = |on: bool, bit: u8| if on { bit } else { 0 };
        flag(self.holding, msgs::MotorState::HOLDING)
            | flag(self.rejecting, msgs::MotorState::REJECTING)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loop_timing_reports_the_last_answer_and_counts_the_misses() {
        let mut t = LoopTiming::default();
        t.answered(1_000, 301_000, true);
        t.answered(2_000_000, 2_650_000, false);
        assert_eq!((t.last_answer_ns(), t.missed_answers()), (650_000, 1));
        // A stalled cycle saturates rather than wraps; a clock step back is 0.
        t.answered(0, u64::MAX, true);
        assert_eq!(t.last_answer_ns, u32::MAX);
        t.answered(5, 1, true);
        assert_eq!((t.last_answer_ns, t.missed_answers), (0, 1));
    }
}
