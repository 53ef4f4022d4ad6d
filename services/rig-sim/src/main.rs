//! `rig-sim`: the truth plant in real time, behind an emulated motor board
//! on a real pseudo-terminal. The board's serial port appears at `--link`
//! (a symlink to the PTY's slave), so `motor-io` opens it exactly as it
//! would open `/dev/ttyUSB0`. Ground truth goes out on `truth/*`, for
//! evaluation only. The ADS modules' MPU-9250 register maps answer the
//! `sim/i2c` transactions the `ads` service sends.

mod board_link;
mod cycle;
mod i2c_server;
mod ports;

use anyhow::Result;
use clap::Parser;
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "rig-sim", about = "The simulated endoscope rig")]
struct Args {
    #[command(flatten)]
    service: node::ServiceArgs,
    /// Where the emulated board's serial port appears (a symlink).
    #[arg(long)]
    link: PathBuf,
    /// Scenario (endoscope, tool, configuration schedule, ADS); default: the paper's.
    #[arg(long)]
    scenario: Option<PathBuf>,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[command(flatten)]
    epoch: node::EpochArgs,
    /// Lay the rig out as the calibration bench: the endoscope's sheath
    /// cut to this length (m), held at `--bench-phi-l-deg`, with the bench
    /// instruments publishing `bench/reading`.
    #[arg(long, requires = "bench_phi_l_deg", value_parser = bench_length)]
    bench_length_m: Option<f64>,
    /// The bench's fixed configuration, deg.
    #[arg(long, requires = "bench_length_m", value_parser = bench_angle)]
    bench_phi_l_deg: Option<f64>,
    /// Fault knob: corrupt one bit in this many of every 1000 state frames.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u16).range(0..=1000))]
    line_noise_per_mille: u16,
}

fn bench_length(s: &str) -> Result<f64, node::RangeError> {
    node::parse_in_range(s, 0.01, 5.0, "a sheath length in m")
}

fn bench_angle(s: &str) -> Result<f64, node::RangeError> {
    node::parse_in_range(s, 0.0, 1080.0, "a configuration in deg")
}

fn main() -> Result<()> {
    node::init_tracing();
    let args = Args::parse();
    let scenario = setup::Scenario::load(args.scenario.as_deref())?;
    let epoch_ns = args.epoch.epoch_ns();
    let domain = args.service.domain()?;
    let node = node::open_node(&domain, "rig-sim")?;
    let bench = args.bench_length_m.zip(args.bench_phi_l_deg);
    let mut ports = ports::Ports::open(&node, bench.is_some(), epoch_ns)?;
    let rig = cycle::rig(&scenario, bench, epoch_ns, args.seed);
    let noise = board_link::LineNoise::new(args.line_noise_per_mille, args.seed);
    let mut link = board_link::BoardLink::open(&args.link, rig)?.with_line_noise(noise);
    let mut sensors = i2c_server::SimulatedAds::new(args.seed);
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let i2c = sensors.serve(domain.clone(), std::sync::Arc::clone(&stop));
    tracing::info!(link = %args.link.display(), domain = %domain, "rig-sim ready");
    cycle::run(
        &node,
        &scenario,
        epoch_ns,
        &mut ports,
        &mut link,
        &mut sensors,
    );
    tracing::info!(stats = ?link.stats(), "rig-sim stopping");
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    match i2c.join() {
        Ok(Err(e)) => tracing::error!("the simulated I2C bus failed: {e:#}"),
        Err(_) => tracing::error!("the simulated I2C bus thread panicked"),
        Ok(Ok(())) => {}
    }
    link.close();
    Ok(())
}
