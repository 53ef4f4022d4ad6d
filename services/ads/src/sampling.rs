//! The sampling loop: the modules read and fused at the configured rate,
//! `ads/shape` and `ads/imu` published, what they learnt saved.

use crate::modules::StdDelay;
use crate::state_file::StateFile;
use ads::pipeline::Pipeline;
use anyhow::Result;
use embedded_hal::i2c::I2c;
use std::path::PathBuf;
use std::time::Duration;

/// What the loop needs of the command line.
pub struct Settings {
    pub rate_hz: f64,
    pub state: Option<PathBuf>,
}

pub fn run<D: I2c>(
    node: &iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
    mut pipeline: Pipeline<D>,
    args: &Settings,
) -> Result<()> {
    let rate_hz = args.rate_hz;
    let mut state = args
        .state
        .as_deref()
        .map(|path| StateFile::resume(path, &mut pipeline));
    let shapes = msgs::publisher::<msgs::AdsShape>(node, msgs::service::ADS_SHAPE)?;
    let raw = msgs::publisher::<msgs::AdsImu>(node, msgs::service::ADS_IMU)?;
    let mut ticker = node::Ticker::new(Duration::from_secs_f64(1.0 / rate_hz));
    tracing::info!(rate_hz, "ads ready");
    let (mut seq, mut last_failed) = (0u64, 0u8);
    let mut last_ns = None;
    let age_ns = (pipeline.motion_age_s() * 1e9) as u64;
    let save_every = (rate_hz.round() as u64).max(1);
    node::shell::run_loop::<std::convert::Infallible>(node, || {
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
        ticker.wait();
        Ok(node::shell::Pass::Cycled(2))
    })?;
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
