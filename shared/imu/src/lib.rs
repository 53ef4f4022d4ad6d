//! A driver for one MPU-9250 (or MPU-9255) module with its AK8963
//! magnetometer, generic over `embedded_hal::i2c::I2c`, optionally behind a
//! TCA9548A multiplexer channel. It runs the datasheet's reset and init
//! sequence, refuses a wrong part by name (an MPU-6500 answers 0x70 and has
//! no magnetometer), configures ranges and the DLPF, and reads bursts in SI
//! units. [`Supervisor`] turns repeated failures into a reset, as PX4's
//! drivers do.

pub mod registers;
mod supervisor;

pub use supervisor::{Health, Supervisor};

use embedded_hal::delay::DelayNs;
use embedded_hal::i2c::I2c;
use registers::*;

/// Standard gravity, m/s^2.
pub const G_M_PER_S2: f32 = 9.806_65;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GyroRange {
    Dps250 = 0,
    Dps500 = 1,
    Dps1000 = 2,
    Dps2000 = 3,
}

impl GyroRange {
    /// LSB per degree per second.
    pub fn lsb_per_dps(self) -> f32 {
        [131.0, 65.5, 32.8, 16.4][self as usize]
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AccelRange {
    G2 = 0,
    G4 = 1,
    G8 = 2,
    G16 = 3,
}

impl AccelRange {
    pub fn lsb_per_g(self) -> f32 {
        [16384.0, 8192.0, 4096.0, 2048.0][self as usize]
    }
}

/// Digital low-pass filter setting (`DLPF_CFG` and `A_DLPFCFG`), by the
/// gyro's bandwidth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dlpf {
    Hz184 = 1,
    Hz92 = 2,
    Hz41 = 3,
    Hz20 = 4,
    Hz10 = 5,
    Hz5 = 6,
}

/// The gyro's delay behind the motion at each `DLPF_CFG` (0-7), s: the
/// register map's table (250, 184, 92, 41, 20, 10, 5 and 3600 Hz).
const GYRO_DELAY_S: [f64; 8] = [
    0.97e-3, 2.9e-3, 3.9e-3, 5.9e-3, 9.9e-3, 17.85e-3, 33.48e-3, 0.17e-3,
];
/// The accelerometer's at each `A_DLPFCFG` (0-7), s (218.1, 218.1, 99,
/// 44.8, 21.2, 10.2, 5.05 and 420 Hz).
const ACCEL_DELAY_S: [f64; 8] = [
    1.88e-3, 1.88e-3, 2.88e-3, 4.88e-3, 8.87e-3, 16.83e-3, 32.48e-3, 1.38e-3,
];

/// The gyro's delay at `DLPF_CFG` `bits` (its low three are used).
pub fn gyro_delay_s(bits: u8) -> f64 {
    GYRO_DELAY_S[usize::from(bits & 7)]
}

/// The accelerometer's delay at `A_DLPFCFG` `bits` (its low three).
pub fn accel_delay_s(bits: u8) -> f64 {
    ACCEL_DELAY_S[usize::from(bits & 7)]
}

impl Dlpf {
    /// How far the gyro's readings lag the motion: what a sample's stamp
    /// must take off to say when the module moved so.
    pub fn gyro_delay_s(self) -> f64 {
        gyro_delay_s(self as u8)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Config {
    pub gyro_range: GyroRange,
    pub accel_range: AccelRange,
    pub dlpf: Dlpf,
    /// Output rate = 1 kHz / (1 + divider).
    pub sample_rate_divider: u8,
}

impl Default for Config {
    /// 500 dps and 4 g (a bending endoscope tip), 41 Hz DLPF, 200 Hz.
    fn default() -> Self {
        Self {
            gyro_range: GyroRange::Dps500,
            accel_range: AccelRange::G4,
            dlpf: Dlpf::Hz41,
            sample_rate_divider: 4,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    Mpu9250,
    Mpu9255,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Error<E> {
    Bus(E),
    /// WHO_AM_I 0x70: an MPU-6500, which has no magnetometer.
    Mpu6500NoMagnetometer,
    /// WHO_AM_I answered something no MPU-9250 family part does.
    WrongPart {
        who_am_i: u8,
    },
    /// The AK8963 behind the bypass did not identify itself.
    WrongMagnetometer {
        wia: u8,
    },
    /// A read before `init` succeeded.
    NotInitialised,
    /// An accelerometer or gyro axis read full scale
    /// [`SATURATED_AFTER_READS`] times in a row: the part is pegged.
    Saturated,
    /// The same inertial burst [`FROZEN_AFTER_REPEATS`] times in a row:
    /// the part stopped sampling (its noise alone changes a healthy
    /// part's burst every sample).
    Frozen,
}

/// Identical inertial bursts in a row that mean a frozen part: 100 ms of
/// samples at the default 200 Hz, however much faster it is read.
pub const FROZEN_AFTER_REPEATS: u16 = 20;

/// Clipped bursts in a row that mean a pegged part. A single clipped one
/// is passed on: a shock beyond the range (a stick-slip jump of the tip
/// outruns 500 dps for a sample) is still best told by its clipped value.
pub const SATURATED_AFTER_READS: u16 = 5;

impl<E: core::fmt::Debug> core::fmt::Display for Error<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Bus(e) => write!(f, "I2C: {e:?}"),
            Self::Mpu6500NoMagnetometer => write!(
                f,
                "WHO_AM_I 0x70: an MPU-6500 (no magnetometer), expected an MPU-9250 (0x71) or MPU-9255 (0x73)"
            ),
            Self::WrongPart { who_am_i } => write!(
                f,
                "WHO_AM_I {who_am_i:#04x}: expected an MPU-9250 (0x71) or MPU-9255 (0x73)"
            ),
            Self::WrongMagnetometer { wia } => {
                write!(f, "AK8963 WIA {wia:#04x}: expected 0x48")
            }
            Self::NotInitialised => write!(f, "read before a successful init"),
            Self::Saturated => write!(
                f,
                "an accelerometer or gyro axis at full scale {SATURATED_AFTER_READS} times in a row"
            ),
            Self::Frozen => write!(
                f,
                "the same reading {FROZEN_AFTER_REPEATS} times in a row: the part stopped sampling"
            ),
        }
    }
}

/// One accelerometer, gyro and temperature sample, in the sensor frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Inertial {
    pub accel_m_per_s2: [f32; 3],
    pub gyro_rad_per_s: [f32; 3],
    pub temp_c: f32,
}

/// A magnetometer sample, already in the accelerometer's axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Magnetic {
    Field([f32; 3]),
    /// No new sample since the last read.
    NotReady,
    /// The field exceeded the range (`HOFL`): discarded.
    Overflow,
}

/// A TCA9548A channel the module sits behind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MuxChannel(u8);

impl MuxChannel {
    /// Channels 0-7.
    pub fn new(channel: u8) -> Option<Self> {
        (channel < 8).then_some(Self(channel))
    }
}

pub struct Mpu9250<I2C> {
    bus: I2C,
    address: u8,
    mux: Option<MuxChannel>,
    config: Config,
    /// AK8963 sensitivity adjustment per axis (from its fuse ROM).
    mag_adjust: Option<[f32; 3]>,
    /// The last inertial burst, and how many times in a row it came.
    last_burst: [u8; 14],
    repeats: u16,
    /// Clipped bursts in a row.
    clipped: u16,
}

type Result<T, E> = core::result::Result<T, Error<E>>;

impl<I2C> Mpu9250<I2C> {
    /// The configuration `init` writes.
    pub fn config(&self) -> &Config {
        &self.config
    }
}

impl<I2C: I2c> Mpu9250<I2C> {
    pub fn new(bus: I2C, address: u8, mux: Option<MuxChannel>, config: Config) -> Self {
        Self {
            bus,
            address,
            mux,
            config,
            mag_adjust: None,
            last_burst: [0; 14],
            repeats: 0,
            clipped: 0,
        }
    }

