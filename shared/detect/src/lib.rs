//! Detects changes of the insertion tube's configuration from the measured
//! accumulated bend angle `Phi_L`: a two-sided CUSUM on the deviation from
//! the settled value raises the alarm within a few samples of a real move
//! and almost never on noise; the onset is dated back to where the CUSUM
//! last left zero; hysteresis declares the tube settled again only once the
//! measurement has stayed in a narrow band for a while, and the new settled
//! value becomes the reference. Slow drift (an ADS heading bias) is
//! followed while settled, not mistaken for a move.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DetectorParams {
    /// Standard deviation of one `Phi_L` sample, rad.
    pub noise_rad: f64,
    /// CUSUM allowance, in noise standard deviations per sample.
    pub allowance_sigma: f64,
    /// CUSUM alarm threshold, in noise standard deviations.
    pub threshold_sigma: f64,
    /// Settled again after this long inside the band.
    pub settle_s: f64,
    /// Half-width of the settling band, in noise standard deviations.
    pub settle_band_sigma: f64,
    /// Time constant with which the settled value follows slow drift.
    pub drift_tau_s: f64,
    /// For this long after settling, the settled value follows with the
    /// shorter `young_tau_s`: after a fast move the ADS's fused heading
    /// still converges by a degree or two over a second or so, which a
    /// slow follower would mistake for a new change.
    pub young_s: f64,
    pub young_tau_s: f64,
}

impl Default for DetectorParams {
    /// For the ADS at 100 Hz or more with about 1 deg of noise per sample.
    fn default() -> Self {
        Self {
            noise_rad: 1.0_f64.to_radians(),
            allowance_sigma: 1.0,
            threshold_sigma: 8.0,
            settle_s: 0.3,
            settle_band_sigma: 4.0,
            drift_tau_s: 2.0,
            young_s: 2.0,
            young_tau_s: 0.3,
        }
    }
}

