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
    /// The bias is learnt only while the module turns slower than this:
    /// in fast motion the filter's corrections mostly answer what the
    /// gyro-only step got wrong (a stale field, the rate's sampling, in a
    /// real tube linear acceleration), not the bias. On the simulated rig,
    /// learning through the tip's motion biased it by degrees.
    pub learn_below_rad_per_s: f64,
}

impl Default for BiasKalmanParams {
    fn default() -> Self {
        Self {
            bias_walk: 1e-4,
            observation_noise: 0.5,
            initial_sigma: 0.05,
            learn_below_rad_per_s: 0.3,
        }
    }
}

/// A gyro bias learnt earlier (by the service's previous run, on the same
/// powered modules): where a restarted module's bias estimate starts, and
/// how sure it is of it, per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearntBias {
    pub bias_rad_per_s: Vector3<f64>,
    pub sigma_rad_per_s: Vector3<f64>,
}

impl LearntBias {
    /// The same estimate `age_s` later: the bias walked meanwhile, so its
    /// uncertainty grew by the walk, never beyond a fresh start's.
    pub fn aged(&self, p: &BiasKalmanParams, age_s: f64) -> Self {
        let walked = p.bias_walk * p.bias_walk * age_s.max(0.0);
        Self {
            bias_rad_per_s: self.bias_rad_per_s,
            sigma_rad_per_s: self
                .sigma_rad_per_s
                .map(|s| (s * s + walked).sqrt().min(p.initial_sigma)),
        }
    }

    fn is_finite(&self) -> bool {
        self.bias_rad_per_s
            .iter()
            .chain(self.sigma_rad_per_s.iter())
            .all(|v| v.is_finite())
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

    fn learnt(&self) -> LearntBias {
        LearntBias {
            bias_rad_per_s: self.bias,
            sigma_rad_per_s: self.variance.map(f64::sqrt),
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
}

/// What one update used and produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fused {
    /// The module's orientation: body to world (x along the tube, world z up).
    pub orientation: UnitQuaternion<f64>,
    pub gyro_bias_rad_per_s: Vector3<f64>,
}

impl ModuleFusion {
    /// `nominal_dt_s` only seeds the filter; each update says how much
    /// time it covers.
    pub fn new(
        filter: Filter,
        bias: BiasKalmanParams,
        nominal_dt_s: f64,
        initial: UnitQuaternion<f64>,
    ) -> Self {
        let kind = match filter {
            Filter::Madgwick { beta } => {
                Kind::Madgwick(ahrs::Madgwick::new_with_quat(nominal_dt_s, beta, initial))
            }
            Filter::Mahony { kp, ki } => {
                Kind::Mahony(ahrs::Mahony::new_with_quat(nominal_dt_s, kp, ki, initial))
            }
        };
        Self {
            kind,
            bias: BiasKalman::new(bias),
        }
    }

    /// Starts the bias estimate from one learnt before instead of zero (a
    /// non-finite one is ignored).
    pub fn starting_from(mut self, learnt: &LearntBias) -> Self {
        if learnt.is_finite() {
            self.bias.bias = learnt.bias_rad_per_s;
            self.bias.variance = learnt.sigma_rad_per_s.map(|s| s * s);
        }
        self
    }

    /// The bias estimate and its uncertainty.
    pub fn learnt_bias(&self) -> LearntBias {
        self.bias.learnt()
    }

    /// The current estimate: body to world.
    pub fn orientation(&self) -> UnitQuaternion<f64> {
        match &self.kind {
            Kind::Madgwick(m) => m.quat,
            Kind::Mahony(m) => m.quat,
        }
    }

    fn set(&mut self, q: UnitQuaternion<f64>, dt_s: f64) {
        match &mut self.kind {
            Kind::Madgwick(m) => {
                m.quat = q;
                *m.sample_period_mut() = dt_s;
            }
            Kind::Mahony(m) => {
                m.quat = q;
                *m.sample_period_mut() = dt_s;
            }
        }
    }

    /// One sample covering `dt_s` (the time since the last one, as the
    /// clock measured it): rates (rad/s), specific force (any unit) and
    /// field (any unit, `None` when the magnetometer had nothing new).
    ///
    /// The gyro propagates first, then the filter corrects the predicted
    /// orientation against gravity and the field. (Handing the filter the
    /// rate and the new vectors in one step corrects the *old* orientation
    /// toward the new vectors on top of the gyro's step, so during fast
    /// motion the estimate runs ahead of the module.) Samples with a zero
    /// accelerometer or field norm only propagate.
    pub fn update(
        &mut self,
        gyro: &Vector3<f64>,
        accel: &Vector3<f64>,
        mag: Option<&Vector3<f64>>,
        dt_s: f64,
    ) -> Fused {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return self.fused();
        }
        let (corrected, predicted) = self.predicted(gyro, dt_s);
        self.set(predicted, dt_s);
        let still = Vector3::zeros();
        let ok = match (&mut self.kind, mag) {
            (Kind::Madgwick(m), Some(b)) => m.update(&still, accel, b).is_ok(),
            (Kind::Madgwick(m), None) => m.update_imu(&still, accel).is_ok(),
            (Kind::Mahony(m), Some(b)) => m.update(&still, accel, b).is_ok(),
            (Kind::Mahony(m), None) => m.update_imu(&still, accel).is_ok(),
        };
        if ok && corrected.norm() < self.bias.p.learn_below_rad_per_s {
            // The rate the filter added to the gyro's step, body axes.
            let correction = (predicted.inverse() * self.orientation()).scaled_axis() / dt_s;
            self.bias.update(&(-correction), dt_s);
        } else if !ok {
            self.set(predicted, dt_s);
        }
        self.fused()
    }

    /// Turns by the bias-corrected rates only, without correcting toward
    /// gravity and the field: what measuring the estimate's error against
    /// them needs.
    pub fn propagate(&mut self, gyro: &Vector3<f64>, dt_s: f64) -> UnitQuaternion<f64> {
        if dt_s.is_finite() && dt_s > 0.0 {
            let (_, predicted) = self.predicted(gyro, dt_s);
            self.set(predicted, dt_s);
        }
        self.orientation()
    }

    /// The bias-corrected rates and the orientation they turn to.
    fn predicted(&self, gyro: &Vector3<f64>, dt_s: f64) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let corrected = gyro - self.bias.bias;
        let predicted = self.orientation() * UnitQuaternion::from_scaled_axis(corrected * dt_s);
        (corrected, predicted)
    }

    /// Starts again from an orientation fixed by gravity and the field
    /// (after a stall the gyro's integral cannot be trusted); the bias
    /// estimate is kept.
    pub fn reseed(&mut self, q: UnitQuaternion<f64>) {
        let dt_s = match &self.kind {
            Kind::Madgwick(m) => m.sample_period(),
            Kind::Mahony(m) => m.sample_period(),
        };
        self.set(q, dt_s);
    }

    fn fused(&self) -> Fused {
        Fused {
            orientation: self.orientation(),
            gyro_bias_rad_per_s: self.bias.bias,
        }
    }
}
