//! What a scheme inherits when it replaces another at a cycle boundary: the
//! last command, and how each tendon last travelled. A model with
//! hysteresis cannot tell from one reading which branch of its loop the
//! tendon is on; the proximal path since the last reversal can.

use crate::{Command, DOFS};

/// The inheritance of a hot swap or a lease take-over.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Handover {
    /// The replaced scheme's last command: the next continues from it.
    pub command: Command,
    /// Each tendon's proximal path since its last reversal.
    pub travel: [Travel; DOFS],
}

/// A move back by less than this is encoder noise, not a reversal: three
/// counts of the board's 7.7 um encoder.
const REVERSAL_M: f64 = 23e-6;

/// The proximal path of one tendon since it last turned, from its measured
/// positions.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Travel {
    leg: Leg,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
enum Leg {
    #[default]
    Unseen,
    /// Not moved by more than the noise since first seen.
    Resting { at_m: f64 },
    /// Moving from where it last turned, the furthest it has come so far.
    Moving { turned_at_m: f64, furthest_m: f64 },
}

impl Travel {
    /// Takes one measured proximal position; non-finite ones are skipped.
    pub fn observe(&mut self, chi_in_m: f64) {
        if !chi_in_m.is_finite() {
            return;
        }
        self.leg = match self.leg {
            Leg::Unseen => Leg::Resting { at_m: chi_in_m },
            Leg::Resting { at_m } if (chi_in_m - at_m).abs() > REVERSAL_M => Leg::Moving {
                turned_at_m: at_m,
                furthest_m: chi_in_m,
            },
            Leg::Moving {
                turned_at_m,
                furthest_m,
            } => {
                let sign = (furthest_m - turned_at_m).signum();
                if (chi_in_m - furthest_m) * sign > 0.0 {
                    Leg::Moving {
                        turned_at_m,
                        furthest_m: chi_in_m,
                    }
                } else if (furthest_m - chi_in_m) * sign > REVERSAL_M {
                    Leg::Moving {
                        turned_at_m: furthest_m,
                        furthest_m: chi_in_m,
                    }
                } else {
                    self.leg
                }
            }
            leg => leg,
        };
    }

    /// Signed input travel since the last reversal: positive pulling,
    /// negative releasing, zero before the first move.
    pub fn since_reversal_m(&self) -> f64 {
        match self.leg {
            Leg::Moving {
                turned_at_m,
                furthest_m,
            } => furthest_m - turned_at_m,
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn after(path_m: &[f64]) -> Travel {
        let mut t = Travel::default();
        for &x in path_m {
            t.observe(x);
        }
        t
    }

    #[test]
    fn a_tendon_not_yet_moved_has_no_travel() {
        assert_eq!(Travel::default().since_reversal_m(), 0.0);
        assert_eq!(after(&[1e-3, 1.01e-3, 0.99e-3]).since_reversal_m(), 0.0);
    }

    #[test]
    fn travel_counts_from_the_last_reversal() {
        let up_then_down = after(&[0.0, 2e-3, 5e-3, 4e-3, 3.5e-3]);
        assert!((up_then_down.since_reversal_m() + 1.5e-3).abs() < 1e-12);
        let up = after(&[0.0, 1e-3, 3e-3]);
        assert!((up.since_reversal_m() - 3e-3).abs() < 1e-12);
    }

    #[test]
    fn noise_and_gaps_do_not_turn_the_tendon() {
        // Encoder jitter of two counts on the way up, then a non-finite
        // reading: still pulling, from where it started.
        let jitter = after(&[0.0, 1e-3, 0.985e-3, 1.2e-3, f64::NAN, 1.19e-3]);
        assert!((jitter.since_reversal_m() - 1.2e-3).abs() < 1e-12);
    }
}
