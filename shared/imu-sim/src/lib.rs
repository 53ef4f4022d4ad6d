//! The simulated angle-detecting system's bus: MPU-9250 + AK8963 register
//! maps (what a real module answers, register by register) behind a
//! TCA9548A multiplexer, implementing `embedded_hal::i2c::I2c`, so the
//! `imu` driver runs unchanged against it. The rig sets each module's true
//! motion and field; the registers encode them with the ranges the driver
//! configured. Fault knobs: NACKs, frozen data, data pegged at full scale,
//! a wrong WHO_AM_I, a module unplugged.

pub mod emulator;
mod registers_model;

pub use registers_model::{Ak8963Model, Mpu9250Model};

use embedded_hal::i2c::{ErrorKind, ErrorType, I2c, NoAcknowledgeSource, Operation};
use imu::registers::{ADDRESS_AD0_LOW, AK8963_ADDRESS, TCA9548A_ADDRESS};
use std::cell::RefCell;
use std::rc::Rc;

/// What the simulated bus fails with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SimError(pub ErrorKind);

impl embedded_hal::i2c::Error for SimError {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}

/// Fault knobs of one module.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Faults {
    /// Share of transactions to this module that are not acknowledged.
    pub nack_probability: f64,
    /// The data registers stop updating.
    pub stuck: bool,
    /// The accelerometer and gyro read full scale on every axis.
    pub saturated: bool,
    /// Unplugged: nothing answers on its channel.
    pub absent: bool,
}

/// One module on a multiplexer channel.
#[derive(Debug, Clone)]
pub struct Module {
    pub channel: u8,
    pub address: u8,
    pub mpu: Mpu9250Model,
    pub ak: Ak8963Model,
    pub faults: Faults,
}

impl Module {
    pub fn new(channel: u8, address: u8) -> Self {
        Self {
            channel,
            address,
            mpu: Mpu9250Model::new(),
            ak: Ak8963Model::new([176, 177, 165]),
            faults: Faults::default(),
        }
    }

    /// The module's true specific force (m/s^2), rate (rad/s), temperature
    /// and field (uT) at `time_s`, all in the accelerometer's axes.
    pub fn set_truth(
        &mut self,
        time_s: f64,
        accel: [f64; 3],
        gyro: [f64; 3],
        temp_c: f64,
        field_ut: [f64; 3],
    ) {
        if self.faults.stuck {
            return;
        }
        if self.faults.saturated {
            // Beyond every range: each word clips at full scale.
            self.mpu.set_pegged(temp_c);
        } else {
            self.mpu.set_sample(time_s, accel, gyro, temp_c);
        }
        self.ak.set_field(time_s, field_ut);
    }
}

/// The bus: a TCA9548A and the modules behind it.
#[derive(Debug, Clone)]
pub struct SimBus {
    pub modules: Vec<Module>,
    selected: u8,
    rng: u64,
    /// Transactions not acknowledged, since start.
    pub nacks: u64,
}

impl SimBus {
    pub fn new(modules: Vec<Module>, seed: u64) -> Self {
        Self {
            modules,
            selected: 0,
            rng: seed | 1,
            nacks: 0,
        }
    }

    /// The angle-detecting system as the rig wires it: one module per
    /// multiplexer channel 0, 1, 2 (tip, base, proximal), each at 0x68.
    pub fn ads_modules(seed: u64) -> Self {
        let modules = (0..emulator::MODULES as u8)
            .map(|c| Module::new(c, ADDRESS_AD0_LOW))
            .collect();
        Self::new(modules, seed)
    }

    /// Every module feels `felt` (one per module, in order) at `time_s`.
    pub fn set_felt(&mut self, time_s: f64, felt: &[emulator::Felt]) {
        for (m, f) in self.modules.iter_mut().zip(felt) {
            m.set_truth(time_s, f.accel_m_per_s2, f.gyro_rad_per_s, 30.0, f.field_ut);
        }
    }

    fn chance(&mut self) -> f64 {
        // xorshift64*: reproducible faults without a dependency.
        self.rng ^= self.rng >> 12;
        self.rng ^= self.rng << 25;
        self.rng ^= self.rng >> 27;
        (self.rng.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The module that answers `address` on the selected channels.
    fn target(&mut self, address: u8) -> Result<(usize, bool), SimError> {
        let nack = SimError(ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address));
        let selected = self.selected;
        let found = self.modules.iter().position(|m| {
            selected & (1 << m.channel) != 0
                && !m.faults.absent
                && (m.address == address || (address == AK8963_ADDRESS && m.mpu.bypass()))
        });
        let Some(i) = found else {
            self.nacks += 1;
            return Err(nack);
        };
        if self.chance() < self.modules[i].faults.nack_probability {
            self.nacks += 1;
            return Err(nack);
        }
        Ok((i, address == AK8963_ADDRESS))
    }
}

impl ErrorType for SimBus {
    type Error = SimError;
}

impl I2c for SimBus {
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [Operation<'_>],
    ) -> Result<(), SimError> {
        if address == TCA9548A_ADDRESS {
            for op in operations {
                if let Operation::Write(bytes) = op {
                    if let Some(&mask) = bytes.last() {
                        self.selected = mask;
                    }
                }
            }
            return Ok(());
        }
        let (i, is_ak) = self.target(address)?;
        let module = &mut self.modules[i];
        let mut pointer = None;
        for op in operations {
            match op {
                Operation::Write(bytes) => {
                    let Some((&register, data)) = bytes.split_first() else {
                        continue;
                    };
                    for (k, &value) in data.iter().enumerate() {
                        let r = register.wrapping_add(k as u8);
                        if is_ak {
                            module.ak.write(r, value);
                        } else {
                            module.mpu.write(r, value);
                        }
                    }
                    pointer = Some(register);
                }
                Operation::Read(out) => {
                    let start = pointer.unwrap_or(0);
                    for (k, byte) in out.iter_mut().enumerate() {
                        let r = start.wrapping_add(k as u8);
                        *byte = if is_ak {
                            module.ak.read(r)
                        } else {
                            module.mpu.read(r)
                        };
                    }
                    pointer = Some(start.wrapping_add(out.len() as u8));
                }
            }
        }
        Ok(())
    }
}

/// One simulated bus shared by several drivers in one thread (each module's
/// driver owns a handle), as the modules share one I2C bus.
#[derive(Debug, Clone)]
pub struct SharedSimBus(pub Rc<RefCell<SimBus>>);

impl SharedSimBus {
    pub fn new(bus: SimBus) -> Self {
        Self(Rc::new(RefCell::new(bus)))
    }
}

impl ErrorType for SharedSimBus {
    type Error = SimError;
}

impl I2c for SharedSimBus {
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [Operation<'_>],
    ) -> Result<(), SimError> {
        self.0.borrow_mut().transaction(address, operations)
    }
}
