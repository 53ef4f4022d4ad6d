//! The board's units: what one encoder count and one torque count are in
//! SI. The board defines them, so both ends of the link (`motor-io` and the
//! simulated board) convert with the same numbers.

/// Reel the tendon winds on: 10 mm diameter.
pub const REEL_RADIUS_M: f64 = 5e-3;
/// Encoder counts per reel revolution (12 bit).
pub const ENCODER_COUNTS_PER_REV: f64 = 4096.0;
/// Torque sensor resolution.
pub const TORQUE_RESOLUTION_NM: f64 = 0.01;

/// Tendon travel per encoder count (about 7.7 um).
pub fn metres_per_count() -> f64 {
    std::f64::consts::TAU * REEL_RADIUS_M / ENCODER_COUNTS_PER_REV
}

/// Tendon travel `chi_in` at a multi-turn encoder count.
pub fn chi_in_m(encoder_count: i64) -> f64 {
    encoder_count as f64 * metres_per_count()
}

/// Tendon tension `T_in` at a torque reading.
pub fn t_in_n(torque_count: i32) -> f64 {
    f64::from(torque_count) * TORQUE_RESOLUTION_NM / REEL_RADIUS_M
}

/// The nearest encoder count to tendon travel `chi_in_m`.
pub fn encoder_count(chi_in_m: f64) -> i64 {
    (chi_in_m / metres_per_count()).round() as i64
}

/// The nearest torque count to a reel torque.
pub fn torque_count(torque_nm: f64) -> i32 {
    (torque_nm / TORQUE_RESOLUTION_NM).round() as i32
}

/// Reel torque for tendon tension `t_in_n`.
pub fn torque_nm(t_in_n: f64) -> f64 {
    t_in_n * REEL_RADIUS_M
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_count_is_about_eight_microns() {
        assert!((metres_per_count() - 7.67e-6).abs() < 0.01e-6);
        assert!((chi_in_m(encoder_count(3.0e-3)) - 3.0e-3).abs() <= metres_per_count() / 2.0);
    }

    #[test]
    fn torque_counts_round_trip_to_tension() {
        let t = t_in_n(torque_count(torque_nm(7.3)));
        assert!(
            (t - 7.3).abs() <= TORQUE_RESOLUTION_NM / REEL_RADIUS_M / 2.0,
            "{t}"
        );
    }
}
