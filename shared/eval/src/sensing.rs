//! Offline runs sense the shape the way the live system does: the truth
//! shape drives the emulated MPU-9250 modules (`imu-sim`, the register
//! maps `rig-sim` serves), the `imu` driver reads them and the `ads`
//! pipeline fuses them at 200 Hz, and the samples reach the schemes at the
//! scenario's rate by the live controller's own rule
//! ([`control::shape_rate::ShapeRate`]). The measurement model stays
//! available (`[ads] sensing = "model"`).

use crate::scenario::Scenario;
use ads::pipeline::{Pipeline, PipelineConfig};
use embedded_hal::delay::DelayNs;
use imu::registers::ADDRESS_AD0_LOW;
use imu::{Config, GyroRange, Mpu9250, MuxChannel};
use imu_sim::emulator::{EmulatorParams, ImuEmulator};
use imu_sim::{SharedSimBus, SimBus};

/// The `ads` service's rate.
pub const FUSION_RATE_HZ: f64 = 200.0;
/// How long the ADS has run, on the tube at rest, before scenario time 0:
/// live, the system is up and the ADS-based schemes wait for healthy
/// samples before the run starts; the modules need 0.7 s to warm up.
const RUNNING_BEFORE_S: f64 = 1.0;

struct NoDelay;

impl DelayNs for NoDelay {
    fn delay_ns(&mut self, _ns: u32) {}
}

/// The emulated modules, the driver, the fusion and the change detector
/// behind one rig, for the runs that sense as live.
pub(crate) struct ImuSensing {
    emulator: ImuEmulator,
    bus: SharedSimBus,
    pipeline: Pipeline<SharedSimBus>,
    next_sample_s: f64,
    handed: control::shape_rate::ShapeRate,
    warmed_up: bool,
    /// The change detector on every healthy sample, as the
    /// `change-detector` service runs it.
    detector: detect::ChangeDetector,
    configuration: Option<control::Configuration>,
}

impl ImuSensing {
    pub(crate) fn new(scenario: &Scenario, seed: u64) -> Self {
        let bus = SharedSimBus::new(SimBus::ads_modules(seed));
        // As the `ads` service configures them: a hand turns the tube at
        // up to about 1000 deg/s.
        let config = Config {
            gyro_range: GyroRange::Dps2000,
            ..Config::default()
        };
        let drivers = [0, 1, 2]
            .map(|c| Mpu9250::new(bus.clone(), ADDRESS_AD0_LOW, MuxChannel::new(c), config));
        let pipeline = Pipeline::new(
            drivers,
            PipelineConfig {
                rate_hz: FUSION_RATE_HZ,
                initial_phi_l_rad: scenario.configuration.initial_phi_l_deg.to_radians(),
                modules: crate::calibration_file::CalibrationFile::shipped_modules(),
                ..PipelineConfig::default()
            },
        );
        Self {
            emulator: ImuEmulator::new(EmulatorParams::default(), seed),
            bus,
            pipeline,
            next_sample_s: 0.0,
            handed: control::shape_rate::ShapeRate::new(scenario.ads.rate_hz),
            warmed_up: false,
            detector: detect::ChangeDetector::new(detect::DetectorParams::for_fused_ads()),
            configuration: None,
        }
    }

    /// A fused sample when one is due and handed on, as live: healthy
    /// samples only.
    pub(crate) fn sense(&mut self, truth: &plant::Truth) -> Option<plant::AdsSample> {
        let t = truth.time_s;
        if t + 1e-9 < self.next_sample_s {
            return None;
        }
        let period_s = 1.0 / FUSION_RATE_HZ;
        self.next_sample_s += period_s;
        if !std::mem::replace(&mut self.warmed_up, true) {
            let samples = (RUNNING_BEFORE_S * FUSION_RATE_HZ) as usize;
            for k in (1..=samples).rev() {
                self.fuse(t - k as f64 * period_s, truth);
            }
        }
        let s = self.fuse(t, truth);
        if s.failed_modules != 0 {
            return None;
        }
        // Stamped, as live, with when the modules moved so.
        let stamp_s = t - self.pipeline.motion_age_s();
        self.detector.update(stamp_s, s.phi_l_rad);
        self.configuration = Some(control::Configuration {
            phi_l_rad: self.detector.current_rad(s.phi_l_rad),
            changing: self.detector.phase() == detect::Phase::Changing,
        });
        self.handed.admit(stamp_s).then_some(plant::AdsSample {
            sample_time_s: stamp_s,
            theta_rad: s.theta_rad,
            phi_l_rad: s.phi_l_rad,
        })
    }

    /// The change detector's newest view since the last call, what
    /// `config/state` carries live.
    pub(crate) fn take_configuration(&mut self) -> Option<control::Configuration> {
        self.configuration.take()
    }

    /// One fusion period ending at `t` with the modules in `truth`'s shape.
    fn fuse(&mut self, t: f64, truth: &plant::Truth) -> ads::pipeline::ShapeSample {
        let felt = self.emulator.feel(t, truth.theta_rad, truth.phi_l_rad);
        self.bus.0.borrow_mut().set_felt(t, &felt);
        self.pipeline.sample(&mut NoDelay, 1.0 / FUSION_RATE_HZ)
    }
}
