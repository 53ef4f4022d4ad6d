//! Offline runs sense the shape the way the live system does: the truth
//! shape drives the emulated MPU-9250 modules (`imu-sim`, the register
//! maps `rig-sim` serves), the `imu` driver reads them and the `ads`
//! pipeline fuses them at 200 Hz, and the samples go to the controller's
//! core, which hands them to the schemes at the scenario's rate as live.
//! The measurement model stays available (`[ads] sensing = "model"`).

use crate::scenario::Scenario;
use ads::pipeline::{Pipeline, PipelineConfig};
use embedded_hal::delay::DelayNs;
use imu::registers::ADDRESS_AD0_LOW;
use imu::{Config, GyroRange, Mpu9250, MuxChannel};
use imu_sim::emulator::{EmulatorParams, ImuEmulator};
use imu_sim::{SharedSimBus, SimBus};
use std::collections::VecDeque;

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
    /// Samples read and not yet delivered: when each is due (scenario
    /// `[ads] delivery_s` after its read), the healthy sample, and the
    /// change detector's view after it.
    on_the_way: VecDeque<(f64, plant::AdsSample, control::Configuration)>,
    delivery_s: f64,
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
            on_the_way: VecDeque::new(),
            delivery_s: scenario.ads.delivery_s,
            warmed_up: false,
            detector: detect::ChangeDetector::new(detect::DetectorParams::for_fused_ads()),
            configuration: None,
        }
    }

    /// The newest fused sample delivered by `truth`'s time, as live:
    /// healthy samples only.
    pub(crate) fn sense(&mut self, truth: &plant::Truth) -> Option<plant::AdsSample> {
        let t = truth.time_s;
        if t + 1e-9 >= self.next_sample_s {
            self.read(truth);
        }
        let mut handed = None;
        while let Some((due_s, sample, configuration)) = self.on_the_way.front().copied() {
            if due_s > t + 1e-9 {
                break;
            }
            self.on_the_way.pop_front();
            self.configuration = Some(configuration);
            handed = Some(sample);
        }
        handed
    }

    /// The bus read and fusion of the sample due at `truth`'s time, put on
    /// its way; the change detector sees it as live.
    fn read(&mut self, truth: &plant::Truth) {
        let t = truth.time_s;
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
            return;
        }
        // Stamped, as live, with when the modules moved so.
        let stamp_s = t - self.pipeline.motion_age_s();
        self.detector.update(stamp_s, s.phi_l_rad);
        let configuration = control::Configuration {
            phi_l_rad: self.detector.current_rad(s.phi_l_rad),
            changing: self.detector.phase() == detect::Phase::Changing,
        };
        let sample = plant::AdsSample {
            sample_time_s: stamp_s,
            theta_rad: s.theta_rad,
            phi_l_rad: s.phi_l_rad,
        };
        self.on_the_way
            .push_back((t + self.delivery_s, sample, configuration));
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Every sample and configuration the schemes get over 0.5 s of a tube
    /// bending slowly, with the control cycle each came at.
    fn handed(delivery_s: f64) -> Vec<(usize, plant::AdsSample, control::Configuration)> {
        let mut scenario = Scenario::paper();
        scenario.ads.delivery_s = delivery_s;
        let mut sensing = ImuSensing::new(&scenario, 7);
        let mut out = vec![];
        for k in 0..500 {
            let time_s = k as f64 * 1e-3;
            let truth = plant::Truth {
                time_s,
                phi_l_rad: 160f64.to_radians(),
                theta_rad: [0.5 + 0.2 * time_s, 0.3],
                ..plant::Truth::default()
            };
            if let Some(sample) = sensing.sense(&truth) {
                let configuration = sensing.take_configuration().unwrap();
                out.push((k, sample, configuration));
            }
        }
        out
    }

    #[test]
    fn a_delivery_time_hands_the_same_samples_later_on_the_control_grid() {
        let instant = handed(0.0);
        assert!(
            instant.len() >= 5,
            "{} samples in 0.5 s at 200 Hz",
            instant.len()
        );
        let late = handed(0.0017);
        assert_eq!(late.len(), instant.len());
        for ((k0, s0, c0), (k1, s1, c1)) in instant.iter().zip(&late) {
            assert_eq!(
                *k1,
                k0 + 2,
                "due 1.7 ms after the read: the second cycle after"
            );
            assert_eq!((s0, c0), (s1, c1), "stamped and fused the same");
        }
    }
}
