//! Orientation of one module from its gyro, accelerometer and magnetometer:
//! an `ahrs` filter (Madgwick or Mahony, by configuration) fed with
//! bias-corrected rates, and a Kalman filter that estimates the gyro bias
//! from the filter's own corrections. Over the long run the correction the
//! filter applies to the gyro-only propagation averages to minus the
//! residual bias; the Kalman filter weighs those noisy per-sample
//! observations against a slow random walk of the bias.

use ahrs::Ahrs;
use nalgebra::{UnitQuaternion, Vector3};

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Filter {
    Madgwick { beta: f64 },
    Mahony { kp: f64, ki: f64 },
}

impl Default for Filter {
    fn default() -> Self {
        Self::Madgwick { beta: 0.08 }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BiasKalmanParams {
    /// Random-walk density of the gyro bias, rad/s per sqrt(s).
    pub bias_walk: f64,
    /// Noise of one correction-rate observation, rad/s.
    pub observation_noise: f64,
    /// Initial uncertainty of the bias, rad/s.
    pub initial_sigma: f64,
}

impl Default for BiasKalmanParams {
    fn default() -> Self {
        Self {
            bias_walk: 1e-4,
            observation_noise: 0.05,
            initial_sigma: 0.05,
        }
    }
}

/// A scalar Kalman filter per axis on the gyro bias (a random walk).
#[derive(Debug, Clone, Copy)]
struct BiasKalman {
    p: BiasKalmanParams,
    bias: Vector3<f64>,
    variance: Vector3<f64>,
}

impl BiasKalman {
    fn new(p: BiasKalmanParams) -> Self {
        Self {
            p,
            bias: Vector3::zeros(),
            variance: Vector3::repeat(p.initial_sigma * p.initial_sigma),
        }
    }

    /// One observation of the residual bias, per axis.
    fn update(&mut self, residual: &Vector3<f64>, dt_s: f64) {
        let q = self.p.bias_walk * self.p.bias_walk * dt_s;
        let r = self.p.observation_noise * self.p.observation_noise;
        for a in 0..3 {
            let prior = self.variance[a] + q;
            let gain = prior / (prior + r);
            self.bias[a] += gain * residual[a];
            self.variance[a] = (1.0 - gain) * prior;
        }
    }
}

enum Kind {
    Madgwick(ahrs::Madgwick<f64>),
    Mahony(ahrs::Mahony<f64>),
}

/// One module's fusion.
pub struct ModuleFusion {
    kind: Kind,
    bias: BiasKalman,
    dt_s: f64,
}

/// What one update used and produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fused {
    /// The module's orientation: body to world (x along the tube, world z up).
    pub orientation: UnitQuaternion<f64>,
    pub gyro_bias_rad_per_s: Vector3<f64>,
}

impl ModuleFusion {
    pub fn new(
        filter: Filter,
        bias: BiasKalmanParams,
        dt_s: f64,
        initial: UnitQuaternion<f64>,
    ) -> Self {
        let kind = match filter {
            Filter::Madgwick { beta } => {
                Kind::Madgwick(ahrs::Madgwick::new_with_quat(dt_s, beta, initial))
            }
            Filter::Mahony { kp, ki } => {
                Kind::Mahony(ahrs::Mahony::new_with_quat(dt_s, kp, ki, initial))
            }
        };
        Self {
            kind,
            bias: BiasKalman::new(bias),
            dt_s,
        }
    }

    /// The current estimate: body to world.
    pub fn orientation(&self) -> UnitQuaternion<f64> {
        self.quat()
    }

    fn quat(&self) -> UnitQuaternion<f64> {
        match &self.kind {
            Kind::Madgwick(m) => m.quat,
            Kind::Mahony(m) => m.quat,
        }
    }

    /// One sample: rates (rad/s), specific force (any unit) and field (any
    /// unit, `None` when the magnetometer had nothing new). Samples with a
    /// zero accelerometer or field norm only propagate the gyro.
    pub fn update(
        &mut self,
        gyro: &Vector3<f64>,
        accel: &Vector3<f64>,
        mag: Option<&Vector3<f64>>,
    ) -> Fused {
        let before = self.quat();
        let corrected = gyro - self.bias.bias;
        let gyro_only = before * UnitQuaternion::from_scaled_axis(corrected * self.dt_s);
        let ok = match (&mut self.kind, mag) {
            (Kind::Madgwick(m), Some(b)) => m.update(&corrected, accel, b).is_ok(),
            (Kind::Madgwick(m), None) => m.update_imu(&corrected, accel).is_ok(),
            (Kind::Mahony(m), Some(b)) => m.update(&corrected, accel, b).is_ok(),
            (Kind::Mahony(m), None) => m.update_imu(&corrected, accel).is_ok(),
        };
        if ok {
            // The rate the filter added to the gyro-only step, body axes.
            let correction = (gyro_only.inverse() * self.quat()).scaled_axis() / self.dt_s;
            self.bias.update(&(-correction), self.dt_s);
        }
        Fused {
            orientation: self.quat(),
            gyro_bias_rad_per_s: self.bias.bias,
        }
    }
}
