//! The rate at which shape samples reach the schemes. Their adaptation
//! gains are tuned per sample at the scenario's ADS rate; a faster ADS
//! would multiply them. The controller's core thins the ADS by this rule,
//! live and offline alike.

#[derive(Debug, Clone, Copy)]
pub struct ShapeRate {
    interval_s: f64,
    last_admitted_s: Option<f64>,
}

/// A sample this close to due counts as due: stamps are whole
/// nanoseconds and sums of periods, so a sample exactly one interval
/// after the last may land a rounding short of it.
const DUE_WITHIN_S: f64 = 1e-6;

impl ShapeRate {
    pub fn new(rate_hz: f64) -> Self {
        Self {
            interval_s: 1.0 / rate_hz.max(1.0),
            last_admitted_s: None,
        }
    }

    /// Whether the sample taken at `sample_time_s` goes to the schemes:
    /// the first one at least an interval after the last admitted.
    pub fn admit(&mut self, sample_time_s: f64) -> bool {
        if self
            .last_admitted_s
            .is_some_and(|last| sample_time_s - last < self.interval_s - DUE_WITHIN_S)
        {
            return false;
        }
        self.last_admitted_s = Some(sample_time_s);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_200_hz_ads_is_thinned_to_the_first_sample_of_each_interval() {
        let mut rate = ShapeRate::new(12.0);
        let admitted: Vec<usize> = (0..200).filter(|&k| rate.admit(k as f64 * 0.005)).collect();
        // Every 17th sample (85 ms >= 83.3 ms): 12 in the first second.
        assert_eq!(&admitted[..4], &[0, 17, 34, 51]);
        assert_eq!(admitted.len(), 12);
    }

    #[test]
    fn a_sample_due_at_the_interval_is_admitted_despite_its_rounding() {
        let mut rate = ShapeRate::new(100.0);
        // 200 Hz stamps in whole nanoseconds, as they travel.
        let admitted: Vec<usize> = (0..40)
            .filter(|&k| rate.admit((k as f64 * 0.005 * 1e9).round() * 1e-9 + 0.3))
            .collect();
        assert_eq!(admitted, (0..40).step_by(2).collect::<Vec<_>>());
    }
}
