//! ads's core: the modules read through their drivers (generic over the
//! bus, as embedded-hal drivers are: a Linux bus or the simulated rig's),
//! fused once a period, each sample stamped with when the modules moved
//! so; and what they learnt handed out once a second.

use crate::modules::StdDelay;
use ads::fusion::LearntBias;
use ads::pipeline::Pipeline;
use embedded_hal::i2c::I2c;

/// What one period decides.
#[derive(Debug, Default)]
pub struct Outputs {
    pub shape: msgs::AdsShape,
    /// Every raw reading, for the log.
    pub imu: msgs::AdsImu,
    /// What the modules have learnt, once a second: to keep for a restart.
    pub learnt: Option<(u64, [Option<LearntBias>; 3])>,
}

pub struct Sampling<D: I2c> {
    pipeline: Pipeline<D>,
    rate_hz: f64,
    seq: u64,
    last_failed: u8,
    last_ns: Option<u64>,
    /// How far the fused motion lags the read (the gyro filter's delay).
    age_ns: u64,
    save_every: u64,
}

impl<D: I2c> Sampling<D> {
    pub fn new(pipeline: Pipeline<D>, rate_hz: f64) -> Self {
        Self {
            age_ns: (pipeline.motion_age_s() * 1e9) as u64,
            pipeline,
            rate_hz,
            seq: 0,
            last_failed: 0,
            last_ns: None,
            save_every: (rate_hz.round() as u64).max(1),
        }
    }

    pub fn samples(&self) -> u64 {
        self.seq
    }
}

impl<D: I2c> node::Core for Sampling<D> {
    type Inputs = ();
    type Outputs = Outputs;

    fn step(&mut self, read_ns: u64, _: &(), out: &mut Outputs) {
        // The gyro is integrated over the time that really passed: a late
        // cycle must not shrink the motion it saw.
        let elapsed_s = self.last_ns.map_or(1.0 / self.rate_hz, |l| {
            read_ns.saturating_sub(l) as f64 * 1e-9
        });
        self.last_ns = Some(read_ns);
        let s = self.pipeline.sample(&mut StdDelay, elapsed_s);
        if s.failed_modules != self.last_failed {
            log_health(&s);
            self.last_failed = s.failed_modules;
        }
        self.seq += 1;
        // Stamped with when the modules moved so, not when they were read.
        let header = msgs::Header {
            seq: self.seq,
            sample_time_ns: read_ns.saturating_sub(self.age_ns),
        };
        out.imu = imu_message(header, &s);
        out.shape = msgs::AdsShape {
            header,
            theta_rad: s.theta_rad,
            phi_l_rad: s.phi_l_rad,
            failed_modules: s.failed_modules,
        };
        out.learnt = self
            .seq
            .is_multiple_of(self.save_every)
            .then(|| (read_ns, self.pipeline.learnt_biases()));
    }
}

/// Which modules failed, and why (a module still warming up has no fault).
fn log_health(s: &ads::pipeline::ShapeSample) {
    const NAMES: [&str; 3] = ["tip", "base", "proximal"];
    let why = |i: usize| s.faults[i].unwrap_or("warming up");
    let failed: Vec<String> = (0..3)
        .filter(|i| s.failed_modules & (1 << i) != 0)
        .map(|i| format!("{} ({})", NAMES[i], why(i)))
        .collect();
    if failed.is_empty() {
        tracing::info!("every ADS module is healthy");
    } else {
        tracing::warn!(
            failed_modules = format!("{:03b}", s.failed_modules),
            "ADS modules failed: {}",
            failed.join(", ")
        );
    }
}

/// The raw readings, for logs: a failed module's slot stays zero.
fn imu_message(header: msgs::Header, s: &ads::pipeline::ShapeSample) -> msgs::AdsImu {
    let mut m = msgs::AdsImu {
        header,
        ..Default::default()
    };
    for (slot, reading) in m.modules.iter_mut().zip(&s.readings) {
        let Some(r) = reading else { continue };
        let f = |v: &nalgebra::Vector3<f64>| [v.x as f32, v.y as f32, v.z as f32];
        *slot = msgs::ImuSample {
            accel_m_per_s2: f(&r.accel_m_per_s2),
            gyro_rad_per_s: f(&r.gyro_rad_per_s),
            mag_ut: r.field_ut.as_ref().map_or([0.0; 3], f),
            temp_c: r.temperature_c as f32,
            valid: msgs::ImuSample::INERTIAL
                | if r.field_ut.is_some() {
                    msgs::ImuSample::FIELD
                } else {
                    0
                },
        };
    }
    m
}
