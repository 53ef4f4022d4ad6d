//! The angle-detecting system end to end on the simulated bus: the true
//! shape drives the register maps through the IMU emulator, the drivers
//! read them, the fusion and the shape geometry give `theta` and `Phi_L`.
//! The accuracy the sensing path promises, once the modules are calibrated
//! as on the bench: RMS under 1 deg for `theta` and under 3 deg for
//! `Phi_L`, through a 450 deg configuration, at 100 Hz.

use ads::calibration::{ModuleCalibration, ModuleCalibrator};
use ads::pipeline::{Pipeline, PipelineConfig, ShapeSample};
use embedded_hal::delay::DelayNs;
use embedded_hal_bus::i2c::RefCellDevice;
use imu::registers::ADDRESS_AD0_LOW;
use imu::{Config, GyroRange, Mpu9250, MuxChannel};
use imu_sim::emulator::{EmulatorParams, ImuEmulator, MODULES};
use imu_sim::{Module, SimBus};
use nalgebra::Vector3;
use std::cell::RefCell;

struct NoDelay;

impl DelayNs for NoDelay {
    fn delay_ns(&mut self, _ns: u32) {}
}

const RATE_HZ: f64 = 100.0;

/// The paper's schedule, then 180 -> 450 deg, each change over 0.4 s.
fn phi_deg(t: f64) -> f64 {
    let changes = [(10.0, 90.0), (20.0, 45.0), (30.0, 180.0), (40.0, 450.0)];
    plant::ConfigSchedule::stepping(160.0, &changes, 0.4)
        .phi_l_rad(t)
        .to_degrees()
}

fn theta_rad(t: f64) -> [f64; 2] {
    [
        (90.0 + 60.0 * (0.4 * t).sin()).to_radians(),
        (20.0 * (0.3 * t).sin()).to_radians(),
    ]
}

/// Three modules on a simulated bus behind the emulator, read and fused
/// by the pipeline.
struct Sensed<'a> {
    bus: &'a RefCell<SimBus>,
    emulator: ImuEmulator,
    pipeline: Pipeline<RefCellDevice<'a, SimBus>>,
}

impl<'a> Sensed<'a> {
    fn new(bus: &'a RefCell<SimBus>, modules: ModuleCalibration, initial_phi_deg: f64) -> Self {
        let drivers = [0u8, 1, 2].map(|c| {
            // A hand reconfigures the tube at up to about 1000 deg/s.
            let config = Config {
                gyro_range: GyroRange::Dps2000,
                ..Config::default()
            };
            Mpu9250::new(
                RefCellDevice::new(bus),
                ADDRESS_AD0_LOW,
                MuxChannel::new(c),
                config,
            )
        });
        let config = PipelineConfig {
            modules,
            initial_phi_l_rad: initial_phi_deg.to_radians(),
            ..PipelineConfig::default()
        };
        Self {
            bus,
            emulator: ImuEmulator::new(EmulatorParams::default(), 5),
            pipeline: Pipeline::new(drivers, config),
        }
    }

    fn sample(&mut self, t: f64, theta: [f64; 2], phi_rad: f64) -> ShapeSample {
        let felt = self.emulator.feel(t, theta, phi_rad);
        for (m, f) in self.bus.borrow_mut().modules.iter_mut().zip(&felt) {
            m.set_truth(t, f.accel_m_per_s2, f.gyro_rad_per_s, 30.0, f.field_ut);
        }
        self.pipeline.sample(&mut NoDelay, 1.0 / RATE_HZ)
    }
}

fn bus(seed: u64) -> RefCell<SimBus> {
    RefCell::new(SimBus::new(
        (0..MODULES as u8)
            .map(|c| Module::new(c, ADDRESS_AD0_LOW))
            .collect(),
        seed,
    ))
}

