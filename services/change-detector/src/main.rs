//! `change-detector`: watches `Phi_L` on `ads/shape` for configuration
//! changes (the `detect` core's CUSUM). Every healthy sample yields a
//! `config/state`; an onset and a settling also notify `config/change`, so
//! a consumer can react the moment a change is seen.

use anyhow::Result;
use clap::Parser;
use detect::{ChangeDetector, DetectorParams};
use std::time::Duration;

mod detection;
mod ports;

#[derive(Parser)]
#[command(name = "change-detector", about = "Configuration-change detection")]
struct Args {
    #[command(flatten)]
    service: node::ServiceArgs,
    /// Noise of one `Phi_L` sample, deg: the CUSUM's scale (default:
    /// `DetectorParams::for_fused_ads`, which says why).
    #[arg(long, default_value_t = DetectorParams::for_fused_ads().noise_rad.to_degrees())]
    noise_deg: f64,
    /// Alarm threshold, in noise deviations.
    #[arg(long, default_value_t = DetectorParams::default().threshold_sigma)]
    threshold_sigma: f64,
}

/// `ads/shape` comes at 100-200 Hz: polling at 1 kHz adds under 1 ms.
const POLL: Duration = Duration::from_millis(1);
/// Samples a cycle holds before the first reallocation: the subscriber
/// buffers far fewer.
const MAX_SAMPLES_PER_CYCLE: usize = 256;

fn params(args: &Args) -> Result<DetectorParams> {
    if !(args.noise_deg.is_finite() && args.noise_deg > 0.0 && args.noise_deg <= 30.0) {
        anyhow::bail!(
            "--noise-deg {}: expected above 0 and at most 30",
            args.noise_deg
        );
    }
    if !(args.threshold_sigma.is_finite() && (1.0..=100.0).contains(&args.threshold_sigma)) {
        anyhow::bail!(
            "--threshold-sigma {}: expected 1 to 100",
            args.threshold_sigma
        );
    }
    Ok(DetectorParams {
        noise_rad: args.noise_deg.to_radians(),
        threshold_sigma: args.threshold_sigma,
        ..DetectorParams::for_fused_ads()
    })
}

fn main() -> Result<()> {
    node::init_tracing();
    let args = Args::parse();
    let detector = ChangeDetector::new(params(&args)?);
    let node = node::open_node(&args.service.domain()?, "change-detector")?;
    let mut process = node::Process {
        core: detection::Detection::new(detector),
        ports: ports::Ports::open(&node)?,
        inputs: Vec::with_capacity(MAX_SAMPLES_PER_CYCLE),
        outputs: Vec::with_capacity(MAX_SAMPLES_PER_CYCLE),
    };
    tracing::info!(noise_deg = args.noise_deg, "change-detector ready");
    process.run(&node, node::Pace::Every(POLL));
    tracing::info!(samples = process.core.samples(), "change-detector stopping");
    Ok(())
}
