//! Whether a live recording kept real time, and repeating one that did not,
//! as a bench operator repeats a disturbed run: on a shared host the whole
//! machine stalls now and then (the rig has run at 680-930 Hz, and frozen
//! for up to 0.1 s), or the hypervisor takes one vCPU away for 0.1 s (the
//! processes there stop, the rig on the other goes on and its board relaxes
//! the tendons); such a recording shows the host, not the system.

use anyhow::Result;
use std::fmt::Display;

/// Recordings made before one that fell behind real time is kept anyway.
pub const ATTEMPTS: u32 = 3;
/// A recording holding fewer of its expected 1 kHz samples than this share
/// fell behind real time.
const REAL_TIME_SHARE: f64 = 0.95;

/// How a recording kept pace with the wall.
#[derive(Debug, Default, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Pace {
    /// Samples recorded per sample expected at 1 kHz.
    pub share: f64,
    /// The longest time between two recorded samples, s.
    pub largest_gap_s: f64,
    /// Board cycles flagged by its heartbeat timeout: the PC side fell
    /// silent for over 50 ms and the board relaxed the tendons.
    pub board_timeouts: u64,
}

impl Pace {
    /// The pace of samples stamped `times_s` (ascending) over `duration_s`.
    pub fn of(times_s: impl IntoIterator<Item = f64>, duration_s: f64) -> Self {
        let (mut count, mut last, mut largest_gap_s) = (0usize, None::<f64>, 0.0_f64);
        for t in times_s {
            if let Some(l) = last {
                largest_gap_s = largest_gap_s.max(t - l);
            }
            last = Some(t);
            count += 1;
        }
        Self {
            share: count as f64 / (duration_s * 1e3),
            largest_gap_s,
            board_timeouts: 0,
        }
    }

    /// The same, with `board_timeouts` board cycles timed out.
    pub fn with_board_timeouts(self, board_timeouts: u64) -> Self {
        Self {
            board_timeouts,
            ..self
        }
    }

    /// Kept real time: enough samples, no gap over `max_gap_s`, and the
    /// board never timed out.
    pub fn kept(&self, max_gap_s: f64) -> bool {
        self.share >= REAL_TIME_SHARE && self.largest_gap_s <= max_gap_s && self.board_timeouts == 0
    }
}

impl Display for Pace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.0} % of its 1 kHz samples, the longest gap {:.0} ms",
            100.0 * self.share,
            1e3 * self.largest_gap_s
        )?;
        if self.board_timeouts > 0 {
            write!(
                f,
                ", {} board cycles timed out (the tendons relaxed)",
                self.board_timeouts
            )?;
        }
        Ok(())
    }
}

/// Records (`record(attempt)`) until a recording kept real time, at most
/// [`ATTEMPTS`] times; the last is kept either way, with a warning. `what`
/// names the recording in the messages. Returns it and the attempts taken.
pub fn repeat_until_kept<T>(
    what: &dyn Display,
    max_gap_s: f64,
    mut record: impl FnMut(u32) -> Result<(T, Pace)>,
) -> Result<(T, Pace, u32)> {
    let mut attempt = 1;
    loop {
        let (recording, pace) = record(attempt)?;
        if pace.kept(max_gap_s) {
            return Ok((recording, pace, attempt));
        }
        if attempt == ATTEMPTS {
            eprintln!("warning: kept {what} with {pace}: the machine did not keep real time");
            return Ok((recording, pace, attempt));
        }
        eprintln!("{what}: {pace} (the machine did not keep real time); recording it again");
        attempt += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pace_counts_samples_and_finds_the_longest_gap() {
        let times = (0..1000)
            .map(|k| k as f64 * 1e-3)
            .filter(|&t| !(0.5..0.56).contains(&t));
        let pace = Pace::of(times, 1.0);
        assert!((pace.share - 0.94).abs() < 1e-9, "{pace:?}");
        assert!((pace.largest_gap_s - 0.061).abs() < 1e-9, "{pace:?}");
        assert!(!pace.kept(f64::INFINITY), "too few samples");
        let steady = Pace::of((0..1000).map(|k| k as f64 * 1e-3), 1.0);
        assert!(steady.kept(0.025) && !steady.kept(0.5e-3));
        let relaxed = steady.with_board_timeouts(3);
        assert!(!relaxed.kept(0.025));
        assert!(relaxed.to_string().contains("3 board cycles timed out"));
    }

    #[test]
    fn a_recording_is_repeated_until_it_kept_real_time() {
        let paces = [0.5, 0.99];
        let (value, pace, attempts) = repeat_until_kept(&"a test", 1.0, |attempt| {
            let share = paces[attempt as usize - 1];
            Ok((
                attempt * 10,
                Pace {
                    share,
                    ..Pace::default()
                },
            ))
        })
        .unwrap();
        assert_eq!((value, attempts), (20, 2));
        assert_eq!(pace.share, 0.99);
        let (_, _, attempts) = repeat_until_kept(&"a slow test", 1.0, |_| {
            Ok((
                (),
                Pace {
                    share: 0.5,
                    ..Pace::default()
                },
            ))
        })
        .unwrap();
        assert_eq!(attempts, ATTEMPTS, "the last one is kept");
    }
}
