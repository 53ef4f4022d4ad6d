//! The driver against exact transaction scripts (`embedded-hal-mock`):
//! what goes on the wire, byte for byte, the multiplexer selected before
//! every register access or read (once for a read's several transfers),
//! and each fault the bus or a wrong part can produce.

use embedded_hal::delay::DelayNs;
use embedded_hal::i2c::{ErrorKind, NoAcknowledgeSource};
use embedded_hal_mock::eh1::i2c::{Mock, Transaction as T};
use imu::registers::*;
use imu::{Config, Error, Magnetic, Mpu9250, MuxChannel, Part, G_M_PER_S2};

struct NoDelay;

impl DelayNs for NoDelay {
    fn delay_ns(&mut self, _ns: u32) {}
}

const CHANNEL: u8 = 2;
const ASA: [u8; 3] = [176, 128, 64];

/// Selects the module's multiplexer channel, then `t`.
fn on_channel(t: T) -> [T; 2] {
    [T::write(TCA9548A_ADDRESS, vec![1 << CHANNEL]), t]
}

fn mpu_write(register: u8, value: u8) -> [T; 2] {
    on_channel(T::write(ADDRESS_AD0_LOW, vec![register, value]))
}

fn ak_write(register: u8, value: u8) -> [T; 2] {
    on_channel(T::write(AK8963_ADDRESS, vec![register, value]))
}

fn read(device: u8, register: u8, answer: Vec<u8>) -> [T; 2] {
    on_channel(T::write_read(device, vec![register], answer))
}

/// The datasheets' init sequence for `config`, answering as an MPU-9250.
fn init_script(config: Config) -> Vec<T> {
    let mut s = vec![];
    s.extend(mpu_write(PWR_MGMT_1, PWR_MGMT_1_H_RESET));
    s.extend(mpu_write(PWR_MGMT_1, PWR_MGMT_1_CLKSEL_PLL));
    s.extend(read(ADDRESS_AD0_LOW, WHO_AM_I, vec![WHO_AM_I_MPU9250]));
    for (register, value) in [
        (PWR_MGMT_2, 0x00),
        (SMPLRT_DIV, config.sample_rate_divider),
        (CONFIG, config.dlpf as u8),
        (GYRO_CONFIG, (config.gyro_range as u8) << 3),
        (ACCEL_CONFIG, (config.accel_range as u8) << 3),
        (ACCEL_CONFIG_2, config.dlpf as u8),
        (USER_CTRL, 0x00),
        (INT_PIN_CFG, INT_PIN_CFG_BYPASS_EN),
    ] {
        s.extend(mpu_write(register, value));
    }
    s.extend(read(AK8963_ADDRESS, AK8963_WIA, vec![AK8963_WIA_VALUE]));
    s.extend(ak_write(AK8963_CNTL2, AK8963_CNTL2_SRST));
    s.extend(ak_write(AK8963_CNTL1, AK8963_CNTL1_FUSE_ROM));
    s.extend(read(AK8963_ADDRESS, AK8963_ASAX, ASA.to_vec()));
    s.extend(ak_write(AK8963_CNTL1, AK8963_CNTL1_POWER_DOWN));
    s.extend(ak_write(AK8963_CNTL1, AK8963_CNTL1_CONT_100HZ_16BIT));
    s
}

fn driver(script: &[T]) -> Mpu9250<Mock> {
    Mpu9250::new(
        Mock::new(script),
        ADDRESS_AD0_LOW,
        MuxChannel::new(CHANNEL),
        Config::default(),
    )
}

/// Checks that the whole script was consumed.
fn finish(imu: Mpu9250<Mock>) {
    imu.release().done();
}

#[test]
fn init_is_the_datasheet_sequence_byte_for_byte() {
    let mut imu = driver(&init_script(Config::default()));
    assert_eq!(imu.init(&mut NoDelay).unwrap(), Part::Mpu9250);
    finish(imu);
}

#[test]
fn a_burst_is_decoded_with_the_configured_ranges() {
    let mut script = init_script(Config::default());
    // Big-endian words: accel z = 8192 (1 g at 4 g), temperature 0 (21 C),
    // gyro x = 66 LSB (at 500 dps, 65.5 LSB per deg/s).
    let mut burst = vec![0u8; 14];
    burst[4..6].copy_from_slice(&8192i16.to_be_bytes());
    burst[8..10].copy_from_slice(&66i16.to_be_bytes());
    script.extend(read(ADDRESS_AD0_LOW, ACCEL_XOUT_H, burst));
    let mut imu = driver(&script);
    imu.init(&mut NoDelay).unwrap();
    let s = imu.read_inertial().unwrap();
    assert!((s.accel_m_per_s2[2] - G_M_PER_S2).abs() < 1e-4, "{s:?}");
    assert!((s.temp_c - 21.0).abs() < 1e-4, "{s:?}");
    let want = (66.0f32 / 65.5).to_radians();
    assert!((s.gyro_rad_per_s[0] - want).abs() < 1e-6, "{s:?}");
    finish(imu);
}

