//! The angle-detecting system end to end on the simulated bus: the true
//! shape drives the register maps through the IMU emulator, the drivers
//! read them, the fusion and the shape geometry give `theta` and `Phi_L`.
//! The accuracy the sensing path promises: RMS under 1 deg for `theta` and
//! under 3 deg for `Phi_L`, through a 450 deg configuration, at 100 Hz.

use ads::pipeline::{Pipeline, PipelineConfig};
use embedded_hal::delay::DelayNs;
use embedded_hal_bus::i2c::RefCellDevice;
use imu::registers::ADDRESS_AD0_LOW;
use imu::{Config, GyroRange, Mpu9250, MuxChannel};
use imu_sim::emulator::{EmulatorParams, ImuEmulator, MODULES};
use imu_sim::{Module, SimBus};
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

#[test]
fn shape_is_measured_within_1_deg_and_phi_l_within_3_deg_through_450_deg() {
    let bus = RefCell::new(SimBus::new(
        (0..MODULES as u8)
            .map(|c| Module::new(c, ADDRESS_AD0_LOW))
            .collect(),
        11,
    ));
    let drivers = [0u8, 1, 2].map(|c| {
        // A hand reconfigures the tube at up to about 1000 deg/s.
        let config = Config {
            gyro_range: GyroRange::Dps2000,
            ..Config::default()
        };
        Mpu9250::new(
            RefCellDevice::new(&bus),
            ADDRESS_AD0_LOW,
            MuxChannel::new(c),
            config,
        )
    });
    let mut pipeline = Pipeline::new(drivers, PipelineConfig::default());
    let mut emulator = ImuEmulator::new(EmulatorParams::default(), 5);
    let (mut theta_sq, mut phi_sq, mut n) = (0.0, 0.0, 0.0);
    let mut worst_phi_deg: f64 = 0.0;
    for k in 0..(50.0 * RATE_HZ) as usize {
        let t = k as f64 / RATE_HZ;
        let (theta, phi) = (theta_rad(t), phi_deg(t).to_radians());
        let felt = emulator.feel(t, theta, phi);
        for (m, f) in bus.borrow_mut().modules.iter_mut().zip(&felt) {
            m.set_truth(t, f.accel_m_per_s2, f.gyro_rad_per_s, 30.0, f.field_ut);
        }
        let s = pipeline.sample(&mut NoDelay, 1.0 / RATE_HZ);
        if t < 2.0 {
            continue; // the modules warm up and settle
        }
        assert_eq!(s.failed_modules, 0, "at {t} s");
        for (got, want) in s.theta_rad.iter().zip(theta) {
            theta_sq += (got - want).to_degrees().powi(2);
        }
        let phi_err = (s.phi_l_rad - phi).to_degrees();
        phi_sq += phi_err * phi_err;
        worst_phi_deg = worst_phi_deg.max(phi_err.abs());
        n += 1.0;
    }
    let theta_rms = (theta_sq / (2.0 * n)).sqrt();
    let phi_rms = (phi_sq / n).sqrt();
    eprintln!(
        "theta RMS {theta_rms:.3} deg, Phi_L RMS {phi_rms:.3} deg, worst {worst_phi_deg:.2} deg"
    );
    assert!(theta_rms < 1.0, "theta RMS {theta_rms} deg");
    assert!(phi_rms < 3.0, "Phi_L RMS {phi_rms} deg");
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
    let mut pipeline = Pipeline::new(drivers, PipelineConfig::default());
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
    // Reset, it warms up again (0.2 s of readings, 0.5 s to settle).
    assert!(
        flags[480..].iter().all(|&f| f == 0),
        "and back after it returns"
    );
}
