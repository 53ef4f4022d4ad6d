//! The `imu` driver against the register models: identification, ranges,
//! scaling and axes, the magnetometer's adjustment and flags, faults.

use embedded_hal::delay::DelayNs;
use imu::registers::*;
use imu::{Config, Error, GyroRange, Health, Magnetic, Mpu9250, MuxChannel, Part, Supervisor};
use imu_sim::{Module, SimBus};

struct NoDelay;

impl DelayNs for NoDelay {
    fn delay_ns(&mut self, _ns: u32) {}
}

const ACCEL: [f64; 3] = [0.5, -9.7, 1.2];
const GYRO: [f64; 3] = [0.3, -1.1, 2.0];
const FIELD_UT: [f64; 3] = [22.0, -5.0, -41.0];

/// Two modules, on multiplexer channels 2 and 5, both at 0x68.
fn bus() -> SimBus {
    SimBus::new(
        vec![
            Module::new(2, ADDRESS_AD0_LOW),
            Module::new(5, ADDRESS_AD0_LOW),
        ],
        7,
    )
}

fn started(bus: SimBus, channel: u8, config: Config) -> Mpu9250<SimBus> {
    let mut imu = Mpu9250::new(bus, ADDRESS_AD0_LOW, MuxChannel::new(channel), config);
    imu.init(&mut NoDelay).unwrap();
    imu
}

#[test]
fn reads_back_the_truth_in_si_units() {
    let mut imu = started(bus(), 2, Config::default());
    imu.bus_mut().modules[0].set_truth(0.0, ACCEL, GYRO, 31.5, FIELD_UT);
    let s = imu.read_inertial().unwrap();
    for a in 0..3 {
        // One LSB: 2.4 mm/s^2 at 4 g, 0.27 mrad/s at 500 dps.
        assert!(
            (f64::from(s.accel_m_per_s2[a]) - ACCEL[a]).abs() < 2.5e-3,
            "{s:?}"
        );
        assert!(
            (f64::from(s.gyro_rad_per_s[a]) - GYRO[a]).abs() < 3e-4,
            "{s:?}"
        );
    }
    assert!((s.temp_c - 31.5).abs() < 0.01, "{s:?}");
}

#[test]
fn each_module_answers_only_on_its_own_channel() {
    let mut imu = started(bus(), 5, Config::default());
    imu.bus_mut().modules[0].set_truth(0.0, ACCEL, GYRO, 25.0, FIELD_UT);
    let s = imu.read_inertial().unwrap();
    assert_eq!(
        s.accel_m_per_s2, [0.0; 3],
        "channel 5 holds the other module"
    );
}

#[test]
fn the_magnetometer_is_adjusted_remapped_and_released_by_st2() {
    let mut imu = started(bus(), 2, Config::default());
    assert_eq!(imu.read_magnetic().unwrap(), Magnetic::NotReady);
    imu.bus_mut().modules[0].set_truth(0.0, ACCEL, GYRO, 25.0, FIELD_UT);
    let Magnetic::Field(m) = imu.read_magnetic().unwrap() else {
        panic!("a sample was ready");
    };
    for a in 0..3 {
        // One LSB is 0.15 uT times the axis's adjustment (up to 1.15).
        assert!((f64::from(m[a]) - FIELD_UT[a]).abs() < 0.18, "{m:?}");
    }
    assert_eq!(
        imu.read_magnetic().unwrap(),
        Magnetic::NotReady,
        "reading ST2 released the sample"
    );
    // Continuous mode 2 measures every 10 ms, however often it is fed.
    imu.bus_mut().modules[0].set_truth(0.005, ACCEL, GYRO, 25.0, FIELD_UT);
    assert_eq!(imu.read_magnetic().unwrap(), Magnetic::NotReady);
    imu.bus_mut().modules[0].set_truth(0.01, ACCEL, GYRO, 25.0, [6000.0, 0.0, 0.0]);
    assert_eq!(imu.read_magnetic().unwrap(), Magnetic::Overflow);
}

#[test]
fn reads_before_init_are_refused() {
    let mut imu = Mpu9250::new(
        bus(),
        ADDRESS_AD0_LOW,
        MuxChannel::new(2),
        Config::default(),
    );
    assert!(matches!(imu.read_inertial(), Err(Error::NotInitialised)));
    assert!(matches!(imu.read_magnetic(), Err(Error::NotInitialised)));
}

