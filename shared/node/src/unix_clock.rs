//! CLOCK_MONOTONIC (every sample's clock) to Unix time (what viewers such
//! as Foxglove show), by the offset between the two when the clock was
//! taken: a later step of the wall clock does not bend a run's timeline.

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UnixClock {
    offset_ns: i128,
}

impl UnixClock {
    /// The offset now.
    pub fn now() -> Self {
        let unix_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as i128);
        Self::with_offset(unix_ns - i128::from(crate::monotonic_ns()))
    }

    pub fn with_offset(offset_ns: i128) -> Self {
        Self { offset_ns }
    }

    /// The Unix time of a CLOCK_MONOTONIC instant, ns (clamped to u64).
    pub fn unix_ns(&self, monotonic_ns: u64) -> u64 {
        (i128::from(monotonic_ns) + self.offset_ns).clamp(0, i128::from(u64::MAX)) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_monotonic_instant_maps_by_the_offset() {
        let clock = UnixClock::now();
        let unix_now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as u64;
        let mapped = clock.unix_ns(crate::monotonic_ns());
        assert!(
            mapped.abs_diff(unix_now) < 1_000_000_000,
            "{mapped} vs {unix_now}"
        );
        assert_eq!(UnixClock::with_offset(-10).unix_ns(5), 0);
        assert_eq!(UnixClock::with_offset(7).unix_ns(5), 12);
    }
}
