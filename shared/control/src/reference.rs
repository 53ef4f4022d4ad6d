//! The paper's random smooth reference: waypoints at random intervals and
//! levels, joined by raised-cosine segments, so the tip reverses often but
//! never steps. Seeded, so every scheme sees the same reference.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReferenceShape {
    /// Lowest and highest distal displacement.
    pub min_m: f64,
    pub max_m: f64,
    /// Range of segment durations between waypoints.
    pub min_segment_s: f64,
    pub max_segment_s: f64,
    /// Smallest displacement between successive waypoints.
    pub min_step_m: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RandomSmoothReference {
    times_s: Vec<f64>,
    values_m: Vec<f64>,
}

impl RandomSmoothReference {
    /// Starts at rest at 0 (the tendon at pre-tension) and covers `duration_s`.
    pub fn new(shape: ReferenceShape, duration_s: f64, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut times_s, mut values_m) = (vec![0.0], vec![0.0]);
        let mut t = 0.0;
        while t <= duration_s {
            t += rng.gen_range(shape.min_segment_s..=shape.max_segment_s);
            let last = *values_m.last().unwrap_or(&0.0);
            let mut v = rng.gen_range(shape.min_m..=shape.max_m);
            for _ in 0..16 {
                if (v - last).abs() >= shape.min_step_m {
                    break;
                }
                v = rng.gen_range(shape.min_m..=shape.max_m);
            }
            times_s.push(t);
            values_m.push(v);
        }
        Self { times_s, values_m }
    }

    /// Value and rate at `t_s`.
    pub fn at(&self, t_s: f64) -> (f64, f64) {
        let i = self.times_s.partition_point(|&x| x <= t_s);
        if i == 0 {
            return (self.values_m[0], 0.0);
        }
        if i >= self.times_s.len() {
            return (*self.values_m.last().unwrap_or(&0.0), 0.0);
        }
        let (t0, t1) = (self.times_s[i - 1], self.times_s[i]);
        let (v0, v1) = (self.values_m[i - 1], self.values_m[i]);
        let phase = std::f64::consts::PI * (t_s - t0) / (t1 - t0);
        let value = v0 + (v1 - v0) * 0.5 * (1.0 - phase.cos());
        let rate = (v1 - v0) * 0.5 * phase.sin() * std::f64::consts::PI / (t1 - t0);
        (value, rate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape() -> ReferenceShape {
        ReferenceShape {
            min_m: 1e-3,
            max_m: 8e-3,
            min_segment_s: 0.8,
            max_segment_s: 2.0,
            min_step_m: 1.5e-3,
        }
    }

    #[test]
    fn smooth_bounded_and_reproducible() {
        let r = RandomSmoothReference::new(shape(), 40.0, 5);
        assert_eq!(r, RandomSmoothReference::new(shape(), 40.0, 5));
        let mut last = r.at(0.0).0;
        for k in 1..40_000 {
            let (v, rate) = r.at(k as f64 * 1e-3);
            assert!((-1e-12..=8e-3 + 1e-12).contains(&v));
            assert!((v - last).abs() < 0.05e-3, "no steps");
            assert!(
                (v - last - rate * 1e-3).abs() < 1e-6,
                "rate is the derivative"
            );
            last = v;
        }
    }
}
