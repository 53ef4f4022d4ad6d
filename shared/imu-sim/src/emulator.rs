//! What each module of the angle-detecting system feels, from the true
//! shape: the orientations of the modules (the ADS's forward model), their
//! body rates, the specific force of gravity, the earth's field, and the
//! sensors' imperfections: gyro noise and bias drift, accelerometer noise,
//! a hard-iron offset and noise on the magnetometer, and a disturbance from
//! the motors on the proximal module.

use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use std::collections::VecDeque;

/// Modules: 1 at the tip, 2 at the base of the bending section, 3 at the
/// proximal end of the insertion section.
pub const MODULES: usize = 3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmulatorParams {
    pub gyro_noise_rad_per_s: f64,
    /// Random-walk density of each gyro axis's bias, rad/s per sqrt(s).
    pub gyro_bias_walk: f64,
    /// Starting bias, per axis, drawn with this standard deviation.
    pub gyro_bias_sigma_rad_per_s: f64,
    pub accel_noise_m_per_s2: f64,
    pub mag_noise_ut: f64,
    /// The earth's field in the world frame (x north, y west, z up), uT.
    pub earth_field_ut: [f64; 3],
    /// Each module's own field (tip, base, proximal; accelerometer axes,
    /// uT): magnetised parts on its board, turning with it.
    pub hard_iron_ut: [[f64; 3]; MODULES],
    /// Amplitude of the motors' field at the proximal module, uT.
    pub motor_disturbance_ut: f64,
    /// Heading of the proximal module, rad from north.
    pub base_heading_rad: f64,
    /// The span the gyro's output averages over: the part low-passes
    /// (DLPF 41 Hz) and decimates to its output rate (200 Hz), so what the
    /// registers hold is the rate over the last few milliseconds, not over
    /// the last plant step.
    pub gyro_average_s: f64,
}

impl Default for EmulatorParams {
    /// MPU-9250-like noise at a 41 Hz bandwidth; a mid-latitude field.
    fn default() -> Self {
        Self {
            gyro_noise_rad_per_s: 0.005,
            gyro_bias_walk: 2e-4,
            gyro_bias_sigma_rad_per_s: 0.01,
            accel_noise_m_per_s2: 0.05,
            mag_noise_ut: 0.4,
            earth_field_ut: [20.0, 0.0, -45.0],
            // Breakout boards measure offsets of tens of uT; these are
            // comparable with the horizontal earth field, so an
            // uncalibrated heading is tens of degrees off.
            hard_iron_ut: [[12.0, -7.0, 5.0], [-9.0, 11.0, -4.0], [6.0, 8.0, -10.0]],
            motor_disturbance_ut: 1.0,
            base_heading_rad: 0.2,
            gyro_average_s: 0.005,
        }
    }
}

/// One module's sensor readings (accelerometer axes), before the registers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Felt {
    pub accel_m_per_s2: [f64; 3],
    pub gyro_rad_per_s: [f64; 3],
    pub field_ut: [f64; 3],
    /// The true orientation, for checks.
    pub orientation: UnitQuaternion<f64>,
}

pub struct ImuEmulator {
    p: EmulatorParams,
    rng: rand_chacha::ChaCha8Rng,
    bias: [Vector3<f64>; MODULES],
    last_time_s: Option<f64>,
    /// Recent orientations, oldest first, spanning `gyro_average_s`.
    history: VecDeque<(f64, [UnitQuaternion<f64>; MODULES])>,
}

/// Orientations kept for the gyro's average: enough for 5 ms at 1 kHz.
const HISTORY: usize = 16;

impl ImuEmulator {
    pub fn new(p: EmulatorParams, seed: u64) -> Self {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let spread = normal(p.gyro_bias_sigma_rad_per_s);
        let bias = [(); MODULES].map(|_| Vector3::from_fn(|_, _| spread.sample(&mut rng)));
        Self {
            p,
            rng,
            bias,
            last_time_s: None,
            history: VecDeque::with_capacity(HISTORY),
        }
    }

