//! `ads`: the angle-detecting system. Reads the MPU-9250 modules over I2C
//! (a Linux bus `--i2c /dev/i2c-N`, or the simulated rig's bus over
//! iceoryx2 by default), fuses each module, and publishes `ads/shape` (the
//! bending angles and `Phi_L`) at the configured rate. A failed module is
//! flagged in the sample and logged; it is reset and rejoins when it
//! answers again.

mod state_file;

use ads::pipeline::{Pipeline, PipelineConfig};
use anyhow::{Context, Result};
use clap::Parser;
use embedded_hal::delay::DelayNs;
use embedded_hal::i2c::I2c;
use imu::registers::ADDRESS_AD0_LOW;
use imu::{Config, GyroRange, Mpu9250, MuxChannel};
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

fn module_calibration(path: Option<&std::path::Path>) -> Result<ads::ModuleCalibration> {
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

fn initial_phi(s: &str) -> Result<f64, node::RangeError> {
    node::parse_in_range(s, -1080.0, 1080.0, "a configuration in deg")
}

struct StdDelay;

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

fn drivers<D: I2c>(mut bus: impl FnMut() -> Result<D>) -> Result<[Mpu9250<D>; 3]> {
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
        modules: module_calibration(args.calibration.as_deref())?,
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

fn run<D: I2c>(
    node: &iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
    mut pipeline: Pipeline<D>,
    args: &Args,
) -> Result<()> {
    let rate_hz = args.rate_hz;
    let mut state = args
        .state
        .as_deref()
        .map(|path| StateFile::resume(path, &mut pipeline));
    let shapes = msgs::publisher::<msgs::AdsShape>(node, msgs::service::ADS_SHAPE)?;
    let raw = msgs::publisher::<msgs::AdsImu>(node, msgs::service::ADS_IMU)?;
    let mut ticker = node::Ticker::new(Duration::from_secs_f64(1.0 / rate_hz));
    let mut watchdog = node::Watchdog::from_env();
    node::systemd::notify_ready();
    tracing::info!(rate_hz, "ads ready");
    let (mut seq, mut last_failed) = (0u64, 0u8);
    let mut last_ns = None;
    let age_ns = (pipeline.motion_age_s() * 1e9) as u64;
    let save_every = (rate_hz.round() as u64).max(1);
    while node::keep_running(node, Duration::ZERO) {
        let read_ns = node::monotonic_ns();
        // The gyro is integrated over the time that really passed: a late
        // cycle must not shrink the motion it saw.
        let elapsed_s = last_ns.map_or(1.0 / rate_hz, |l: u64| {
            read_ns.saturating_sub(l) as f64 * 1e-9
        });
        last_ns = Some(read_ns);
        let s = pipeline.sample(&mut StdDelay, elapsed_s);
        // Stamped with when the modules moved so, not when they were read.
        let sample_time_ns = read_ns.saturating_sub(age_ns);
        if s.failed_modules != last_failed {
            log_health(&s);
            last_failed = s.failed_modules;
        }
        seq += 1;
        let header = msgs::Header {
            seq,
            sample_time_ns,
        };
        let _ = raw.send_copy(imu_message(header, &s));
        let _ = shapes.send_copy(msgs::AdsShape {
            header,
            theta_rad: s.theta_rad,
            phi_l_rad: s.phi_l_rad,
            failed_modules: s.failed_modules,
        });
        if let Some(file) = state.as_mut().filter(|_| seq % save_every == 0) {
            file.save(read_ns, pipeline.learnt_biases());
        }
        watchdog.tick();
        ticker.wait();
    }
    tracing::info!(samples = seq, "ads stopping");
    Ok(())
}

/// Which modules failed, and why (a module still warming up has no fault).
fn log_health(s: &ads::pipeline::ShapeSample) {
    const NAMES: [&str; 3] = ["tip", "base", "proximal"];
    let why = |i: usize| s.faults[i].unwrap_or("warming up");
    let failed: Vec<String> = (0..3)
        .filter(|i| s.failed_modules & (1 << i) != 0)
        .map(|i| format!("{} ({})", NAMES[i], why(i)))
        .collect();
    if failed.is_empty() {
        tracing::info!("every ADS module is healthy");
    } else {
        tracing::warn!(
            failed_modules = format!("{:03b}", s.failed_modules),
            "ADS modules failed: {}",
            failed.join(", ")
        );
    }
}

/// The raw readings, for logs: a failed module's slot stays zero.
fn imu_message(header: msgs::Header, s: &ads::pipeline::ShapeSample) -> msgs::AdsImu {
    let mut m = msgs::AdsImu {
        header,
        ..Default::default()
    };
    for (slot, reading) in m.modules.iter_mut().zip(&s.readings) {
        let Some(r) = reading else { continue };
        let f = |v: &nalgebra::Vector3<f64>| [v.x as f32, v.y as f32, v.z as f32];
        *slot = msgs::ImuSample {
            accel_m_per_s2: f(&r.accel_m_per_s2),
            gyro_rad_per_s: f(&r.gyro_rad_per_s),
            mag_ut: r.field_ut.as_ref().map_or([0.0; 3], f),
            temp_c: r.temperature_c as f32,
            valid: msgs::ImuSample::INERTIAL
                | if r.field_ut.is_some() {
                    msgs::ImuSample::FIELD
                } else {
                    0
                },
        };
    }
    m
}