    /// Gives the bus back.
    pub fn release(self) -> I2C {
        self.bus
    }

    /// The bus, for whoever shares it (and for simulations to drive it).
    pub fn bus_mut(&mut self) -> &mut I2C {
        &mut self.bus
    }

    /// Reset, identify, configure and start the magnetometer.
    pub fn init(&mut self, delay: &mut impl DelayNs) -> Result<Part, I2C::Error> {
        self.mag_adjust = None;
        (self.repeats, self.clipped) = (0, 0);
        self.write(self.address, PWR_MGMT_1, PWR_MGMT_1_H_RESET)?;
        delay.delay_ms(100);
        self.write(self.address, PWR_MGMT_1, PWR_MGMT_1_CLKSEL_PLL)?;
        let part = match self.read(self.address, WHO_AM_I)? {
            WHO_AM_I_MPU9250 => Part::Mpu9250,
            WHO_AM_I_MPU9255 => Part::Mpu9255,
            WHO_AM_I_MPU6500 => return Err(Error::Mpu6500NoMagnetometer),
            who_am_i => return Err(Error::WrongPart { who_am_i }),
        };
        let c = self.config;
        self.write(self.address, PWR_MGMT_2, 0x00)?;
        self.write(self.address, SMPLRT_DIV, c.sample_rate_divider)?;
        self.write(self.address, CONFIG, c.dlpf as u8)?;
        self.write(self.address, GYRO_CONFIG, (c.gyro_range as u8) << 3)?;
        self.write(self.address, ACCEL_CONFIG, (c.accel_range as u8) << 3)?;
        self.write(self.address, ACCEL_CONFIG_2, c.dlpf as u8)?;
        // The magnetometer on the main bus: no I2C master, bypass on.
        self.write(self.address, USER_CTRL, 0x00)?;
        self.write(self.address, INT_PIN_CFG, INT_PIN_CFG_BYPASS_EN)?;
        delay.delay_ms(10);
        self.init_magnetometer(delay)?;
        Ok(part)
    }

