//! The proximal sensors on the motor board: a 12-bit encoder and a torque
//! sensor per reel, as raw counts. Conversions to SI live here too so every
//! consumer (offline pipeline, motor-io) uses the same scale.

use rand::Rng;
use rand_distr::{Distribution, Normal};

/// Reel the tendon winds on: 10 mm diameter.
pub const REEL_RADIUS_M: f64 = 5e-3;
/// Encoder counts per reel revolution (12 bit).
pub const ENCODER_COUNTS_PER_REV: f64 = 4096.0;
/// Torque sensor resolution.
pub const TORQUE_RESOLUTION_NM: f64 = 0.01;
/// Torque sensor noise, one standard deviation.
pub const TORQUE_NOISE_NM: f64 = 0.004;

/// Tendon travel per encoder count (about 7.7 um).
pub fn metres_per_count() -> f64 {
    std::f64::consts::TAU * REEL_RADIUS_M / ENCODER_COUNTS_PER_REV
}

/// One board sample of one axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AxisReading {
    /// Multi-turn encoder count.
    pub encoder_count: i64,
    /// Torque in units of [`TORQUE_RESOLUTION_NM`].
    pub torque_count: i32,
}

impl AxisReading {
    pub fn chi_in_m(&self) -> f64 {
        self.encoder_count as f64 * metres_per_count()
    }

    pub fn t_in_n(&self) -> f64 {
        f64::from(self.torque_count) * TORQUE_RESOLUTION_NM / REEL_RADIUS_M
    }
}

/// Samples the proximal sensors of one axis.
pub fn read_axis(chi_in_m: f64, t_in_n: f64, rng: &mut impl Rng) -> AxisReading {
    let noise = Normal::new(0.0, TORQUE_NOISE_NM).expect("constant, valid deviation");
    let torque_nm = t_in_n * REEL_RADIUS_M + noise.sample(rng);
    AxisReading {
        encoder_count: (chi_in_m / metres_per_count()).round() as i64,
        torque_count: (torque_nm / TORQUE_RESOLUTION_NM).round() as i32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn encoder_quantisation_is_about_eight_microns() {
        assert!((metres_per_count() - 7.67e-6).abs() < 0.01e-6);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let r = read_axis(3.0e-3, 5.0, &mut rng);
        assert!((r.chi_in_m() - 3.0e-3).abs() <= metres_per_count() / 2.0);
    }

    #[test]
    fn torque_reading_is_unbiased_on_average() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mean = (0..20_000)
            .map(|_| read_axis(0.0, 7.3, &mut rng).t_in_n())
            .sum::<f64>()
            / 20_000.0;
        assert!((mean - 7.3).abs() < 0.05, "{mean}");
    }
}
