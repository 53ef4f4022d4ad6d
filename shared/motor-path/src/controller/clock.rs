//! The cycle's own clock.

/// Each cycle's time and length, from the board's own clock: the board
/// samples at its timer's instants, while the CLOCK_MONOTONIC stamps
/// `motor-io` puts on its frames jitter by a fraction of a period (two
/// processes in between). Differentiating the reference sampled at jittery
/// stamps would turn that jitter into kicks through the schemes' rate
/// terms; the board's increments do not jitter. The cycle time follows the
/// stamps slowly (clock drift) and jumps only after a long stall.
#[derive(Debug, Default, Clone, Copy)]
pub struct CycleClock {
    now_ns: Option<f64>,
    board_time_us: Option<u32>,
}

impl CycleClock {
    /// Share of the cycle time's error to the stamps corrected per cycle.
    const GAIN: f64 = 0.01;
    /// The most one cycle's correction may be, ns (1 % of a period).
    const MAX_SLEW_NS: f64 = 10e3;
    /// Further off than this (the board restarted, or its clock jumped):
    /// jump to the stamp. A late read by `motor-io` is not: the board's
    /// clock already says when the frame was sampled.
    const RESYNC_NS: f64 = 50e6;
    /// The range of a cycle's `dt` for the schemes: a shorter board period
    /// is a glitch, a longer one (a stall) counts as the resync threshold.
    /// Up to it, `dt` is what the board's clock says, so the reference
    /// sampled at the cycle's time moves by what it really moved in the
    /// cycle's `dt`: a `dt` capped below the stall makes the reference seem
    /// to move faster than it did, and the lead terms would kick.
    const DT_RANGE_S: (f64, f64) = (0.2e-3, Self::RESYNC_NS * 1e-9);

    /// This cycle's time (ns) and length (s); `nominal_dt_s` for the first.
    /// The time advances by the board's whole increment, even when `dt` is
    /// capped: advanced by the cap alone, the cycle time would fall behind
    /// the board's by less than the resync threshold and take seconds to
    /// catch up, the reference sampled late all the while.
    pub fn tick(&mut self, stamp_ns: u64, board_time_us: u32, nominal_dt_s: f64) -> (u64, f64) {
        let advance_s = match self.board_time_us.replace(board_time_us) {
            Some(last) => f64::from(board_time_us.wrapping_sub(last)) * 1e-6,
            None => nominal_dt_s,
        };
        let stamp = stamp_ns as f64;
        let next = match self.now_ns {
            Some(t) => {
                let predicted = t + advance_s * 1e9;
                let error = stamp - predicted;
                if error.abs() > Self::RESYNC_NS {
                    stamp
                } else {
                    predicted + (Self::GAIN * error).clamp(-Self::MAX_SLEW_NS, Self::MAX_SLEW_NS)
                }
            }
            None => stamp,
        };
        self.now_ns = Some(next);
        let dt_s = advance_s.clamp(Self::DT_RANGE_S.0, Self::DT_RANGE_S.1);
        (next as u64, dt_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cycle_times_follow_the_board_clock_not_the_jittery_stamps() {
        let mut clock = CycleClock::default();
        let mut times = vec![];
        for k in 0..2000u64 {
            // motor-io reads each frame up to 0.4 ms late.
            let jitter_ns = (k * 7919 % 400) * 1000;
            let stamp = 1_000_000_000 + k * 1_000_000 + jitter_ns;
            times.push(clock.tick(stamp, (k * 1000) as u32, 1e-3));
        }
        for w in times[1..].windows(2) {
            assert!(
                (w[1].1 - 1e-3).abs() < 1e-12,
                "dt from the board: {}",
                w[1].1
            );
            let step_ns = w[1].0 as f64 - w[0].0 as f64;
            assert!(
                (step_ns - 1e6).abs() <= CycleClock::MAX_SLEW_NS + 1.0,
                "step {step_ns} ns"
            );
        }
    }

    #[test]
    fn a_lost_frame_is_a_longer_cycle_and_a_wrapped_board_clock_is_not_a_jump() {
        let mut clock = CycleClock::default();
        clock.tick(0, u32::MAX - 499, 1e-3);
        let (_, dt) = clock.tick(1_000_000, 500, 1e-3);
        assert!((dt - 1e-3).abs() < 1e-12, "across the wrap: {dt}");
        let (_, dt) = clock.tick(3_000_000, 2500, 1e-3);
        assert!((dt - 2e-3).abs() < 1e-12, "a frame lost: {dt}");
    }

    #[test]
    fn after_a_stall_the_cycle_lasts_what_the_board_says_and_the_time_keeps_pace() {
        let mut clock = CycleClock::default();
        clock.tick(1_000_000_000, 0, 1e-3);
        clock.tick(1_001_000_000, 1_000, 1e-3);
        // 23 ms without a frame: the whole machine stalled.
        let (t, dt) = clock.tick(1_024_000_000, 24_000, 1e-3);
        assert!((dt - 23e-3).abs() < 1e-12, "dt {dt}");
        assert!((t as f64 - 1.024e9).abs() < 1e3, "cycle time {t}");
        // A stall longer than the cap on dt: the time still keeps pace.
        let (t, dt) = clock.tick(1_115_000_000, 115_000, 1e-3);
        assert!((dt - CycleClock::RESYNC_NS * 1e-9).abs() < 1e-12, "dt {dt}");
        assert!((t as f64 - 1.115e9).abs() < 1e3, "cycle time {t}");
        // The board restarted (its clock went back): the time jumps to the
        // stamp and the cycle counts as the longest one; then it goes on.
        let (t, dt) = clock.tick(1_224_000_000, 10, 1e-3);
        assert!((dt - CycleClock::RESYNC_NS * 1e-9).abs() < 1e-12, "dt {dt}");
        assert_eq!(t, 1_224_000_000);
        let (t, dt) = clock.tick(1_225_000_000, 1_010, 1e-3);
        assert!((dt - 1e-3).abs() < 1e-12, "dt {dt}");
        assert!((t as f64 - 1.225e9).abs() < 1e3, "cycle time {t}");
    }
}