    fn init_magnetometer(&mut self, delay: &mut impl DelayNs) -> Result<(), I2C::Error> {
        let wia = self.read(AK8963_ADDRESS, AK8963_WIA)?;
        if wia != AK8963_WIA_VALUE {
            return Err(Error::WrongMagnetometer { wia });
        }
        self.write(AK8963_ADDRESS, AK8963_CNTL2, AK8963_CNTL2_SRST)?;
        delay.delay_ms(10);
        self.write(AK8963_ADDRESS, AK8963_CNTL1, AK8963_CNTL1_FUSE_ROM)?;
        delay.delay_ms(10);
        let mut asa = [0u8; 3];
        self.read_burst(AK8963_ADDRESS, AK8963_ASAX, &mut asa)?;
        self.write(AK8963_ADDRESS, AK8963_CNTL1, AK8963_CNTL1_POWER_DOWN)?;
        delay.delay_ms(10);
        self.write(AK8963_ADDRESS, AK8963_CNTL1, AK8963_CNTL1_CONT_100HZ_16BIT)?;
        // Datasheet 8.3.11: adj = raw * ((ASA - 128) / 256 + 1).
        self.mag_adjust = Some(asa.map(|a| (f32::from(a) - 128.0) / 256.0 + 1.0));
        Ok(())
    }

    /// One burst of accelerometer, temperature and gyro.
    pub fn read_inertial(&mut self) -> Result<Inertial, I2C::Error> {
        self.mag_adjust.ok_or(Error::NotInitialised)?;
        self.select()?;
        self.inertial_on_channel()
    }

    fn inertial_on_channel(&mut self) -> Result<Inertial, I2C::Error> {
        let mut raw = [0u8; 14];
        self.burst_on_channel(self.address, ACCEL_XOUT_H, &mut raw)?;
        self.check_plausible(&raw)?;
        let word = |i: usize| f32::from(i16::from_be_bytes([raw[2 * i], raw[2 * i + 1]]));
        let accel_scale = G_M_PER_S2 / self.config.accel_range.lsb_per_g();
        let gyro_scale = (1.0 / self.config.gyro_range.lsb_per_dps()).to_radians();
        Ok(Inertial {
            accel_m_per_s2: [0, 1, 2].map(|a| word(a) * accel_scale),
            temp_c: word(3) / 333.87 + 21.0,
            gyro_rad_per_s: [4, 5, 6].map(|a| word(a) * gyro_scale),
        })
    }

