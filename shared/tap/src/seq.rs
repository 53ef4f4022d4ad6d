//! Sample loss from sequence numbers, per publisher.

use std::collections::HashMap;

/// Counts the samples a subscriber never saw, from the gaps in each
/// publisher's sequence numbers. A number that goes back means the
/// publisher restarted: counting starts afresh, nothing is charged.
#[derive(Debug, Default, Clone)]
pub struct SeqTracker {
    last: HashMap<u128, u64>,
    received: u64,
    lost: u64,
    gaps: u64,
}

impl SeqTracker {
    /// Records `seq` from `publisher`; returns the samples lost just before it.
    pub fn observe(&mut self, publisher: u128, seq: u64) -> u64 {
        self.received += 1;
        let missing = match self.last.insert(publisher, seq) {
            Some(last) if seq > last => seq - last - 1,
            _ => 0,
        };
        if missing > 0 {
            self.gaps += 1;
            self.lost += missing;
        }
        missing
    }

    pub fn received(&self) -> u64 {
        self.received
    }

    /// Samples missing between received ones.
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// Runs of missing samples.
    pub fn gaps(&self) -> u64 {
        self.gaps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn consecutive_numbers_lose_nothing() {
        let mut t = SeqTracker::default();
        for s in 1..=100 {
            assert_eq!(t.observe(7, s), 0);
        }
        assert_eq!((t.received(), t.lost(), t.gaps()), (100, 0, 0));
    }

    #[test]
    fn a_gap_counts_the_missing_samples() {
        let mut t = SeqTracker::default();
        t.observe(1, 1);
        assert_eq!(t.observe(1, 5), 3);
        t.observe(1, 6);
        assert_eq!(t.observe(1, 8), 1);
        assert_eq!((t.lost(), t.gaps()), (4, 2));
    }

    #[test]
    fn publishers_are_counted_apart_and_restarts_are_not_loss() {
        let mut t = SeqTracker::default();
        t.observe(1, 10);
        t.observe(2, 1);
        t.observe(1, 11);
        t.observe(2, 2);
        // Publisher 1 restarted.
        assert_eq!(t.observe(1, 1), 0);
        assert_eq!(t.lost(), 0);
    }
}
