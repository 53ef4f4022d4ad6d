//! The three modules: their drivers on a bus, their configuration, and
//! the calibration they are corrected by.

use anyhow::{Context, Result};
use embedded_hal::delay::DelayNs;
use embedded_hal::i2c::I2c;
use imu::registers::ADDRESS_AD0_LOW;
use imu::{Config, GyroRange, Mpu9250, MuxChannel};
use std::time::Duration;

/// The `[ads]` table of the calibration file at `path`, or of the shipped
/// simulated rig's.
pub fn module_calibration(path: Option<&std::path::Path>) -> Result<ads::ModuleCalibration> {
    let (text, name) = match path {
        Some(p) => (
            std::fs::read_to_string(p)
                .with_context(|| format!("reading calibration file {}", p.display()))?,
            p.display().to_string(),
        ),
        None => (
            ads::calibration::SHIPPED_SIM_TOML.to_string(),
            "data/calibration-sim.toml (shipped)".to_string(),
        ),
    };
    let modules = ads::ModuleCalibration::from_calibration_toml(&text)
        .map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
    tracing::info!(file = %name, ?modules, "module calibration loaded");
    Ok(modules)
}

pub struct StdDelay;

impl DelayNs for StdDelay {
    fn delay_ns(&mut self, ns: u32) {
        std::thread::sleep(Duration::from_nanos(u64::from(ns)));
    }
}

/// A hand reconfigures the tube at up to about 1000 deg/s: the widest gyro
/// range keeps it unsaturated.
fn module_config() -> Config {
    Config {
        gyro_range: GyroRange::Dps2000,
        ..Config::default()
    }
}

pub fn drivers<D: I2c>(mut bus: impl FnMut() -> Result<D>) -> Result<[Mpu9250<D>; 3]> {
    let mut make = |channel: u8| -> Result<Mpu9250<D>> {
        Ok(Mpu9250::new(
            bus()?,
            ADDRESS_AD0_LOW,
            MuxChannel::new(channel),
            module_config(),
        ))
    };
    Ok([make(0)?, make(1)?, make(2)?])
}
