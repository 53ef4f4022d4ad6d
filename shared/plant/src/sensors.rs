//! The proximal sensors on the motor board: a 12-bit encoder and a torque
//! sensor per reel, as raw counts in the board's own units
//! ([`board::scale`]).

use board::scale;
use rand::Rng;
use rand_distr::{Distribution, Normal};

/// Torque sensor noise, one standard deviation.
pub const TORQUE_NOISE_NM: f64 = 0.004;

/// One board sample of one axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AxisReading {
    /// Multi-turn encoder count.
    pub encoder_count: i64,
    /// Torque in units of [`scale::TORQUE_RESOLUTION_NM`].
    pub torque_count: i32,
}

impl AxisReading {
    pub fn chi_in_m(&self) -> f64 {
        scale::chi_in_m(self.encoder_count)
    }

    pub fn t_in_n(&self) -> f64 {
        scale::t_in_n(self.torque_count)
    }
}

/// Samples the proximal sensors of one axis.
pub fn read_axis(chi_in_m: f64, t_in_n: f64, rng: &mut impl Rng) -> AxisReading {
    let noise = Normal::new(0.0, TORQUE_NOISE_NM).expect("constant, valid deviation");
    AxisReading {
        encoder_count: scale::encoder_count(chi_in_m),
        torque_count: scale::torque_count(scale::torque_nm(t_in_n) + noise.sample(rng)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn a_reading_is_within_half_a_count() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let r = read_axis(3.0e-3, 5.0, &mut rng);
        assert!((r.chi_in_m() - 3.0e-3).abs() <= scale::metres_per_count() / 2.0);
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
