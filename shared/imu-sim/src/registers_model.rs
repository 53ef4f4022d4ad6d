//! Register-level models of the two parts, per their datasheets.

use imu::registers::*;
use std::collections::VecDeque;

/// How much of the truth's past the DLPF model keeps: beyond the longest
/// delay (33.5 ms at 5 Hz).
const HISTORY_S: f64 = 0.04;

/// One truth sample: time (s), specific force, rate.
type Felt = (f64, [f64; 3], [f64; 3]);

/// The MPU-9250's register file: configuration as written, data registers
/// encoding the truth with the configured ranges, as late as the
/// configured low-pass filters make a real part (each its group delay):
/// a real module's 41 Hz filter shows the motion of 5.9 ms before.
#[derive(Debug, Clone)]
pub struct Mpu9250Model {
    regs: [u8; 128],
    who_am_i: u8,
    truth: ([f64; 3], [f64; 3], f64),
    /// The truth's recent samples, oldest first.
    history: VecDeque<Felt>,
}

impl Default for Mpu9250Model {
    fn default() -> Self {
        Self::new()
    }
}

impl Mpu9250Model {
    pub fn new() -> Self {
        let mut m = Self {
            regs: [0; 128],
            who_am_i: WHO_AM_I_MPU9250,
            truth: ([0.0; 3], [0.0; 3], 25.0),
            history: VecDeque::new(),
        };
        m.reset();
        m
    }

    /// Fault knob: answer another WHO_AM_I (0x70: an MPU-6500).
    pub fn set_who_am_i(&mut self, value: u8) {
        self.who_am_i = value;
        self.reset();
    }

    fn reset(&mut self) {
        self.regs = [0; 128];
        self.regs[usize::from(PWR_MGMT_1)] = 0x01;
        self.regs[usize::from(WHO_AM_I)] = self.who_am_i;
        self.encode();
    }

    /// The AK8963 is on the main bus.
    pub fn bypass(&self) -> bool {
        self.regs[usize::from(INT_PIN_CFG)] & INT_PIN_CFG_BYPASS_EN != 0
            && self.regs[usize::from(USER_CTRL)] & USER_CTRL_I2C_MST_EN == 0
    }

    pub fn write(&mut self, register: u8, value: u8) {
        let r = usize::from(register & 0x7f);
        if register == PWR_MGMT_1 && value & PWR_MGMT_1_H_RESET != 0 {
            self.reset();
            return;
        }
        if register == WHO_AM_I || (usize::from(ACCEL_XOUT_H)..=0x48).contains(&r) {
            return; // read-only
        }
        self.regs[r] = value;
        self.encode();
    }

    pub fn read(&self, register: u8) -> u8 {
        self.regs[usize::from(register & 0x7f)]
    }

    /// Specific force (m/s^2), rate (rad/s) and temperature (C) at
    /// `time_s`; the data registers show them once the filters' delay has
    /// passed. Time going back starts the history again.
    pub fn set_sample(&mut self, time_s: f64, accel: [f64; 3], gyro: [f64; 3], temp_c: f64) {
        if self
            .history
            .back()
            .is_some_and(|&(t, _, _)| time_s.partial_cmp(&t) != Some(std::cmp::Ordering::Greater))
        {
            self.history.clear();
        }
        self.history.push_back((time_s, accel, gyro));
        while self.history.len() > 2 && self.history[1].0 < time_s - HISTORY_S {
            self.history.pop_front();
        }
        let gyro_at = time_s - imu::gyro_delay_s(self.regs[usize::from(CONFIG)]);
        let accel_at = time_s - imu::accel_delay_s(self.regs[usize::from(ACCEL_CONFIG_2)]);
        self.truth = (self.felt_at(accel_at).1, self.felt_at(gyro_at).2, temp_c);
        self.encode();
    }

    /// Every data word at full scale, as a pegged part reads, whatever
    /// the filters held.
    pub fn set_pegged(&mut self, temp_c: f64) {
        self.truth = ([1e6; 3], [1e6; 3], temp_c);
        self.encode();
    }

    /// The truth at `time_s`, interpolated in the history (the oldest kept
    /// before it starts).
    fn felt_at(&self, time_s: f64) -> Felt {
        let k = self.history.partition_point(|&(t, _, _)| t <= time_s);
        match (
            k.checked_sub(1).map(|i| self.history[i]),
            self.history.get(k),
        ) {
            (Some(a), Some(b)) => {
                let w = (time_s - a.0) / (b.0 - a.0);
                let mix = |x: [f64; 3], y: [f64; 3]| [0, 1, 2].map(|i| x[i] + w * (y[i] - x[i]));
                (time_s, mix(a.1, b.1), mix(a.2, b.2))
            }
            (Some(a), None) => a,
            (None, Some(&b)) => b,
            (None, None) => (time_s, self.truth.0, self.truth.1),
        }
    }