    /// The modules' orientations for a shape.
    pub fn orientations(
        &self,
        theta_rad: [f64; 2],
        phi_l_rad: f64,
    ) -> [UnitQuaternion<f64>; MODULES] {
        let proximal = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.p.base_heading_rad);
        let base = proximal * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), phi_l_rad);
        [ads::tip_orientation(&base, theta_rad), base, proximal]
    }

    /// What the modules feel at `time_s` in this shape.
    pub fn feel(&mut self, time_s: f64, theta_rad: [f64; 2], phi_l_rad: f64) -> [Felt; MODULES] {
        let now = self.orientations(theta_rad, phi_l_rad);
        let dt = match self.last_time_s.replace(time_s) {
            Some(t) if time_s > t => time_s - t,
            _ => 0.0,
        };
        let (span, before) = self.averaging_window(time_s, now);
        let walk = normal(self.p.gyro_bias_walk * dt.sqrt());
        let gyro_noise = normal(self.p.gyro_noise_rad_per_s);
        let accel_noise = normal(self.p.accel_noise_m_per_s2);
        let mag_noise = normal(self.p.mag_noise_ut);
        let gravity = Vector3::new(0.0, 0.0, 9.80665);
        let earth = Vector3::from(self.p.earth_field_ut);
        let disturbance = self.p.motor_disturbance_ut * (time_s * 0.7).sin();
        let mut out = [Felt {
            accel_m_per_s2: [0.0; 3],
            gyro_rad_per_s: [0.0; 3],
            field_ut: [0.0; 3],
            orientation: UnitQuaternion::identity(),
        }; MODULES];
        for (m, felt) in out.iter_mut().enumerate() {
            let q = now[m];
            let rate = if span > 0.0 {
                (before[m].inverse() * q).scaled_axis() / span
            } else {
                Vector3::zeros()
            };
            let rng = &mut self.rng;
            self.bias[m] += Vector3::from_fn(|_, _| walk.sample(rng));
            let mut field = q.inverse() * earth + Vector3::from(self.p.hard_iron_ut[m]);
            if m == MODULES - 1 {
                field += Vector3::new(disturbance, 0.5 * disturbance, 0.0);
            }
            let noisy = |v: Vector3<f64>, n: &Normal<f64>, rng: &mut rand_chacha::ChaCha8Rng| {
                (v + Vector3::from_fn(|_, _| n.sample(rng))).into()
            };
            *felt = Felt {
                gyro_rad_per_s: noisy(rate + self.bias[m], &gyro_noise, &mut self.rng),
                accel_m_per_s2: noisy(q.inverse() * gravity, &accel_noise, &mut self.rng),
                field_ut: noisy(field, &mag_noise, &mut self.rng),
                orientation: q,
            };
        }
        out
    }
}

impl ImuEmulator {
    /// The orientations the gyro's average starts from, and its span: the
    /// newest kept sample at least `gyro_average_s` old (or the oldest).
    fn averaging_window(
        &mut self,
        time_s: f64,
        now: [UnitQuaternion<f64>; MODULES],
    ) -> (f64, [UnitQuaternion<f64>; MODULES]) {
        if self.history.back().is_some_and(|&(t, _)| t >= time_s) {
            self.history.clear(); // time went back: start again
        }
        while self.history.len() >= 2 && self.history[1].0 <= time_s - self.p.gyro_average_s {
            self.history.pop_front();
        }
        let start = self.history.front().copied();
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        self.history.push_back((time_s, now));
        start.map_or((0.0, now), |(t, q)| (time_s - t, q))
    }
}

/// A zero-mean normal; a negative or non-finite deviation counts as none.
fn normal(sigma: f64) -> Normal<f64> {
    let sigma = if sigma.is_finite() {
        sigma.max(0.0)
    } else {
        0.0
    };
    Normal::new(0.0, sigma).expect("a finite, non-negative deviation")
}