/// The bench's module calibration: at six headings the tip bends back and
/// forth (raw fields for the hard iron), then with the hard iron corrected
/// the tube rests at three known configurations (the `Phi_L` offset).
fn calibrate_modules() -> ModuleCalibration {
    let mut calibrator = ModuleCalibrator::default();
    let bending = |t: f64| [(1.5 * (t * 0.8).sin()).abs(), 0.8 * (t * 0.5).sin()];
    for heading_deg in [0.0, 60.0, 120.0, 180.0, 240.0, 300.0] {
        let bus = bus(1);
        let mut s = Sensed::new(&bus, ModuleCalibration::default(), heading_deg);
        for k in 0..(4.0 * RATE_HZ) as usize {
            let t = k as f64 / RATE_HZ;
            let sample = s.sample(t, bending(t), f64::to_radians(heading_deg));
            for (m, r) in sample.readings.iter().enumerate() {
                if let Some(field) = r.and_then(|r| r.field_ut) {
                    calibrator.add_field(m, field);
                }
            }
        }
    }
    let hard_iron = calibrator.hard_iron().unwrap();
    for phi_deg in [45.0, 160.0, 180.0] {
        let bus = bus(2);
        let mut s = Sensed::new(&bus, hard_iron, phi_deg);
        for k in 0..(3.0 * RATE_HZ) as usize {
            let t = k as f64 / RATE_HZ;
            let sample = s.sample(t, [0.5, 0.1], f64::to_radians(phi_deg));
            if t > 1.5 && sample.failed_modules == 0 {
                calibrator.add_phi_l(sample.phi_l_rad, f64::to_radians(phi_deg));
            }
        }
    }
    calibrator.finish().unwrap()
}

/// RMS errors of `theta` and `Phi_L` (deg) through the schedule.
fn shape_errors(modules: ModuleCalibration) -> (f64, f64) {
    let bus = bus(11);
    let mut s = Sensed::new(&bus, modules, 160.0);
    let (mut theta_sq, mut phi_sq, mut n) = (0.0, 0.0, 0.0);
    for k in 0..(50.0 * RATE_HZ) as usize {
        let t = k as f64 / RATE_HZ;
        let (theta, phi) = (theta_rad(t), phi_deg(t).to_radians());
        let sample = s.sample(t, theta, phi);
        if t < 2.0 {
            continue; // the modules warm up and settle
        }
        assert_eq!(sample.failed_modules, 0, "at {t} s");
        for (got, want) in sample.theta_rad.iter().zip(theta) {
            theta_sq += (got - want).to_degrees().powi(2);
        }
        phi_sq += (sample.phi_l_rad - phi).to_degrees().powi(2);
        n += 1.0;
    }
    ((theta_sq / (2.0 * n)).sqrt(), (phi_sq / n).sqrt())
}

#[test]
fn calibrated_modules_measure_theta_within_1_deg_and_phi_l_within_3_deg_through_450_deg() {
    let modules = calibrate_modules();
    let truth = EmulatorParams::default().hard_iron_ut;
    for m in [0, 1] {
        let (got, want) = (modules.hard_iron(m), nalgebra::Vector3::from(truth[m]));
        assert!(
            (got.xy() - want.xy()).norm() < 0.5,
            "module {m}: hard iron {got} vs {want} uT"
        );
    }
    // The proximal module never turns on the bench: its heading error
    // goes into the Phi_L offset instead.
    assert_eq!(modules.hard_iron_ut[2], [0.0; 3]);
    let (theta_rms, phi_rms) = shape_errors(modules);
    eprintln!("calibrated: theta RMS {theta_rms:.3} deg, Phi_L RMS {phi_rms:.3} deg ({modules:?})");
    assert!(theta_rms < 1.0, "theta RMS {theta_rms} deg");
    assert!(phi_rms < 3.0, "Phi_L RMS {phi_rms} deg");
}

#[test]
fn uncalibrated_hard_iron_throws_the_shape_off() {
    let (theta_rms, phi_rms) = shape_errors(ModuleCalibration::default());
    eprintln!("uncalibrated: theta RMS {theta_rms:.3} deg, Phi_L RMS {phi_rms:.3} deg");
    assert!(phi_rms > 10.0, "Phi_L RMS {phi_rms} deg");
}

