//! `rig-sim`: the truth plant in real time, behind an emulated motor board
//! on a real pseudo-terminal. The board's serial port appears at `--link`
//! (a symlink to the PTY's slave), so `motor-io` opens it exactly as it
//! would open `/dev/ttyUSB0`. Ground truth goes out on `truth/*`, for
//! evaluation only. The ADS modules' MPU-9250 register maps answer the
//! `sim/i2c` transactions the `ads` service sends.

mod board_link;
mod i2c_server;
mod ports;
mod rig;

use anyhow::Result;
use clap::Parser;
use plant::RigScenario;
use std::path::PathBuf;
use std::time::Duration;

/// The board's period.
const PERIOD: Duration = Duration::from_millis(1);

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
    let rig = rig::rig(&scenario, bench, epoch_ns, args.seed);
    let start_ns = node::monotonic_ns();
    let core = rig::RigCore::new(rig, scenario.schedule(), bench.is_some(), start_ns);
    let noise = board_link::LineNoise::new(args.line_noise_per_mille, args.seed);
    let link = board_link::BoardLink::open(&args.link)?.with_line_noise(noise);
    let sensors = i2c_server::SimulatedAds::new(args.seed);
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let i2c = sensors.serve(domain.clone(), std::sync::Arc::clone(&stop));
    let ports = ports::Ports::open(&node, bench.is_some(), epoch_ns, link, sensors, start_ns)?;
    let mut process = node::Process::new(core, ports);
    tracing::info!(link = %args.link.display(), domain = %domain, "rig-sim ready");
    process.run(&node, node::Pace::Every(PERIOD));
    let link = process.ports.link;
    let refused = process.core.tension_mode_refused;
    tracing::info!(stats = ?link.stats(), tension_mode_refused = refused, "rig-sim stopping");
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    match i2c.join() {
        Ok(Err(e)) => tracing::error!("the simulated I2C bus failed: {e:#}"),
        Err(_) => tracing::error!("the simulated I2C bus thread panicked"),
        Ok(Ok(())) => {}
    }
    link.close();
    Ok(())
}