impl DetectorParams {
    /// For the fused ADS at 200 Hz (the `ads` service, and offline runs
    /// that sense like it): the motors' field on the proximal module moves
    /// the fused heading by about a degree, and at 1 deg of assumed noise
    /// the detector raised false alarms on the live rig.
    pub fn for_fused_ads() -> Self {
        Self {
            noise_rad: 2.0_f64.to_radians(),
            ..Self::default()
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Phase {
    Settled,
    Changing,
}

/// What the detector reports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Event {
    /// A change started at `onset_s` (before the alarm, which is now).
    Onset { onset_s: f64, from_rad: f64 },
    /// The tube settled at `phi_l_rad`, `magnitude_rad` from before.
    Settled {
        at_s: f64,
        phi_l_rad: f64,
        magnitude_rad: f64,
    },
}

#[derive(Debug, Clone)]
pub struct ChangeDetector {
    p: DetectorParams,
    phase: Phase,
    reference_rad: Option<f64>,
    last_time_s: Option<f64>,
    g_up: f64,
    g_down: f64,
    /// When each CUSUM last left zero: the onset estimate.
    up_since_s: f64,
    down_since_s: f64,
    onset_s: f64,
    /// While changing: the band the samples must stay in, and since when.
    band: Option<(f64, f64)>,
    /// The latest samples: the new settled value is their mean.
    recent: [f64; RECENT],
    recent_len: usize,
    /// How long the tube has been settled.
    settled_for_s: f64,
}

/// Samples averaged into a settled value.
const RECENT: usize = 16;

impl ChangeDetector {
    pub fn new(params: DetectorParams) -> Self {
        Self {
            p: params,
            // Start by settling: the first reference is a mean, not one
            // noisy sample.
            phase: Phase::Changing,
            reference_rad: None,
            last_time_s: None,
            g_up: 0.0,
            g_down: 0.0,
            up_since_s: 0.0,
            down_since_s: 0.0,
            onset_s: f64::NEG_INFINITY,
            band: None,
            recent: [0.0; RECENT],
            recent_len: 0,
            settled_for_s: 0.0,
        }
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The settled value (the last one while changing).
    pub fn reference_rad(&self) -> Option<f64> {
        self.reference_rad
    }

    /// `Phi_L` as a consumer should take it now: the settled value, or
    /// while a change is under way the newest measurement, so the consumer
    /// follows the move as it happens.
    pub fn current_rad(&self, measured_rad: f64) -> f64 {
        match (self.phase, self.reference_rad) {
            (Phase::Settled, Some(r)) => r,
            _ => measured_rad,
        }
    }

    /// The onset of the current or last change.
    pub fn onset_s(&self) -> f64 {
        self.onset_s
    }

    /// One `Phi_L` sample at `time_s`; non-finite samples are skipped.
    pub fn update(&mut self, time_s: f64, phi_l_rad: f64) -> Option<Event> {
        if !(phi_l_rad.is_finite() && time_s.is_finite()) {
            return None;
        }
        let dt = self
            .last_time_s
            .replace(time_s)
            .map_or(0.0, |t| (time_s - t).max(0.0));
        self.recent[self.recent_len % RECENT] = phi_l_rad;
        self.recent_len += 1;
        match (self.phase, self.reference_rad) {
            (Phase::Settled, Some(reference)) => self.watch(time_s, dt, reference, phi_l_rad),
            _ => self.settle(time_s, phi_l_rad),
        }
    }

    fn watch(&mut self, time_s: f64, dt: f64, reference: f64, x: f64) -> Option<Event> {
        let sigma = self.p.noise_rad;
        let z = (x - reference) / sigma;
        let k = self.p.allowance_sigma;
        if self.g_up == 0.0 {
            self.up_since_s = time_s;
        }
        if self.g_down == 0.0 {
            self.down_since_s = time_s;
        }
        self.g_up = (self.g_up + z - k).max(0.0);
        self.g_down = (self.g_down - z - k).max(0.0);
        let h = self.p.threshold_sigma;
        if self.g_up > h || self.g_down > h {
            self.onset_s = if self.g_up > h {
                self.up_since_s
            } else {
                self.down_since_s
            };
            self.phase = Phase::Changing;
            self.band = None;
            self.g_up = 0.0;
            self.g_down = 0.0;
            return Some(Event::Onset {
                onset_s: self.onset_s,
                from_rad: reference,
            });
        }
        // Follow quickly while young, then slow drift; a real move
        // outruns either by far.
        self.settled_for_s += dt;
        let tau = if self.settled_for_s < self.p.young_s {
            self.p.young_tau_s
        } else {
            self.p.drift_tau_s
        };
        let a = (dt / tau).min(1.0);
        self.reference_rad = Some(reference + a * (x - reference));
        None
    }

    fn settle(&mut self, time_s: f64, x: f64) -> Option<Event> {
        let half_band = self.p.settle_band_sigma * self.p.noise_rad;
        match self.band {
            Some((center, since)) if (x - center).abs() <= half_band => {
                if time_s - since < self.p.settle_s || self.recent_len < RECENT {
                    return None;
                }
                let settled = self.recent.iter().sum::<f64>() / RECENT as f64;
                self.phase = Phase::Settled;
                self.band = None;
                self.settled_for_s = 0.0;
                let before = self.reference_rad.replace(settled);
                before.map(|b| Event::Settled {
                    at_s: time_s,
                    phi_l_rad: settled,
                    magnitude_rad: settled - b,
                })
            }
            _ => {
                self.band = Some((x, time_s));
                None
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    const RATE_HZ: f64 = 100.0;

    /// The paper's schedule, then 180 -> 450 deg, each change over 0.4 s.
    fn phi_deg(t: f64) -> f64 {
        let changes = [(10.0, 90.0), (20.0, 45.0), (30.0, 180.0), (40.0, 450.0)];
        plant::ConfigSchedule::stepping(160.0, &changes, 0.4)
            .phi_l_rad(t)
            .to_degrees()
    }

    fn run(duration_s: f64, phi: impl Fn(f64) -> f64, seed: u64) -> Vec<Event> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, 1.0_f64.to_radians()).unwrap();
        let mut d = ChangeDetector::new(DetectorParams::default());
        (0..(duration_s * RATE_HZ) as usize)
            .filter_map(|k| {
                let t = k as f64 / RATE_HZ;
                d.update(t, phi(t).to_radians() + noise.sample(&mut rng))
            })
            .collect()
    }

    #[test]
    fn every_change_is_detected_within_150_ms_and_settles_at_its_value() {
        for seed in 1..=5 {
            let events = run(45.0, phi_deg, seed);
            let onsets: Vec<_> = events
                .iter()
                .filter_map(|e| match e {
                    Event::Onset { onset_s, .. } => Some(*onset_s),
                    _ => None,
                })
                .collect();
            assert_eq!(onsets.len(), 4, "seed {seed}: {events:?}");
            for (onset, truth) in onsets.iter().zip([10.0, 20.0, 30.0, 40.0]) {
                assert!(
                    (onset - truth).abs() < 0.15,
                    "seed {seed}: onset {onset} for {truth}"
                );
            }
            let settled: Vec<f64> = events
                .iter()
                .filter_map(|e| match e {
                    Event::Settled { phi_l_rad, .. } => Some(phi_l_rad.to_degrees()),
                    _ => None,
                })
                .collect();
            for (got, want) in settled.iter().zip([90.0, 45.0, 180.0, 450.0]) {
                assert!(
                    (got - want).abs() < 1.0,
                    "seed {seed}: settled {got} for {want}"
                );
            }
        }
    }

    #[test]
    fn alarms_come_within_150_ms_of_the_onset() {
        for seed in 1..=10 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let noise = Normal::new(0.0, 1.0_f64.to_radians()).unwrap();
            let mut d = ChangeDetector::new(DetectorParams::default());
            let mut alarms = vec![];
            for k in 0..(45.0 * RATE_HZ) as usize {
                let t = k as f64 / RATE_HZ;
                let x = phi_deg(t).to_radians() + noise.sample(&mut rng);
                if let Some(Event::Onset { .. }) = d.update(t, x) {
                    alarms.push(t);
                }
            }
            assert_eq!(alarms.len(), 4, "seed {seed}: {alarms:?}");
            for (alarm, onset) in alarms.iter().zip([10.0, 20.0, 30.0, 40.0]) {
                let latency = alarm - onset;
                assert!(
                    (0.0..=0.15).contains(&latency),
                    "seed {seed}: alarm {latency} s after the onset at {onset}"
                );
            }
        }
    }

    #[test]
    fn no_false_alarm_in_a_minute_of_noise_and_drift() {
        for seed in 1..=20 {
            // 2 deg/min of heading drift on top of the noise.
            let events = run(60.0, |t| 160.0 + t / 30.0, seed);
            assert!(events.is_empty(), "seed {seed}: {events:?}");
        }
    }

    #[test]
    fn non_finite_samples_are_skipped() {
        let mut d = ChangeDetector::new(DetectorParams::default());
        for k in 0..100 {
            let t = f64::from(k) * 0.01;
            assert_eq!(d.update(t, 1.0), None);
            assert_eq!(d.update(t + 0.001, f64::NAN), None);
            assert_eq!(d.update(f64::INFINITY, 5.0), None);
        }
        assert_eq!(
            d.reference_rad(),
            Some(1.0),
            "settled on the finite samples"
        );
        assert_eq!(d.phase(), Phase::Settled);
    }
}
