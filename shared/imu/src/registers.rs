//! Register addresses and values, named as in the MPU-9250 and AK8963
//! datasheets (MPU-9250 Register Map and Descriptions, rev. 1.6).

/// I2C address with AD0 low; AD0 high is `ADDRESS_AD0_HIGH`.
pub const ADDRESS_AD0_LOW: u8 = 0x68;
pub const ADDRESS_AD0_HIGH: u8 = 0x69;
/// The AK8963 magnetometer, on the main bus once `BYPASS_EN` is set.
pub const AK8963_ADDRESS: u8 = 0x0C;
/// The TCA9548A multiplexer (A0-A2 low).
pub const TCA9548A_ADDRESS: u8 = 0x70;

pub const SMPLRT_DIV: u8 = 0x19;
pub const CONFIG: u8 = 0x1A;
pub const GYRO_CONFIG: u8 = 0x1B;
pub const ACCEL_CONFIG: u8 = 0x1C;
pub const ACCEL_CONFIG_2: u8 = 0x1D;
pub const INT_PIN_CFG: u8 = 0x37;
/// First of the 14-byte burst: accel xyz, temperature, gyro xyz (big-endian).
pub const ACCEL_XOUT_H: u8 = 0x3B;
pub const USER_CTRL: u8 = 0x6A;
pub const PWR_MGMT_1: u8 = 0x6B;
pub const PWR_MGMT_2: u8 = 0x6C;
pub const WHO_AM_I: u8 = 0x75;

pub const PWR_MGMT_1_H_RESET: u8 = 0x80;
/// Auto-select the best clock (the gyro's PLL).
pub const PWR_MGMT_1_CLKSEL_PLL: u8 = 0x01;
pub const INT_PIN_CFG_BYPASS_EN: u8 = 0x02;
pub const USER_CTRL_I2C_MST_EN: u8 = 0x20;

pub const WHO_AM_I_MPU9250: u8 = 0x71;
pub const WHO_AM_I_MPU9255: u8 = 0x73;
/// An MPU-6500: the same die without the magnetometer (common on fakes).
pub const WHO_AM_I_MPU6500: u8 = 0x70;

pub const AK8963_WIA: u8 = 0x00;
pub const AK8963_ST1: u8 = 0x02;
/// First of HXL..HZH (little-endian), followed by ST2.
pub const AK8963_HXL: u8 = 0x03;
pub const AK8963_ST2: u8 = 0x09;
pub const AK8963_CNTL1: u8 = 0x0A;
pub const AK8963_CNTL2: u8 = 0x0B;
pub const AK8963_ASAX: u8 = 0x10;

pub const AK8963_WIA_VALUE: u8 = 0x48;
pub const AK8963_ST1_DRDY: u8 = 0x01;
pub const AK8963_ST2_HOFL: u8 = 0x08;
pub const AK8963_CNTL1_POWER_DOWN: u8 = 0x00;
pub const AK8963_CNTL1_FUSE_ROM: u8 = 0x0F;
/// Continuous measurement mode 2 (100 Hz), 16-bit output.
pub const AK8963_CNTL1_CONT_100HZ_16BIT: u8 = 0x16;
pub const AK8963_CNTL2_SRST: u8 = 0x01;
/// 16-bit output: 0.15 uT per LSB.
pub const AK8963_UT_PER_LSB: f32 = 0.15;