#[test]
fn the_magnetometer_is_polled_through_st1_and_released_through_st2() {
    let mut script = init_script(Config::default());
    // Nothing new: only ST1 is read.
    script.extend(read(AK8963_ADDRESS, AK8963_ST1, vec![0]));
    // A sample: HX = 100, HY = -200, HZ = 300 LSB, ST2 clear.
    script.extend(read(AK8963_ADDRESS, AK8963_ST1, vec![AK8963_ST1_DRDY]));
    let mut data = vec![];
    for v in [100i16, -200, 300] {
        data.extend(v.to_le_bytes());
    }
    data.push(0);
    // ST1 said ready: the data follow on the channel already selected.
    script.push(T::write_read(AK8963_ADDRESS, vec![AK8963_HXL], data));
    // An overflow: the sample is discarded.
    script.extend(read(AK8963_ADDRESS, AK8963_ST1, vec![AK8963_ST1_DRDY]));
    let overflow = vec![0, 0, 0, 0, 0, 0, AK8963_ST2_HOFL];
    script.push(T::write_read(AK8963_ADDRESS, vec![AK8963_HXL], overflow));
    let mut imu = driver(&script);
    imu.init(&mut NoDelay).unwrap();
    assert_eq!(imu.read_magnetic().unwrap(), Magnetic::NotReady);
    let Magnetic::Field(m) = imu.read_magnetic().unwrap() else {
        panic!("a sample was ready");
    };
    let adjust = ASA.map(|a| (f32::from(a) - 128.0) / 256.0 + 1.0);
    let ut = |lsb: f32, axis: usize| lsb * adjust[axis] * AK8963_UT_PER_LSB;
    // In the accelerometer's axes: (HY, HX, -HZ).
    let want = [ut(-200.0, 1), ut(100.0, 0), -ut(300.0, 2)];
    for (got, want) in m.iter().zip(want) {
        assert!((got - want).abs() < 1e-4, "{m:?}");
    }
    assert_eq!(imu.read_magnetic().unwrap(), Magnetic::Overflow);
    finish(imu);
}

#[test]
fn wrong_parts_are_refused_by_name_and_nothing_more_is_sent() {
    for (who_am_i, expected) in [
        (WHO_AM_I_MPU6500, Error::Mpu6500NoMagnetometer),
        (0x12, Error::WrongPart { who_am_i: 0x12 }),
    ] {
        let mut script = vec![];
        script.extend(mpu_write(PWR_MGMT_1, PWR_MGMT_1_H_RESET));
        script.extend(mpu_write(PWR_MGMT_1, PWR_MGMT_1_CLKSEL_PLL));
        script.extend(read(ADDRESS_AD0_LOW, WHO_AM_I, vec![who_am_i]));
        let mut imu = driver(&script);
        assert_eq!(imu.init(&mut NoDelay).unwrap_err(), expected);
        finish(imu);
    }
}

#[test]
fn a_nack_is_a_bus_error_and_reads_before_init_are_refused() {
    let nack = ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address);
    let script = [T::write(TCA9548A_ADDRESS, vec![1 << CHANNEL]).with_error(nack)];
    let mut imu = driver(&script);
    assert_eq!(imu.init(&mut NoDelay).unwrap_err(), Error::Bus(nack));
    assert_eq!(imu.read_inertial().unwrap_err(), Error::NotInitialised);
    assert_eq!(imu.read_magnetic().unwrap_err(), Error::NotInitialised);
    finish(imu);
}

#[test]
fn a_sample_selects_the_channel_once_for_the_burst_and_the_magnetometer() {
    let mut script = init_script(Config::default());
    script.push(T::write(TCA9548A_ADDRESS, vec![1 << CHANNEL]));
    script.push(T::write_read(
        ADDRESS_AD0_LOW,
        vec![ACCEL_XOUT_H],
        vec![0; 14],
    ));
    script.push(T::write_read(AK8963_ADDRESS, vec![AK8963_ST1], vec![0]));
    let mut imu = driver(&script);
    imu.init(&mut NoDelay).unwrap();
    let (_, magnetic) = imu.read_sample().unwrap();
    assert_eq!(magnetic, Magnetic::NotReady);
    finish(imu);
}
