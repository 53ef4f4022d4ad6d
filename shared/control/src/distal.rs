//! What the ADS-based schemes share: the distal estimate from the lookup
//! table, a history of the controller's own regressors to match the delayed
//! ADS samples against, and the integral action on the distal tracking error.

use crate::lookup::LookupTable;
use models::Direction;

/// Cycles of history kept to match delayed ADS samples (0.5 s at 1 kHz).
const HISTORY: usize = 512;
/// Bound on the distal integral correction.
const TRACK_LIMIT_M: f64 = 2e-3;
/// Longest gap between ADS samples that still counts as continuous.
const MAX_ADS_GAP_S: f64 = 0.1;
/// The ADS's noise in distal displacement (about three standard deviations
/// of its angle noise): an error within it says nothing, one beyond it
/// shows which side of the dead zone the tendon lies on.
pub const ADS_NOISE_M: f64 = 0.1e-3;

/// One cycle's record; `R` is the scheme's own regressor.
#[derive(Debug, Clone, Copy, Default)]
struct Entry<R> {
    time_s: f64,
    chi_ref_m: f64,
    regressor: R,
}

/// A delayed ADS sample matched to the cycle it was sampled in.
#[derive(Debug, Clone, Copy)]
pub struct Observation<R> {
    /// Distal displacement estimated from the bending angle.
    pub chi_out_m: f64,
    /// The reference of the matched cycle.
    pub chi_ref_m: f64,
    pub regressor: R,
    /// Time since the previous sample (zero for the first, bounded after a
    /// gap): what a law integrating over samples weighs this one by.
    pub interval_s: f64,
}

impl<R> Observation<R> {
    /// Which way the tendon must slide to bring the tip to the reference,
    /// if the sample shows it clearly off: a tip above the reference lies
    /// on the release branch, one below on the pull branch.
    pub fn slide_toward_reference(&self) -> Option<Direction> {
        let error_m = self.chi_ref_m - self.chi_out_m;
        if error_m > ADS_NOISE_M {
            Some(Direction::Pull)
        } else if error_m < -ADS_NOISE_M {
            Some(Direction::Release)
        } else {
            None
        }
    }
}

#[derive(Debug, Clone)]
pub struct DistalTracker<R> {
    lookup: LookupTable,
    k_track_per_s: f64,
    history: Box<[Entry<R>]>,
    head: usize,
    recorded: usize,
    track_m: f64,
    last_sample_s: Option<f64>,
}

impl<R: Copy + Default> DistalTracker<R> {
    pub fn new(lookup: LookupTable, k_track_per_s: f64) -> Self {
        Self {
            lookup,
            k_track_per_s,
            history: vec![Entry::default(); HISTORY].into_boxed_slice(),
            head: 0,
            recorded: 0,
            track_m: 0.0,
            last_sample_s: None,
        }
    }

    /// The correction to add to the reference: the distal error's integral.
    pub fn track_m(&self) -> f64 {
        self.track_m
    }

    pub fn lookup(&self) -> &LookupTable {
        &self.lookup
    }

    pub fn record(&mut self, time_s: f64, chi_ref_m: f64, regressor: R) {
        self.history[self.head] = Entry {
            time_s,
            chi_ref_m,
            regressor,
        };
        self.head = (self.head + 1) % HISTORY;
        self.recorded = (self.recorded + 1).min(HISTORY);
    }

    fn entry_at(&self, time_s: f64) -> Option<Entry<R>> {
        (1..=self.recorded)
            .map(|back| self.history[(self.head + HISTORY - back) % HISTORY])
            .find(|e| e.time_s <= time_s + 1e-9)
    }

    /// Takes one ADS bending angle: updates the distal integral when
    /// `integrate` says so for the matched cycle's regressor, and returns
    /// the observation matched to its sampling time.
    pub fn observe(
        &mut self,
        sample_time_s: f64,
        theta_rad: f64,
        integrate: impl FnOnce(&R) -> bool,
    ) -> Option<Observation<R>> {
        if !theta_rad.is_finite() || !sample_time_s.is_finite() {
            return None;
        }
        let entry = self.entry_at(sample_time_s)?;
        let interval_s = self
            .last_sample_s
            .map_or(0.0, |t| (sample_time_s - t).clamp(0.0, MAX_ADS_GAP_S));
        self.last_sample_s = Some(sample_time_s);
        let chi_out_m = self.lookup.chi_out_m(theta_rad);
        if integrate(&entry.regressor) {
            self.track_m = (self.track_m
                + self.k_track_per_s * (entry.chi_ref_m - chi_out_m) * interval_s)
                .clamp(-TRACK_LIMIT_M, TRACK_LIMIT_M);
        }
        Some(Observation {
            chi_out_m,
            chi_ref_m: entry.chi_ref_m,
            regressor: entry.regressor,
            interval_s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tracker() -> DistalTracker<f64> {
        let lookup = LookupTable::new(vec![0.0, 2.0], vec![0.0, 7e-3], vec![8.0, 10.0]).unwrap();
        DistalTracker::new(lookup, 2.0)
    }

    #[test]
    fn matches_delayed_samples_to_their_cycle() {
        let mut t = tracker();
        for k in 0..100 {
            t.record(k as f64 * 1e-3, 3e-3, k as f64);
        }
        let obs = t.observe(0.0704, 1.0, |_| true).unwrap();
        assert_eq!(
            obs.regressor, 70.0,
            "the cycle at or before the sample time"
        );
        assert!((obs.chi_out_m - 3.5e-3).abs() < 1e-15);
    }

    #[test]
    fn integrates_distal_error_and_ignores_bad_samples() {
        let mut t = tracker();
        for k in 0..100 {
            t.record(k as f64 * 1e-3, 3e-3, 0.0);
        }
        assert_eq!(t.observe(0.05, 0.0, |_| true).unwrap().interval_s, 0.0);
        let second = t.observe(0.06, 0.0, |_| true).unwrap();
        assert!((second.interval_s - 0.01).abs() < 1e-12);
        // 2/s * 3 mm * 10 ms.
        assert!((t.track_m() - 6e-5).abs() < 1e-12);
        assert!(t.observe(0.07, f64::NAN, |_| true).is_none());
        assert!((t.track_m() - 6e-5).abs() < 1e-12);
        // Told not to, it matches the sample but leaves the integral.
        assert!(t.observe(0.08, 0.0, |_| false).is_some());
        assert!((t.track_m() - 6e-5).abs() < 1e-12);
    }

    #[test]
    fn a_tip_clearly_off_the_reference_shows_the_branch() {
        let at = |chi_out_m: f64| Observation {
            chi_out_m,
            chi_ref_m: 1e-3,
            regressor: (),
            interval_s: 0.08,
        };
        assert_eq!(
            at(1.5e-3).slide_toward_reference(),
            Some(Direction::Release)
        );
        assert_eq!(at(0.5e-3).slide_toward_reference(), Some(Direction::Pull));
        assert_eq!(
            at(1.05e-3).slide_toward_reference(),
            None,
            "within the noise"
        );
    }
}