#[test]
fn a_lost_module_is_flagged_and_rejoins_when_it_returns() {
    let bus = RefCell::new(SimBus::new(
        (0..MODULES as u8)
            .map(|c| Module::new(c, ADDRESS_AD0_LOW))
            .collect(),
        3,
    ));
    let drivers = [0u8, 1, 2].map(|c| {
        Mpu9250::new(
            RefCellDevice::new(&bus),
            ADDRESS_AD0_LOW,
            MuxChannel::new(c),
            Config::default(),
        )
    });
    let config = PipelineConfig {
        modules: calibrate_modules(),
        ..PipelineConfig::default()
    };
    let mut pipeline = Pipeline::new(drivers, config);
    let mut emulator = ImuEmulator::new(EmulatorParams::default(), 2);
    let mut flags = vec![];
    for k in 0..600 {
        let t = f64::from(k) / RATE_HZ;
        let felt = emulator.feel(t, [1.0, 0.1], 160f64.to_radians());
        {
            let mut b = bus.borrow_mut();
            for (m, f) in b.modules.iter_mut().zip(&felt) {
                m.set_truth(t, f.accel_m_per_s2, f.gyro_rad_per_s, 30.0, f.field_ut);
            }
            // The proximal module is unplugged from 2 s to 4 s.
            b.modules[2].faults.absent = (2.0..4.0).contains(&t);
        }
        flags.push(pipeline.sample(&mut NoDelay, 1.0 / RATE_HZ).failed_modules);
    }
    assert!(flags[100..200].iter().all(|&f| f == 0));
    assert!(
        flags[210..390].iter().all(|&f| f == 1 << 2),
        "module 3 flagged while gone"
    );
    // Reset, it measures the rotation it missed (0.2 s of readings).
    assert!(
        flags[425..].iter().all(|&f| f == 0),
        "and back after it returns"
    );
}

/// Every module away for `away_s` from 3 s while the tip bends: how long
/// after the bus returns until no module is flagged, and the worst `theta`
/// error (deg) over the 2 s after that.
fn after_a_stall(away_s: f64) -> (f64, f64) {
    let bus = bus(4);
    let mut s = Sensed::new(&bus, calibrate_modules(), 160.0);
    let (mut back_s, mut worst_deg) = (None, 0.0_f64);
    for k in 0..(8.0 * RATE_HZ) as usize {
        let t = k as f64 / RATE_HZ;
        let stalled = (3.0..3.0 + away_s).contains(&t);
        for m in &mut bus.borrow_mut().modules {
            m.faults.absent = stalled;
        }
        let theta = theta_rad(t);
        let sample = s.sample(t, theta, 160f64.to_radians());
        if t < 3.0 + away_s {
            continue;
        }
        if back_s.is_none() && sample.failed_modules == 0 {
            back_s = Some(t);
        }
        if let Some(back) = back_s.filter(|b| t < b + 2.0) {
            assert_eq!(
                sample.failed_modules, 0,
                "flagged again at {t} s, back at {back}"
            );
            for (got, want) in sample.theta_rad.iter().zip(theta) {
                worst_deg = worst_deg.max((got - want).to_degrees().abs());
            }
        }
    }
    let back = back_s.expect("the modules rejoin");
    (back - (3.0 + away_s), worst_deg)
}

#[test]
fn after_a_bus_stall_the_modules_rejoin_at_once_and_measure_the_shape() {
    for away_s in [0.0, 0.03, 0.15, 1.0] {
        let (rejoin_s, worst_deg) = after_a_stall(away_s);
        eprintln!("away {away_s} s: back after {rejoin_s:.2} s, theta within {worst_deg:.2} deg");
        // Measured: 0.2 s (the 20 readings that measure the missed
        // rotation) after the stalls long enough for a reset, none after
        // 30 ms; within 0.52-0.63 deg, as without a stall. Starting over
        // took 0.7 s.
        assert!(rejoin_s <= 0.25, "away {away_s} s: back after {rejoin_s} s");
        assert!(
            worst_deg < 1.0,
            "away {away_s} s: theta off by {worst_deg} deg"
        );
    }
}

