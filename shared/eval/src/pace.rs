//! Whether a live recording kept real time, and repeating one that did not,
//! as a bench operator repeats a disturbed run: on a shared host the whole
//! machine stalls now and then (the rig has run at 680-930 Hz, and frozen
//! for up to 0.1 s), or the hypervisor takes one vCPU away for 0.1 s (the
//! processes there stop, the rig on the other goes on and its board relaxes
//! the tendons); such a recording shows the host, not the system.

use std::cmp::Ordering;
use std::fmt::Display;

/// Recordings made before one that fell behind real time is kept anyway.
pub const ATTEMPTS: u32 = 3;
/// A recording holding fewer of its expected 1 kHz samples than this share
/// fell behind real time.
const REAL_TIME_SHARE: f64 = 0.95;
/// A recording whose commander left more of the board's cycles than this
/// share unanswered fell behind real time, however well the rig kept it.
const MAX_MISSED_SHARE: f64 = 0.01;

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
    /// Board cycles the commander did not answer in time, per cycle: the
    /// board held the set-point before. A calibration sweep fits the servo
    /// to the set-points as if each came in its cycle, so a late commander
    /// (its vCPU taken away, the rig's running on) distorts the fit.
    pub missed_share: f64,
}

/// Whether a `motor/state` sample with `board_flags`, at scenario time
/// `time_s` of a run of `duration_s`, is a board cycle of that run timed
/// out: the one rule the live experiment and `capstan report` count by.
pub fn board_timed_out(board_flags: u8, time_s: f64, duration_s: f64) -> bool {
    board::BoardFlags(board_flags).has(board::BoardFlags::HEARTBEAT_TIMEOUT)
        && (0.0..duration_s).contains(&time_s)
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
            missed_share: 0.0,
        }
    }

    /// The same, with `board_timeouts` board cycles timed out.
    pub fn with_board_timeouts(self, board_timeouts: u64) -> Self {
        Self {
            board_timeouts,
            ..self
        }
    }

    /// The same, with `missed` of `cycles` board cycles unanswered.
    pub fn with_missed_answers(self, missed: u64, cycles: usize) -> Self {
        Self {
            missed_share: missed as f64 / cycles.max(1) as f64,
            ..self
        }
    }

    /// Kept real time: enough samples, no gap over `max_gap_s`, the board
    /// never timed out, and its cycles were answered.
    pub fn kept(&self, max_gap_s: f64) -> bool {
        self.share >= REAL_TIME_SHARE
            && self.largest_gap_s <= max_gap_s
            && self.board_timeouts == 0
            && self.missed_share <= MAX_MISSED_SHARE
    }
}

impl Pace {
    /// Closer to real time than `other`: the board relaxed the tendons
    /// fewer times, else fewer of its cycles went unanswered, else more of
    /// the samples came, else a shorter gap.
    pub fn less_disturbed(&self, other: &Pace) -> bool {
        let order = other
            .board_timeouts
            .cmp(&self.board_timeouts)
            .then(other.missed_share.total_cmp(&self.missed_share))
            .then(self.share.total_cmp(&other.share))
            .then(other.largest_gap_s.total_cmp(&self.largest_gap_s));
        order == Ordering::Greater
    }
}

impl Pace {
    /// What a disturbed recording's pace says happened: a commander that
    /// fell silent (a crashed or restarted controller) times the board
    /// out, which a slow machine alone does not.
    pub fn cause(&self) -> &'static str {
        if self.board_timeouts > 0 {
            "the board timed out: its commander fell silent (a controller or motor-io crashed or restarted)"
        } else if self.missed_share > 0.0 {
            "the commander answered the board late"
        } else {
            "the machine did not keep real time"
        }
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
        if self.missed_share > 0.0 {
            write!(
                f,
                ", {:.1} % of its cycles unanswered",
                100.0 * self.missed_share
            )?;
        }
        Ok(())
    }
}

/// A recording repeated until it kept real time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Repeated<T> {
    pub recording: T,
    pub pace: Pace,
    /// Which attempt was kept (from 1).
    pub kept_attempt: u32,
    /// The attempts made.
    pub attempts: u32,
}

/// Which of a run's recordings, in the order made, stands for it: the
/// last that kept real time (a repeat stops there), else the least
/// disturbed (the first of equals). `None` for no recordings.
pub fn kept_index(paces: impl IntoIterator<Item = Pace>, max_gap_s: f64) -> Option<usize> {
    let mut kept: Option<(usize, Pace)> = None;
    for (i, pace) in paces.into_iter().enumerate() {
        let better = match kept {
            None => true,
            Some((_, k)) if k.kept(max_gap_s) => pace.kept(max_gap_s),
            Some((_, k)) => pace.kept(max_gap_s) || pace.less_disturbed(&k),
        };
        if better {
            kept = Some((i, pace));
        }
    }
    kept.map(|(i, _)| i)
}

