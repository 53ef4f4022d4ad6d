//! Operator input that arrives late is dropped, never applied late. The
//! sender stamps its input with its wall clock (consoles and the SBC keep
//! theirs in step, by NTP or PTP); input from further in the future than
//! the limit is refused too, since a clock running ahead would otherwise
//! pass stale input as fresh.

/// Input older than this, by its sender's stamp, is stale.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Freshness {
    pub max_age_ns: u64,
}

/// Why an input was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Stale {
    #[error("stale: sent {:.1} ms ago, the limit is {:.1} ms", *age_ns as f64 * 1e-6, *max_age_ns as f64 * 1e-6)]
    Late { age_ns: u64, max_age_ns: u64 },
    #[error("stamped {:.1} ms in the future: the sender's clock and this one disagree", *ahead_ns as f64 * 1e-6)]
    Ahead { ahead_ns: u64 },
}

impl Freshness {
    pub fn from_ms(max_age_ms: u64) -> Self {
        Self {
            max_age_ns: max_age_ms.saturating_mul(1_000_000),
        }
    }

    /// The input's age, if it may still be applied.
    pub fn check(&self, sent_unix_ns: u64, now_unix_ns: u64) -> Result<u64, Stale> {
        if sent_unix_ns > now_unix_ns {
            let ahead_ns = sent_unix_ns - now_unix_ns;
            return if ahead_ns > self.max_age_ns {
                Err(Stale::Ahead { ahead_ns })
            } else {
                Ok(0)
            };
        }
        let age_ns = now_unix_ns - sent_unix_ns;
        if age_ns > self.max_age_ns {
            return Err(Stale::Late {
                age_ns,
                max_age_ns: self.max_age_ns,
            });
        }
        Ok(age_ns)
    }
}

/// CLOCK_REALTIME in ns since the UNIX epoch: the clock both ends share.
pub fn unix_now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn input_within_the_limit_passes_with_its_age() {
        let f = Freshness::from_ms(150);
        assert_eq!(f.check(1_000 * MS, 1_100 * MS), Ok(100 * MS));
        assert_eq!(f.check(1_000 * MS, 1_150 * MS), Ok(150 * MS));
    }

    #[test]
    fn late_input_is_stale_and_says_by_how_much() {
        let e = Freshness::from_ms(150)
            .check(1_000 * MS, 1_151 * MS)
            .unwrap_err();
        assert!(matches!(e, Stale::Late { age_ns, .. } if age_ns == 151 * MS));
        assert!(e.to_string().contains("151.0 ms ago"), "{e}");
    }

    #[test]
    fn a_clock_far_ahead_is_refused_a_little_ahead_is_fresh() {
        let f = Freshness::from_ms(150);
        assert_eq!(f.check(1_010 * MS, 1_000 * MS), Ok(0));
        assert!(matches!(
            f.check(1_200 * MS, 1_000 * MS),
            Err(Stale::Ahead { .. })
        ));
    }
}