/// `ads` restarted (a new pipeline on the same modules) after 30 s of the
/// tip bending: each module's gyro bias estimate once the new pipeline is
/// healthy again, started from what the old one learnt or from zero, and
/// what the old one had learnt.
fn biases_after_a_restart(resume: bool) -> ([Vector3<f64>; 3], [Vector3<f64>; 3]) {
    let bus = bus(11);
    let modules = calibrate_modules();
    let mut s = Sensed::new(&bus, modules, 160.0);
    for k in 0..(30.0 * RATE_HZ) as usize {
        let t = k as f64 / RATE_HZ;
        s.sample(t, theta_rad(t), 160f64.to_radians());
    }
    let learnt = s.pipeline.learnt_biases();
    let mut restarted = Sensed::new(&bus, modules, 160.0);
    if resume {
        restarted.pipeline.resume(learnt);
    }
    restarted.emulator = s.emulator;
    for k in (30.0 * RATE_HZ) as usize.. {
        let t = k as f64 / RATE_HZ;
        let sample = restarted.sample(t, theta_rad(t), 160f64.to_radians());
        if sample.failed_modules == 0 {
            break;
        }
        assert!(t < 32.0, "the restarted modules warm up");
    }
    let now = restarted.pipeline.learnt_biases();
    let bias = |b: [Option<ads::fusion::LearntBias>; 3]| {
        b.map(|b| {
            b.expect("a settled module has a bias estimate")
                .bias_rad_per_s
        })
    };
    (bias(now), bias(learnt))
}

#[test]
fn a_restarted_pipeline_resumes_the_gyro_biases_its_predecessor_learnt() {
    let (resumed, learnt) = biases_after_a_restart(true);
    let (fresh, _) = biases_after_a_restart(false);
    for m in 0..3 {
        let (off_resumed, off_fresh) = (
            (resumed[m] - learnt[m]).norm(),
            (fresh[m] - learnt[m]).norm(),
        );
        eprintln!(
            "module {m}: learnt {:.4} rad/s; after the restart {off_resumed:.5} off it resumed, {off_fresh:.4} started afresh",
            learnt[m].norm()
        );
        // The estimate moves by its own learning only (a few 1e-4 rad/s in
        // the warm-up); started afresh it is back near zero.
        assert!(
            off_resumed < 1e-3,
            "module {m}: resumed {off_resumed} rad/s off"
        );
        assert!(
            off_fresh > 0.5 * learnt[m].norm(),
            "module {m}: afresh {off_fresh} rad/s off"
        );
    }
}

/// A pipeline started while the tip bends at up to `speed_rad_per_s`: the
/// worst `theta` error (deg) over the first second its modules are healthy.
fn started_in_motion(modules: ModuleCalibration, speed_rad_per_s: f64, phase_rad: f64) -> f64 {
    let bus = bus(12);
    let mut s = Sensed::new(&bus, modules, 160.0);
    let amplitude_rad = 1.0;
    let w = speed_rad_per_s / amplitude_rad;
    let theta = |t: f64| [1.6 + amplitude_rad * (w * t + phase_rad).sin(), 0.1];
    let (mut healthy_s, mut worst_deg) = (None, 0.0_f64);
    for k in 0..(4.0 * RATE_HZ) as usize {
        let t = k as f64 / RATE_HZ;
        let sample = s.sample(t, theta(t), 160f64.to_radians());
        if healthy_s.is_none() && sample.failed_modules == 0 {
            healthy_s = Some(t);
        }
        if healthy_s.is_some_and(|h| t < h + 1.0) {
            for (got, want) in sample.theta_rad.iter().zip(theta(t)) {
                worst_deg = worst_deg.max((got - want).to_degrees().abs());
            }
        }
    }
    assert!(healthy_s.is_some(), "the modules warm up");
    worst_deg
}

#[test]
fn a_pipeline_started_while_the_tip_bends_measures_the_shape_at_once() {
    // Measured over nine phases of the bending: within 0.44-1.16 deg at
    // every speed. When the first orientation was the average of the
    // warm-up's readings, taken while the tip moved, 0.6-2.5 deg at 1
    // rad/s and 0.8-6.8 deg at 2 rad/s (a restarted `ads` mid-procedure).
    let modules = calibrate_modules();
    for speed in [0.0, 0.5, 1.0, 2.0] {
        for phase in 0..9 {
            let worst_deg = started_in_motion(modules, speed, 0.7 * f64::from(phase));
            assert!(
                worst_deg < 1.5,
                "started at {speed} rad/s, phase {phase}: theta off by {worst_deg} deg"
            );
        }
    }
}