/// Records (`record(attempt)`) until a recording kept real time, at most
/// [`ATTEMPTS`] times. When none did, the least disturbed is kept, with a
/// warning (the last attempt is not the best one to keep). `what` names
/// the recording in the messages.
pub fn repeat_until_kept<T, E>(
    what: &dyn Display,
    max_gap_s: f64,
    mut record: impl FnMut(u32) -> Result<(T, Pace), E>,
) -> Result<Repeated<T>, E> {
    let mut made: Vec<(T, Pace)> = Vec::new();
    for attempt in 1..=ATTEMPTS {
        let (recording, pace) = record(attempt)?;
        made.push((recording, pace));
        if pace.kept(max_gap_s) {
            break;
        }
        eprintln!("{what}: {pace} ({})", pace.cause());
    }
    let attempts = made.len() as u32;
    let i = kept_index(made.iter().map(|(_, p)| *p), max_gap_s).expect("ATTEMPTS > 0");
    let (recording, pace) = made.swap_remove(i);
    if !pace.kept(max_gap_s) {
        eprintln!(
            "warning: kept {what} with {pace}, the least disturbed of {attempts} (attempt {})",
            i + 1
        );
    }
    Ok(Repeated {
        recording,
        pace,
        kept_attempt: i as u32 + 1,
        attempts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_timed_out_board_is_blamed_on_its_silent_commander_not_the_machine() {
        let steady = Pace::of((1..=1000).map(|k| k as f64 * 1e-3), 1.0);
        assert!(steady.cause().contains("real time"));
        let crashed = steady.with_board_timeouts(50);
        assert!(
            crashed.cause().contains("commander fell silent"),
            "{}",
            crashed.cause()
        );
        let late = Pace {
            missed_share: 0.01,
            ..steady
        };
        assert!(late.cause().contains("late"), "{}", late.cause());
    }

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
        assert!(steady.with_missed_answers(10, 1000).kept(0.025));
        let late = steady.with_missed_answers(11, 1000);
        assert!(!late.kept(0.025), "over 1 % unanswered");
        assert!(late.to_string().contains("1.1 % of its cycles unanswered"));
        // Fewer unanswered cycles come before more samples.
        assert!(steady.less_disturbed(&late) && !late.less_disturbed(&steady));
        let thin = Pace::of((0..900).map(|k| k as f64 * 1e-3), 1.0);
        assert!(thin.less_disturbed(&late));
    }

    #[test]
    fn a_recording_is_repeated_until_it_kept_real_time() {
        let paces = [0.5, 0.99];
        let kept = repeat_until_kept(&"a test", 1.0, |attempt| {
            let share = paces[attempt as usize - 1];
            Ok::<_, ()>((
                attempt * 10,
                Pace {
                    share,
                    ..Pace::default()
                },
            ))
        })
        .unwrap();
        assert_eq!(
            (kept.recording, kept.kept_attempt, kept.attempts),
            (20, 2, 2)
        );
        assert_eq!(kept.pace.share, 0.99);
        let paces = [0.92, 0.86, 0.76];
        let kept = repeat_until_kept(&"a slow test", 1.0, |attempt| {
            let share = paces[attempt as usize - 1];
            Ok::<_, ()>((
                attempt,
                Pace {
                    share,
                    ..Pace::default()
                },
            ))
        })
        .unwrap();
        assert_eq!(kept.attempts, ATTEMPTS, "every attempt was made");
        assert_eq!(kept.kept_attempt, 1, "the least disturbed is kept");
        assert_eq!((kept.recording, kept.pace.share), (1, 0.92));
    }

    #[test]
    fn fewer_board_timeouts_then_more_samples_then_a_shorter_gap_is_less_disturbed() {
        let pace = |share, largest_gap_s, board_timeouts| Pace {
            share,
            largest_gap_s,
            board_timeouts,
            missed_share: 0.0,
        };
        assert!(pace(0.80, 0.1, 0).less_disturbed(&pace(0.99, 0.01, 1)));
        assert!(pace(0.93, 0.1, 0).less_disturbed(&pace(0.92, 0.01, 0)));
        assert!(pace(0.93, 0.02, 0).less_disturbed(&pace(0.93, 0.03, 0)));
        assert!(!pace(0.93, 0.02, 0).less_disturbed(&pace(0.93, 0.02, 0)));
    }

    #[test]
    fn the_last_kept_recording_stands_else_the_least_disturbed() {
        let share = |share| Pace {
            share,
            ..Pace::default()
        };
        let of = |shares: &[f64]| kept_index(shares.iter().map(|&s| share(s)), 1.0);
        assert_eq!(
            of(&[0.99, 0.5, 0.98]),
            Some(2),
            "the last that kept real time"
        );
        assert_eq!(of(&[0.9, 0.99, 0.5]), Some(1));
        assert_eq!(of(&[0.9, 0.92, 0.92]), Some(1), "the first of equals");
        assert_eq!(of(&[]), None);
    }
}