    /// The magnetometer's latest sample, in uT and the accelerometer's axes.
    /// Reads through ST2, which releases the next sample.
    pub fn read_magnetic(&mut self) -> Result<Magnetic, I2C::Error> {
        self.mag_adjust.ok_or(Error::NotInitialised)?;
        self.select()?;
        self.magnetic_on_channel()
    }

    /// One inertial burst and the magnetometer's news, with the
    /// multiplexer selected once for both (the modules' reads take half as
    /// many bus transactions as two separate calls).
    pub fn read_sample(&mut self) -> Result<(Inertial, Magnetic), I2C::Error> {
        self.mag_adjust.ok_or(Error::NotInitialised)?;
        self.select()?;
        let inertial = self.inertial_on_channel()?;
        Ok((inertial, self.magnetic_on_channel()?))
    }

    fn magnetic_on_channel(&mut self) -> Result<Magnetic, I2C::Error> {
        let adjust = self.mag_adjust.ok_or(Error::NotInitialised)?;
        let mut st1 = [0u8; 1];
        self.burst_on_channel(AK8963_ADDRESS, AK8963_ST1, &mut st1)?;
        if st1[0] & AK8963_ST1_DRDY == 0 {
            return Ok(Magnetic::NotReady);
        }
        let mut raw = [0u8; 7];
        self.burst_on_channel(AK8963_ADDRESS, AK8963_HXL, &mut raw)?;
        if raw[6] & AK8963_ST2_HOFL != 0 {
            return Ok(Magnetic::Overflow);
        }
        let m = [0, 1, 2].map(|a| {
            f32::from(i16::from_le_bytes([raw[2 * a], raw[2 * a + 1]]))
                * adjust[a]
                * AK8963_UT_PER_LSB
        });
        // Datasheet: the AK8963's axes are the accelerometer's y, x, -z.
        Ok(Magnetic::Field([m[1], m[0], -m[2]]))
    }

    /// Refuses a burst clipped or repeated too often in a row.
    fn check_plausible(&mut self, raw: &[u8; 14]) -> Result<(), I2C::Error> {
        self.repeats = if *raw == self.last_burst {
            self.repeats.saturating_add(1)
        } else {
            0
        };
        self.last_burst = *raw;
        if self.repeats >= FROZEN_AFTER_REPEATS {
            return Err(Error::Frozen);
        }
        // Words 0-2 accelerometer, 3 temperature, 4-6 gyro.
        let clipped = [0, 1, 2, 4, 5, 6].into_iter().any(|i| {
            let w = i16::from_be_bytes([raw[2 * i], raw[2 * i + 1]]);
            w == i16::MAX || w == i16::MIN
        });
        self.clipped = if clipped {
            self.clipped.saturating_add(1)
        } else {
            0
        };
        if self.clipped >= SATURATED_AFTER_READS {
            return Err(Error::Saturated);
        }
        Ok(())
    }

    fn select(&mut self) -> Result<(), I2C::Error> {
        if let Some(MuxChannel(ch)) = self.mux {
            self.bus
                .write(TCA9548A_ADDRESS, &[1 << ch])
                .map_err(Error::Bus)?;
        }
        Ok(())
    }

    fn write(&mut self, device: u8, register: u8, value: u8) -> Result<(), I2C::Error> {
        self.select()?;
        self.bus
            .write(device, &[register, value])
            .map_err(Error::Bus)
    }

    fn read(&mut self, device: u8, register: u8) -> Result<u8, I2C::Error> {
        let mut byte = [0u8; 1];
        self.read_burst(device, register, &mut byte)?;
        Ok(byte[0])
    }

    fn read_burst(&mut self, device: u8, register: u8, out: &mut [u8]) -> Result<(), I2C::Error> {
        self.select()?;
        self.burst_on_channel(device, register, out)
    }

    /// A burst on the channel already selected.
    fn burst_on_channel(
        &mut self,
        device: u8,
        register: u8,
        out: &mut [u8],
    ) -> Result<(), I2C::Error> {
        self.bus
            .write_read(device, &[register], out)
            .map_err(Error::Bus)
    }
}
