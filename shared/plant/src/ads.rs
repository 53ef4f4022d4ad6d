//! Measurement model of the angle-detecting system (ADS), standing in for
//! the IMU pipeline until it exists: bending angles `theta` of both DOFs and
//! the accumulated angle `Phi_L`, sampled at the ADS rate, delivered after
//! the fusion delay, with white noise and a slowly drifting bias.

use rand::Rng;
use rand_distr::{Distribution, Normal};
use std::collections::VecDeque;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdsParams {
    pub rate_hz: f64,
    /// From sampling to delivery (bus transfer and fusion).
    pub delay_s: f64,
    pub theta_noise_rad: f64,
    pub phi_l_noise_rad: f64,
    /// Random-walk rate of the `theta` bias, per square-root second.
    pub theta_bias_walk_rad: f64,
}

impl Default for AdsParams {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            delay_s: 0.02,
            theta_noise_rad: 0.3_f64.to_radians(),
            phi_l_noise_rad: 1.5_f64.to_radians(),
            theta_bias_walk_rad: 0.05_f64.to_radians(),
        }
    }
}

/// One ADS output, stamped with the time its IMUs were sampled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdsSample {
    pub sample_time_s: f64,
    pub theta_rad: [f64; 2],
    pub phi_l_rad: f64,
}

#[derive(Debug, Clone)]
pub struct AdsModel {
    params: AdsParams,
    next_sample_s: f64,
    bias_rad: [f64; 2],
    in_flight: VecDeque<AdsSample>,
}

impl AdsModel {
    pub fn new(params: AdsParams) -> Self {
        Self {
            params,
            next_sample_s: 0.0,
            bias_rad: [0.0; 2],
            in_flight: VecDeque::with_capacity(8),
        }
    }

    /// Samples the truth when an ADS period is due and returns the sample
    /// whose delay has elapsed at `now_s`, if any.
    pub fn step(
        &mut self,
        now_s: f64,
        theta_rad: [f64; 2],
        phi_l_rad: f64,
        rng: &mut impl Rng,
    ) -> Option<AdsSample> {
        let p = self.params;
        if now_s + 1e-9 >= self.next_sample_s {
            let period = 1.0 / p.rate_hz;
            let white = |sd: f64, rng: &mut _| Normal::new(0.0, sd).map_or(0.0, |n| n.sample(rng));
            let walk = p.theta_bias_walk_rad * period.sqrt();
            for b in &mut self.bias_rad {
                *b += white(walk, rng);
            }
            self.in_flight.push_back(AdsSample {
                sample_time_s: now_s,
                theta_rad: [
                    theta_rad[0] + self.bias_rad[0] + white(p.theta_noise_rad, rng),
                    theta_rad[1] + self.bias_rad[1] + white(p.theta_noise_rad, rng),
                ],
                phi_l_rad: phi_l_rad + white(p.phi_l_noise_rad, rng),
            });
            self.next_sample_s += period;
        }
        match self.in_flight.front() {
            Some(s) if s.sample_time_s + p.delay_s <= now_s + 1e-9 => self.in_flight.pop_front(),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn delivers_at_rate_after_delay() {
        let mut ads = AdsModel::new(AdsParams::default());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut got = vec![];
        for k in 0..1000 {
            let t = k as f64 * 1e-3;
            if let Some(s) = ads.step(t, [0.5, -0.2], 2.0, &mut rng) {
                assert!((t - s.sample_time_s - 0.02).abs() < 1.5e-3, "delay");
                got.push(s);
            }
        }
        assert!(
            (got.len() as i32 - 98).abs() <= 1,
            "{} samples in 1 s",
            got.len()
        );
        let mean_phi = got.iter().map(|s| s.phi_l_rad).sum::<f64>() / got.len() as f64;
        assert!((mean_phi - 2.0).abs() < 0.01);
    }
}
