//! `ads`: the angle-detecting system. Reads the MPU-9250 modules over I2C
//! (a Linux bus `--i2c /dev/i2c-N`, or the simulated rig's bus over
//! iceoryx2 by default), fuses each module, and publishes `ads/shape` (the
//! bending angles and `Phi_L`) at the configured rate. A failed module is
//! flagged in the sample and logged; it is reset and rejoins when it
//! answers again.

mod modules;
mod ports;
mod sampling;
mod state_file;

use ads::pipeline::{Pipeline, PipelineConfig};
use anyhow::{Context, Result};
use clap::Parser;
use modules::drivers;
use state_file::StateFile;
use std::path::PathBuf;
use std::time::Duration;

#[derive(Parser)]
#[command(name = "ads", about = "The angle-detecting system")]
struct Args {
    #[command(flatten)]
    service: node::ServiceArgs,
    /// A Linux I2C bus (e.g. /dev/i2c-1) with the modules behind a
    /// TCA9548A; without it, the simulated rig's bus.
    #[arg(long)]
    i2c: Option<PathBuf>,
    /// Samples per second. The gyro is integrated at this rate: 200 Hz
    /// follows the tip's servo-driven motion (at 100 Hz the bending angles'
    /// RMS error grows from 0.2 to 3-6 deg on the simulated rig).
    #[arg(long, default_value_t = 200.0)]
    rate_hz: f64,
    /// `Phi_L` at start, deg (from calibration): fixes the whole turns.
    #[arg(long, default_value_t = 160.0, value_parser = initial_phi)]
    initial_phi_l_deg: f64,
    /// Calibration file whose `[ads]` table holds the modules' hard-iron
    /// offsets and the `Phi_L` offset (`capstan calibrate` writes it);
    /// default: the simulated rig's, shipped in `data/calibration-sim.toml`.
    #[arg(long)]
    calibration: Option<PathBuf>,
    /// Where the modules' learnt gyro biases are kept (written every
    /// second, resumed at start, e.g. after a crash); without it, each
    /// start learns them from zero.
    #[arg(long)]
    state: Option<PathBuf>,
}

fn initial_phi(s: &str) -> Result<f64, node::RangeError> {
    node::parse_in_range(s, -1080.0, 1080.0, "a configuration in deg")
}

fn main() -> Result<()> {
    node::init_tracing();
    let args = Args::parse();
    if !(10.0..=500.0).contains(&args.rate_hz) {
        anyhow::bail!("--rate-hz {}: expected 10 to 500", args.rate_hz);
    }
    let domain = args.service.domain()?;
    let node = node::open_node(&domain, "ads")?;
    let config = PipelineConfig {
        rate_hz: args.rate_hz,
        initial_phi_l_rad: args.initial_phi_l_deg.to_radians(),
        modules: modules::module_calibration(args.calibration.as_deref())?,
        ..PipelineConfig::default()
    };
    match &args.i2c {
        Some(path) => {
            let drivers = drivers(|| {
                linux_embedded_hal::I2cdev::new(path)
                    .with_context(|| format!("opening the I2C bus {}", path.display()))
            })?;
            run(&node, Pipeline::new(drivers, config), &args)
        }
        None => {
            let drivers = drivers(|| Ok(ipc_i2c::IpcI2c::open(&node, Duration::from_millis(20))?))?;
            run(&node, Pipeline::new(drivers, config), &args)
        }
    }
}

/// The sampling core on `pipeline`'s modules, at the configured rate.
fn run<D: embedded_hal::i2c::I2c>(
    node: &node::IpcNode,
    mut pipeline: Pipeline<D>,
    args: &Args,
) -> Result<()> {
    let state = args
        .state
        .as_deref()
        .map(|p| StateFile::resume(p, &mut pipeline));
    let core = sampling::Sampling::new(pipeline, args.rate_hz);
    let mut process = node::Process::new(core, ports::Ports::open(node, state)?);
    tracing::info!(rate_hz = args.rate_hz, "ads ready");
    process.run(
        node,
        node::Pace::Every(Duration::from_secs_f64(1.0 / args.rate_hz)),
    );
    tracing::info!(samples = process.core.samples(), "ads stopping");
    Ok(())
}