#[test]
fn wrong_parts_are_refused_by_name() {
    for (who, expected) in [
        (WHO_AM_I_MPU6500, "MPU-6500 (no magnetometer)"),
        (0x12, "WHO_AM_I 0x12"),
    ] {
        let mut bus = bus();
        bus.modules[0].mpu.set_who_am_i(who);
        let mut imu = Mpu9250::new(bus, ADDRESS_AD0_LOW, MuxChannel::new(2), Config::default());
        let err = imu.init(&mut NoDelay).unwrap_err();
        assert!(err.to_string().contains(expected), "{who:#x}: {err}");
    }
    let mut bus = bus();
    bus.modules[0].mpu.set_who_am_i(WHO_AM_I_MPU9255);
    let mut imu = Mpu9250::new(bus, ADDRESS_AD0_LOW, MuxChannel::new(2), Config::default());
    assert_eq!(imu.init(&mut NoDelay).unwrap(), Part::Mpu9255);
}

#[test]
fn an_absent_module_is_a_bus_error_not_a_panic() {
    let mut imu = Mpu9250::new(
        bus(),
        ADDRESS_AD0_LOW,
        MuxChannel::new(3),
        Config::default(),
    );
    assert!(matches!(imu.init(&mut NoDelay), Err(Error::Bus(_))));
    let mut bus = bus();
    bus.modules[0].faults.absent = true;
    let mut imu = Mpu9250::new(bus, ADDRESS_AD0_LOW, MuxChannel::new(2), Config::default());
    assert!(matches!(imu.init(&mut NoDelay), Err(Error::Bus(_))));
}

#[test]
fn a_wider_gyro_range_reads_fast_rates_unsaturated() {
    let fast = [20.0, -25.0, 30.0]; // rad/s: beyond 500 dps, inside 2000
    let mut narrow = started(bus(), 2, Config::default());
    narrow.bus_mut().modules[0].set_truth(0.0, ACCEL, fast, 25.0, FIELD_UT);
    let clipped = narrow.read_inertial().unwrap().gyro_rad_per_s;
    assert!(
        f64::from(clipped[2]) < 9.0,
        "500 dps saturates: {clipped:?}"
    );
    let config = Config {
        gyro_range: GyroRange::Dps2000,
        ..Config::default()
    };
    let mut wide = started(bus(), 2, config);
    wide.bus_mut().modules[0].set_truth(0.0, ACCEL, fast, 25.0, FIELD_UT);
    let g = wide.read_inertial().unwrap().gyro_rad_per_s;
    for a in 0..3 {
        assert!((f64::from(g[a]) - fast[a]).abs() < 2e-3, "{g:?}");
    }
}

#[test]
fn nacks_degrade_then_reset_and_the_module_recovers() {
    let mut imu = started(bus(), 2, Config::default());
    let mut supervisor = Supervisor::new(3);
    imu.bus_mut().modules[0].faults.nack_probability = 1.0;
    let mut resets = 0;
    for _ in 0..9 {
        match imu.read_inertial() {
            Ok(_) => supervisor.success(),
            // After a failed re-init the driver refuses to read until an
            // init succeeds: also a failure.
            Err(Error::Bus(_) | Error::NotInitialised) => {
                if supervisor.failure() {
                    resets += 1;
                    let _ = imu.init(&mut NoDelay);
                }
            }
            Err(e) => panic!("{e}"),
        }
    }
    assert_eq!(resets, 3);
    assert_eq!(supervisor.health(), Health::Failed);
    imu.bus_mut().modules[0].faults.nack_probability = 0.0;
    imu.init(&mut NoDelay).unwrap();
    imu.read_inertial().unwrap();
    supervisor.success();
    assert_eq!(supervisor.health(), Health::Ok);
    assert!(imu.bus_mut().nacks >= 3, "the bus counted the NACKs");
}

