//! What `motor/state` says of the loop itself: its timing, and what the
//! guard did with the lease holder's commands.

/// What `motor/state` reports of the loop's own timing.
#[derive(Debug, Default)]
pub struct LoopTiming {
    last_answer_ns: u32,
    missed_answers: u32,
    /// The newest operator input a written frame followed, and the time
    /// from its arrival to the first such frame.
    input_ns: u64,
    input_to_wire_ns: u32,
}

impl LoopTiming {
    /// A cycle read its frame at `read_ns` and wrote its command at
    /// `written_ns`, with or without the holder's answer.
    pub fn answered(&mut self, read_ns: u64, written_ns: u64, answered: bool) {
        let ns = written_ns.saturating_sub(read_ns);
        self.last_answer_ns = u32::try_from(ns).unwrap_or(u32::MAX);
        self.missed_answers = self.missed_answers.saturating_add(u32::from(!answered));
    }

    /// A frame written at `written_ns` followed the operator input that
    /// arrived at `input_ns` (0: none); the first frame to follow an input
    /// times its way to the wire.
    pub fn wired(&mut self, input_ns: u64, written_ns: u64) {
        if input_ns != 0 && input_ns != self.input_ns {
            self.input_ns = input_ns;
            let ns = written_ns.saturating_sub(input_ns);
            self.input_to_wire_ns = u32::try_from(ns).unwrap_or(u32::MAX);
        }
    }

    /// The newest input a frame followed (0: none) and its time to the wire.
    pub fn input_to_wire(&self) -> (u64, u32) {
        (self.input_ns, self.input_to_wire_ns)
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

    #[test]
    fn an_input_is_timed_by_the_first_frame_that_follows_it() {
        let mut t = LoopTiming::default();
        t.wired(0, 5_000);
        assert_eq!(t.input_to_wire(), (0, 0), "no input yet");
        t.wired(1_000, 1_801_000);
        t.wired(1_000, 2_801_000);
        assert_eq!(t.input_to_wire(), (1_000, 1_800_000), "the first frame's");
        t.wired(3_000_000, 3_400_000);
        assert_eq!(t.input_to_wire(), (3_000_000, 400_000));
    }
}