    fn encode(&mut self) {
        let (accel, gyro, temp_c) = self.truth;
        let accel_lsb = [16384.0, 8192.0, 4096.0, 2048.0]
            [usize::from((self.regs[usize::from(ACCEL_CONFIG)] >> 3) & 3)];
        let gyro_lsb =
            [131.0, 65.5, 32.8, 16.4][usize::from((self.regs[usize::from(GYRO_CONFIG)] >> 3) & 3)];
        let g = f64::from(imu::G_M_PER_S2);
        let mut words = [0i16; 7];
        for a in 0..3 {
            words[a] = saturate(accel[a] / g * accel_lsb);
            words[4 + a] = saturate(gyro[a].to_degrees() * gyro_lsb);
        }
        words[3] = saturate((temp_c - 21.0) * 333.87);
        for (k, w) in words.iter().enumerate() {
            let [hi, lo] = w.to_be_bytes();
            self.regs[usize::from(ACCEL_XOUT_H) + 2 * k] = hi;
            self.regs[usize::from(ACCEL_XOUT_H) + 2 * k + 1] = lo;
        }
    }
}

fn saturate(x: f64) -> i16 {
    x.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

/// The AK8963: identification, fuse ROM, single/continuous modes, data
/// ready and overflow flags; reading ST2 releases the next sample. In
/// continuous mode 2 it measures every 10 ms, whatever the host polls.
#[derive(Debug, Clone)]
pub struct Ak8963Model {
    mode: u8,
    asa: [u8; 3],
    raw: [i16; 3],
    ready: bool,
    overflow: bool,
    next_measurement_s: Option<f64>,
}

/// Continuous mode 2's measurement period.
const AK_PERIOD_S: f64 = 0.01;

/// The 16-bit output's full scale, LSB (datasheet: +/-32760, 4912 uT).
const AK_FULL_SCALE: f64 = 32760.0;

impl Ak8963Model {
    /// `asa`: the part's sensitivity adjustment values in its fuse ROM.
    pub fn new(asa: [u8; 3]) -> Self {
        Self {
            mode: AK8963_CNTL1_POWER_DOWN,
            asa,
            raw: [0; 3],
            ready: false,
            overflow: false,
            next_measurement_s: None,
        }
    }

    pub fn write(&mut self, register: u8, value: u8) {
        match register {
            AK8963_CNTL1 => {
                self.mode = value;
                self.next_measurement_s = None;
            }
            AK8963_CNTL2 if value & AK8963_CNTL2_SRST != 0 => {
                self.mode = AK8963_CNTL1_POWER_DOWN;
                self.ready = false;
            }
            _ => {}
        }
    }

    pub fn read(&mut self, register: u8) -> u8 {
        let data = |a: usize, high: bool| {
            let [lo, hi] = self.raw[a].to_le_bytes();
            if high {
                hi
            } else {
                lo
            }
        };
        match register {
            AK8963_WIA => AK8963_WIA_VALUE,
            AK8963_ST1 => u8::from(self.ready),
            r @ AK8963_HXL..=0x08 => {
                let k = usize::from(r - AK8963_HXL);
                data(k / 2, k % 2 == 1)
            }
            AK8963_ST2 => {
                let st2 = if self.overflow { AK8963_ST2_HOFL } else { 0 };
                self.ready = false;
                st2
            }
            AK8963_CNTL1 => self.mode,
            r @ AK8963_ASAX..=0x12 if self.mode == AK8963_CNTL1_FUSE_ROM => {
                self.asa[usize::from(r - AK8963_ASAX)]
            }
            _ => 0,
        }
    }

    /// The field in the accelerometer's axes, uT, at `time_s`: latched
    /// into the data registers when a measurement is due.
    pub fn set_field(&mut self, time_s: f64, field_ut: [f64; 3]) {
        if self.mode != AK8963_CNTL1_CONT_100HZ_16BIT {
            return;
        }
        let due = self.next_measurement_s.unwrap_or(time_s);
        // (A nanosecond's slack: a host polling at exactly 100 Hz in floating
        // point time must not miss every other measurement.)
        if time_s + 1e-9 < due {
            return;
        }
        // A host that stalls for several periods finds one measurement.
        self.next_measurement_s = Some((due + AK_PERIOD_S).max(time_s));
        // The AK8963's axes are the accelerometer's y, x and -z.
        let ak = [field_ut[1], field_ut[0], -field_ut[2]];
        self.overflow = false;
        for (a, v) in ak.iter().enumerate() {
            let adjust = (f64::from(self.asa[a]) - 128.0) / 256.0 + 1.0;
            let lsb = v / (f64::from(AK8963_UT_PER_LSB) * adjust);
            self.overflow |= lsb.abs() > AK_FULL_SCALE;
            self.raw[a] = lsb.round().clamp(-AK_FULL_SCALE, AK_FULL_SCALE) as i16;
        }
        self.ready = true;
    }
}
