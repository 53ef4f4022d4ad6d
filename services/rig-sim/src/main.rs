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
use plant::RigScenario;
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

const PERIOD: Duration = Duration::from_millis(1);
/// The longest gap the plant catches up on after a stall (in sub-steps);
/// a longer one is lost time.
const MAX_STEP: Duration = Duration::from_millis(50);
/// The shortest plant step: the cycle after a late one comes at once.
const MIN_STEP: Duration = Duration::from_micros(200);

fn main() -> Result<()> {
    node::init_tracing();
    let args = Args::parse();
    let scenario = setup::Scenario::load(args.scenario.as_deref())?;
    let epoch_ns = args.epoch.epoch_ns();
    let domain = args.service.domain()?;
    let node = node::open_node(&domain, "rig-sim")?;
    let bench = args.bench_length_m.zip(args.bench_phi_l_deg);
    let mut ports = Ports::open(&node, bench.is_some(), epoch_ns)?;
    let rig = rig(&scenario, bench, epoch_ns, args.seed);
    let noise = board_link::LineNoise::new(args.line_noise_per_mille, args.seed);
    let mut link = board_link::BoardLink::open(&args.link, rig)?.with_line_noise(noise);
    let mut sensors = i2c_server::SimulatedAds::new(args.seed);
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let i2c = sensors.serve(domain.clone(), std::sync::Arc::clone(&stop));
    tracing::info!(link = %args.link.display(), domain = %domain, "rig-sim ready");
    node::systemd::notify_ready();
    run(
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

/// What rig-sim talks to besides the board link and the I2C bus.
struct Ports {
    truth: Publisher<msgs::Truth>,
    /// The bench instruments, when laid out as the calibration bench.
    bench: Option<Publisher<msgs::BenchReading>>,
    /// The runs the endoscope follows; a bench stays where it is laid out.
    runs: Option<msgs::run::RunFollower>,
    faults: FaultServer,
}

impl Ports {
    fn open(node: &Node, bench: bool, epoch_ns: u64) -> Result<Self> {
        Ok(Self {
            truth: msgs::publisher(node, msgs::service::TRUTH)?,
            bench: match bench {
                true => Some(msgs::publisher(node, msgs::service::BENCH_READING)?),
                false => None,
            },
            runs: match bench {
                false => Some(msgs::run::RunFollower::open(node, epoch_ns)?),
                true => None,
            },
            faults: msgs::server(node, msgs::service::SIM_FAULT)?,
        })
    }

    /// This cycle's truth, and the bench's reading when there is a bench.
    fn publish(&self, sample: msgs::Truth, link: &mut board_link::BoardLink) {
        if let Ok(s) = self.truth.loan_uninit() {
            let _ = s.write_payload(sample).send();
        }
        if let Some(out) = &self.bench {
            let b = link.bench_reading();
            let _ = out.send_copy(msgs::BenchReading {
                header: sample.header,
                chi_out_m: b.chi_out_m,
                t_out_n: b.t_out_n,
            });
        }
    }
}

/// The board's cycles, until SIGTERM or SIGINT.
fn run(
    node: &Node,
    scenario: &setup::Scenario,
    epoch_ns: u64,
    ports: &mut Ports,
    link: &mut board_link::BoardLink,
    sensors: &mut i2c_server::SimulatedAds,
) {
    let mut watchdog = node::Watchdog::from_env();
    let start = Instant::now();
    let mut ticker = node::Ticker::new(PERIOD);
    let mut seq = 0u64;
    let mut plant_clock = Duration::ZERO;
    while node::keep_running(node, Duration::ZERO) {
        let now = start.elapsed();
        let dt_s = advance(&mut plant_clock, now).as_secs_f64();
        if let Some(epoch_ns) = ports.runs.as_mut().and_then(|r| r.poll()) {
            let in_s = -node::scenario_time_s(epoch_ns, node::monotonic_ns());
            link.rerun(&scenario.schedule(), in_s);
            tracing::info!(in_s, "the next run: the tube returns to its start");
        }
        inject_faults(&ports.faults, link, sensors, now);
        let t = link.cycle(now, dt_s);
        sensors.update(now.as_secs_f64(), &t);
        seq += 1;
        let run_epoch_ns = ports.runs.as_ref().map_or(epoch_ns, |r| r.epoch_ns());
        ports.publish(
            truth_sample(seq, node::monotonic_ns(), run_epoch_ns, &t),
            link,
        );
        watchdog.tick();
        ticker.wait();
    }
}

/// The plant's step to `now`: the time that really passed since
/// `plant_clock`, which it advances, so the plant (and the schedule) keeps
/// pace with the wall after a late cycle. A step [`MIN_STEP`] lengthened
/// is repaid by the next: rounded up on its own, each cycle right after a
/// late one ran the plant ahead, 90 ms in the first 10 s of a run on a
/// loaded host, and the configuration change began before its time.
fn advance(plant_clock: &mut Duration, now: Duration) -> Duration {
    let behind = now.saturating_sub(*plant_clock);
    let step = behind.clamp(MIN_STEP, MAX_STEP);
    *plant_clock = if behind > MAX_STEP {
        now
    } else {
        *plant_clock + step
    };
    step
}

type Node = iceoryx2::node::Node<iceoryx2::service::ipc::Service>;
type Publisher<T> = iceoryx2::port::publisher::Publisher<iceoryx2::service::ipc::Service, T, ()>;
type FaultServer = iceoryx2::port::server::Server<
    iceoryx2::service::ipc::Service,
    msgs::fault::FaultRequest,
    (),
    msgs::fault::FaultReply,
    (),
>;

/// Applies every waiting `sim/fault` request and answers it.
fn inject_faults(
    server: &FaultServer,
    link: &mut board_link::BoardLink,
    sensors: &i2c_server::SimulatedAds,
    now: Duration,
) {
    use msgs::fault::SimFault;
    while let Ok(Some(request)) = server.receive() {
        let modules = imu_sim::emulator::MODULES as u8;
        let accepted = match SimFault::from_request(&request, modules) {
            Ok(SimFault::Imu { module, fault }) => {
                sensors.set_fault(module, fault);
                tracing::warn!(module, ?fault, "fault injected into an ADS module");
                true
            }
            Ok(SimFault::SerialUnplugged { for_ms }) => {
                link.unplug(now, Duration::from_millis(u64::from(for_ms)));
                true
            }
            Err(e) => {
                tracing::error!("sim/fault request refused: {e}");
                false
            }
        };
        let _ = request.send_copy(msgs::fault::FaultReply {
            accepted: u8::from(accepted),
        });
    }
}

/// The scenario's endoscope on its schedule (which starts at the epoch;
/// the rig's clock starts now), or laid out as the calibration bench.
fn rig(
    scenario: &setup::Scenario,
    bench: Option<(f64, f64)>,
    epoch_ns: u64,
    seed: u64,
) -> plant::Rig {
    let endoscope = scenario.endoscope();
    let (endoscope, schedule) = match bench {
        Some((length_m, phi_l_deg)) => (
            endoscope.with_length(length_m),
            plant::ConfigSchedule::constant(phi_l_deg),
        ),
        None => {
            let delay_s = node::scenario_time_s(node::monotonic_ns(), epoch_ns);
            (endoscope, scenario.schedule().delayed(delay_s))
        }
    };
    plant::Rig::new(endoscope, schedule, scenario.ads_params(), seed)
}

fn truth_sample(seq: u64, sample_time_ns: u64, run_epoch_ns: u64, t: &plant::Truth) -> msgs::Truth {
    msgs::Truth {
        header: msgs::Header {
            seq,
            sample_time_ns,
        },
        run_epoch_ns,
        phi_l_rad: t.phi_l_rad,
        chi_in_m: t.chi_in_m,
        chi_out_m: t.chi_out_m,
        t_out_n: t.t_out_n,
        theta_rad: t.theta_rad,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plant_keeps_the_walls_time_through_late_cycles() {
        let mut plant_clock = Duration::ZERO;
        let mut now = Duration::ZERO;
        // 10 s of 1 ms cycles where every third wakes 2 ms late and the one
        // after it comes 50 us later, as the ticker has it on a loaded host.
        for k in 0..10_000u32 {
            now += match k % 3 {
                0 => Duration::from_millis(3),
                1 => Duration::from_micros(50),
                _ => Duration::from_millis(1),
            };
            let step = advance(&mut plant_clock, now);
            assert!(step >= MIN_STEP, "{step:?}");
            assert!(
                plant_clock >= now && plant_clock - now <= MIN_STEP,
                "cycle {k}: the plant at {plant_clock:?}, the wall at {now:?}"
            );
        }
    }

    #[test]
    fn a_gap_longer_than_the_plant_catches_up_on_is_lost_time() {
        let mut plant_clock = Duration::from_secs(1);
        let now = plant_clock + Duration::from_millis(120);
        assert_eq!(advance(&mut plant_clock, now), MAX_STEP);
        assert_eq!(plant_clock, now, "the plant goes on from the wall");
        let next = now + Duration::from_millis(1);
        assert_eq!(advance(&mut plant_clock, next), Duration::from_millis(1));
    }
}