#[test]
fn frozen_data_is_refused_once_it_repeats_too_often() {
    let mut imu = started(bus(), 2, Config::default());
    imu.bus_mut().modules[0].set_truth(0.0, ACCEL, GYRO, 25.0, FIELD_UT);
    let before = imu.read_inertial().unwrap();
    imu.bus_mut().modules[0].faults.stuck = true;
    imu.bus_mut().modules[0].set_truth(1.0, [0.0; 3], [0.0; 3], 40.0, [0.0; 3]);
    // Reading faster than the part samples repeats a burst a few times.
    for _ in 1..imu::FROZEN_AFTER_REPEATS {
        assert_eq!(imu.read_inertial().unwrap(), before, "the registers froze");
    }
    assert!(matches!(imu.read_inertial(), Err(Error::Frozen)));
    assert!(
        matches!(imu.read_inertial(), Err(Error::Frozen)),
        "and stays refused"
    );
    // Sampling again, it is read again.
    imu.bus_mut().modules[0].faults.stuck = false;
    imu.bus_mut().modules[0].set_truth(2.0, ACCEL, GYRO, 25.5, FIELD_UT);
    imu.read_inertial().unwrap();
}

#[test]
fn a_module_pegged_at_full_scale_is_refused_as_saturated() {
    let mut imu = started(bus(), 2, Config::default());
    imu.bus_mut().modules[0].faults.saturated = true;
    for k in 1..imu::SATURATED_AFTER_READS {
        // Distinct bursts (the temperature moves), so none is "frozen".
        let temp_c = 25.0 + f64::from(k);
        imu.bus_mut().modules[0].set_truth(0.0, ACCEL, GYRO, temp_c, FIELD_UT);
        assert!(
            imu.read_inertial().is_ok(),
            "a clip or two is a shock, passed on"
        );
    }
    imu.bus_mut().modules[0].set_truth(0.0, ACCEL, GYRO, 40.0, FIELD_UT);
    assert!(matches!(imu.read_inertial(), Err(Error::Saturated)));
    imu.bus_mut().modules[0].faults.saturated = false;
    imu.bus_mut().modules[0].set_truth(0.001, ACCEL, GYRO, 25.0, FIELD_UT);
    imu.read_inertial().unwrap();
}

#[test]
fn the_data_registers_lag_the_motion_by_the_configured_filters_delay() {
    // The default 41 Hz filter: the gyro 5.9 ms behind, the accelerometer
    // 4.88 ms (the register map's tables), at the 1 kHz the rig sets.
    let mut imu = started(bus(), 2, Config::default());
    let (still, moving) = ([0.0, 0.0, 9.8], [0.0, 0.0, 1.0]);
    let gyro_z_and_accel_z_at = |imu: &mut Mpu9250<SimBus>, ms: u32| {
        let t = f64::from(ms) * 1e-3;
        let (a, g) = if ms >= 10 {
            (moving, [0.0, 0.0, 2.0])
        } else {
            (still, [0.0; 3])
        };
        imu.bus_mut().modules[0].set_truth(t, a, g, 25.0, FIELD_UT);
        let s = imu.read_inertial().unwrap();
        (
            f64::from(s.gyro_rad_per_s[2]),
            f64::from(s.accel_m_per_s2[2]),
        )
    };
    let seen: Vec<(f64, f64)> = (0..30)
        .map(|ms| gyro_z_and_accel_z_at(&mut imu, ms))
        .collect();
    // The truth steps between 9 and 10 ms; it is through in full once
    // 10 ms lies a delay back: the gyro at 16 ms (10 + 5.9), the
    // accelerometer at 15 (10 + 4.88), after a part of it a cycle before.
    let first = |f: &dyn Fn(&(f64, f64)) -> bool| seen.iter().position(f).unwrap();
    assert_eq!(first(&|s| s.0 > 1e-3), 15, "gyro {seen:?}");
    assert_eq!(first(&|s| s.0 > 1.999), 16, "gyro {seen:?}");
    assert_eq!(first(&|s| s.1 < 9.7), 14, "accelerometer {seen:?}");
    assert_eq!(first(&|s| s.1 < 1.01), 15, "accelerometer {seen:?}");
    assert!((seen[29].0 - 2.0).abs() < 1e-3 && (seen[29].1 - 1.0).abs() < 3e-3);
    assert_eq!(imu.config().dlpf.gyro_delay_s(), 5.9e-3);
}
