//! Fusion against a synthetic module whose orientation is known: the
//! estimate follows it through large turns, and the Kalman filter finds the
//! gyro's bias.

use ads::fusion::{BiasKalmanParams, Filter, ModuleFusion};
use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

const DT: f64 = 0.01;

fn truth(t: f64) -> UnitQuaternion<f64> {
    // Heading sweeps through 450 deg and back, pitch nods +/-40 deg.
    let yaw = 450f64.to_radians() * (0.5 - 0.5 * (t * 0.1).cos());
    let pitch = 40f64.to_radians() * (t * 0.7).sin();
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), pitch)
}

/// Worst orientation error over the second half of 2 minutes at 100 Hz,
/// and the bias estimate's error, with MPU-9250-like noise.
fn run(filter: Filter, bias_params: BiasKalmanParams) -> (f64, Vector3<f64>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let gyro_noise = Normal::new(0.0, 0.005).unwrap();
    let accel_noise = Normal::new(0.0, 0.05).unwrap();
    let mag_noise = Normal::new(0.0, 0.4).unwrap();
    let mut noisy =
        |v: Vector3<f64>, n: &Normal<f64>| v + Vector3::from_fn(|_, _| n.sample(&mut rng));
    let bias = Vector3::new(0.01, -0.02, 0.015);
    let field = Vector3::new(20.0, 0.0, -45.0);
    let gravity = Vector3::new(0.0, 0.0, 9.81);
    let mut fusion = ModuleFusion::new(filter, bias_params, DT, truth(0.0));
    let mut worst_late_deg: f64 = 0.0;
    let mut estimate = Vector3::zeros();
    for k in 0..12_000 {
        let (t0, t1) = (k as f64 * DT, (k + 1) as f64 * DT);
        let (q0, q1) = (truth(t0), truth(t1));
        let rate = noisy((q0.inverse() * q1).scaled_axis() / DT + bias, &gyro_noise);
        let accel = noisy(q1.inverse() * gravity, &accel_noise);
        let mag = noisy(q1.inverse() * field, &mag_noise);
        let f = fusion.update(&rate, &accel, Some(&mag), DT);
        estimate = f.gyro_bias_rad_per_s;
        if k > 6000 {
            worst_late_deg = worst_late_deg.max(f.orientation.angle_to(&q1).to_degrees());
        }
    }
    (worst_late_deg, estimate - bias)
}

#[test]
fn madgwick_follows_the_module_and_the_bias_is_found() {
    let (worst_deg, bias_error) = run(Filter::default(), BiasKalmanParams::default());
    eprintln!(
        "madgwick: worst {worst_deg:.3} deg, bias error {:.5} rad/s",
        bias_error.norm()
    );
    assert!(worst_deg < 2.0, "orientation error {worst_deg} deg");
    assert!(bias_error.norm() < 0.005, "bias error {bias_error:?}");
}

#[test]
fn without_the_bias_estimate_the_error_is_larger() {
    let frozen = BiasKalmanParams {
        bias_walk: 0.0,
        initial_sigma: 0.0,
        ..BiasKalmanParams::default()
    };
    let (with, _) = run(Filter::default(), BiasKalmanParams::default());
    let (without, _) = run(Filter::default(), frozen);
    eprintln!("worst error with the bias estimate {with:.3} deg, without {without:.3} deg");
    assert!(
        without > 1.5 * with,
        "with {with} deg, without {without} deg"
    );
}

#[test]
fn mahony_follows_the_module_too() {
    let (worst_deg, _) = run(
        Filter::Mahony { kp: 1.0, ki: 0.0 },
        BiasKalmanParams::default(),
    );
    assert!(worst_deg < 2.0, "orientation error {worst_deg} deg");
}

#[test]
fn propagating_turns_by_the_gyro_alone() {
    let mut fusion = ModuleFusion::new(
        Filter::default(),
        BiasKalmanParams::default(),
        DT,
        UnitQuaternion::identity(),
    );
    let rate = Vector3::new(0.0, 0.0, 1.0);
    for _ in 0..50 {
        fusion.propagate(&rate, DT);
    }
    let want = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5);
    assert!(fusion.orientation().angle_to(&want) < 1e-12);
    // An update with gravity along x pulls the estimate toward it.
    let tilted = fusion.update(&Vector3::zeros(), &Vector3::x(), None, DT);
    assert!(tilted.orientation.angle_to(&want) > 1e-4);
    let held = fusion.orientation();
    fusion.propagate(&rate, f64::NAN);
    assert_eq!(
        fusion.orientation(),
        held,
        "a non-finite time turns nothing"
    );
}
