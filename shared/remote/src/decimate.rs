//! Telemetry at a screen's rate, not the loop's: one sample per period,
//! the newest, on a fixed grid so the rate does not drift below the one
//! configured.

#[derive(Debug, Clone)]
pub struct Decimator {
    period_ns: u64,
    next_ns: Option<u64>,
}

impl Decimator {
    /// One sample per `1 / rate_hz` (a rate of 0 or below sends none).
    pub fn new(rate_hz: f64) -> Self {
        let period_ns = if rate_hz > 0.0 {
            (1e9 / rate_hz).round() as u64
        } else {
            u64::MAX
        };
        Self {
            period_ns: period_ns.max(1),
            next_ns: None,
        }
    }

    /// Whether a sample taken at `now_ns` goes out. A gap longer than a
    /// period restarts the grid at `now_ns` rather than bursting to catch up.
    pub fn due(&mut self, now_ns: u64) -> bool {
        if self.period_ns == u64::MAX {
            return false;
        }
        match self.next_ns {
            Some(next) if now_ns < next => false,
            Some(next) if now_ns < next.saturating_add(self.period_ns) => {
                self.next_ns = Some(next + self.period_ns);
                true
            }
            _ => {
                self.next_ns = Some(now_ns.saturating_add(self.period_ns));
                true
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_kilohertz_topic_goes_out_at_the_rate_configured() {
        for rate in [1.0, 10.0, 100.0, 250.0, 1000.0] {
            let mut d = Decimator::new(rate);
            // 10 s of samples every 1 ms, with a little jitter.
            let sent = (0..10_000u64)
                .filter(|i| d.due(i * 1_000_000 + (i % 7) * 20_000))
                .count();
            let expected = (rate * 10.0) as usize;
            assert!(
                sent.abs_diff(expected) <= 1,
                "{rate} Hz: {sent} sent, {expected} expected"
            );
        }
    }

    #[test]
    fn a_gap_restarts_the_grid_without_a_burst() {
        let mut d = Decimator::new(100.0);
        assert!(d.due(0));
        assert!(d.due(500_000_000), "after a 0.5 s gap");
        assert!(!d.due(501_000_000), "no catching up");
        assert!(d.due(510_000_000));
    }

    #[test]
    fn a_rate_of_zero_sends_nothing() {
        let mut d = Decimator::new(0.0);
        assert!(!(0..1000).any(|i| d.due(i * 1_000_000)));
    }
}
