//! `rig-sim`: the truth plant in real time, behind an emulated motor board
//! on a real pseudo-terminal. The board's serial port appears at `--link`
//! (a symlink to the PTY's slave), so `motor-io` opens it exactly as it
//! would open `/dev/ttyUSB0`. Ground truth goes out on `truth/*`, for
//! evaluation only. The ADS modules' MPU-9250 register maps answer the
//! `sim/i2c` transactions the `ads` service sends.

mod board_link;
mod i2c_server;

use anyhow::Result;
use clap::Parser;
use std::path::PathBuf;
use std::time::{Duration, Instant};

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
    /// Fault knob: corrupt one bit in this many of every 1000 state frames.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u16).range(0..=1000))]
    line_noise_per_mille: u16,
}

const PERIOD: Duration = Duration::from_millis(1);
/// The longest gap the plant catches up on after a stall (in sub-steps);
/// a longer one is lost time.
const MAX_STEP_S: f64 = 50e-3;

fn main() -> Result<()> {
    node::init_tracing();
    let args = Args::parse();
    let scenario = eval::Scenario::load(args.scenario.as_deref()).map_err(anyhow::Error::msg)?;
    let epoch_ns = args.epoch.epoch_ns();
    let domain = args.service.domain()?;
    let node = node::open_node(&domain, "rig-sim")?;
    let truth =
        msgs::publisher::<msgs::Truth>(&node, msgs::service::TRUTH).map_err(anyhow::Error::msg)?;
    // The rig's clock starts now; the schedule's starts at the epoch.
    let schedule_delay_s = node::scenario_time_s(node::monotonic_ns(), epoch_ns);
    let rig = plant::Rig::new(
        eval::run::endoscope_of(&scenario),
        scenario.schedule().delayed(schedule_delay_s),
        scenario.ads_params(),
        args.seed,
    );
    let noise = board_link::LineNoise::new(args.line_noise_per_mille, args.seed);
    let mut link = board_link::BoardLink::open(&args.link, rig)?.with_line_noise(noise);
    let mut sensors = i2c_server::SimulatedAds::new(args.seed);
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let i2c = sensors.serve(domain.clone(), std::sync::Arc::clone(&stop));
    tracing::info!(link = %args.link.display(), domain = %domain, "rig-sim ready");
    node::systemd::notify_ready();
    let mut watchdog = node::Watchdog::from_env();
    let start = Instant::now();
    let mut ticker = node::Ticker::new(PERIOD);
    let mut seq = 0u64;
    let mut last = Duration::ZERO;
    // `Node::wait` returns an error on SIGTERM or SIGINT.
    while node.wait(Duration::ZERO).is_ok() {
        let now = start.elapsed();
        // The plant advances by the time that really passed, so its clock
        // (and the schedule) keeps pace with the wall after a late cycle.
        let dt_s = (now - last).as_secs_f64().clamp(0.2e-3, MAX_STEP_S);
        last = now;
        let t = link.cycle(now, dt_s);
        sensors.update(now.as_secs_f64(), &t);
        seq += 1;
        let sample = truth_sample(seq, node::monotonic_ns(), &t);
        if let Ok(s) = truth.loan_uninit() {
            let _ = s.write_payload(sample).send();
        }
        watchdog.tick();
        ticker.wait();
    }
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

fn truth_sample(seq: u64, sample_time_ns: u64, t: &plant::Truth) -> msgs::Truth {
    msgs::Truth {
        header: msgs::Header {
            seq,
            sample_time_ns,
        },
        phi_l_rad: t.phi_l_rad,
        chi_in_m: t.chi_in_m,
        chi_out_m: t.chi_out_m,
        t_out_n: t.t_out_n,
        theta_rad: t.theta_rad,
    }
}
