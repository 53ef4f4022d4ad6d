//! A module's health from its read results, as PX4's drivers keep it: a
//! failed read is tolerated, repeated failures mean the part is wedged (or
//! gone) and must be reset, and the module counts as failed until a reset
//! and a read succeed again.

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Health {
    Ok,
    /// Some recent reads failed; the module still answers.
    Degraded,
    /// Too many failures in a row: reset and re-init before trusting it.
    Failed,
}

#[derive(Debug, Clone)]
pub struct Supervisor {
    failures_before_reset: u32,
    consecutive_failures: u32,
    failed: bool,
    /// Since start: every failure and every reset asked for.
    pub total_failures: u64,
    pub resets: u64,
}

impl Supervisor {
    pub fn new(failures_before_reset: u32) -> Self {
        Self {
            failures_before_reset: failures_before_reset.max(1),
            consecutive_failures: 0,
            failed: false,
            total_failures: 0,
            resets: 0,
        }
    }

    pub fn success(&mut self) {
        self.consecutive_failures = 0;
        self.failed = false;
    }

    /// Records a failure; true when the module should be reset now.
    pub fn failure(&mut self) -> bool {
        self.total_failures += 1;
        self.consecutive_failures += 1;
        if self.consecutive_failures >= self.failures_before_reset {
            self.consecutive_failures = 0;
            self.failed = true;
            self.resets += 1;
            return true;
        }
        false
    }

    pub fn health(&self) -> Health {
        match (self.failed, self.consecutive_failures) {
            (true, _) => Health::Failed,
            (false, 0) => Health::Ok,
            _ => Health::Degraded,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeated_failures_ask_for_a_reset_and_a_success_clears_it() {
        let mut s = Supervisor::new(3);
        assert!(!s.failure());
        assert_eq!(s.health(), Health::Degraded);
        s.success();
        assert_eq!(s.health(), Health::Ok);
        assert!(!s.failure() && !s.failure());
        assert!(s.failure(), "the third in a row resets");
        assert_eq!(s.health(), Health::Failed);
        assert!(!s.failure(), "counting starts again after a reset");
        assert_eq!(s.health(), Health::Failed);
        s.success();
        assert_eq!((s.health(), s.resets, s.total_failures), (Health::Ok, 1, 5));
    }
}
