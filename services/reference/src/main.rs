//! `reference`: the paper's random smooth reference per DOF (seeded, the
//! same as the offline experiment's) or a CSV trajectory, published on
//! `reference` at 1 kHz.

use anyhow::{Context, Result};
use clap::Parser;
use std::time::Duration;

#[derive(Parser)]
#[command(name = "reference", about = "The reference generator")]
struct Args {
    #[command(flatten)]
    service: node::ServiceArgs,
    /// Seed of the reference (the experiment's seed).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Scenario whose reference shape to follow; default: the paper's.
    #[arg(long)]
    scenario: Option<std::path::PathBuf>,
    /// Follow this CSV trajectory (`time_s,chi_ref_dof1_mm,chi_ref_dof2_mm`)
    /// instead of the random smooth reference.
    #[arg(long, conflicts_with = "seed")]
    csv: Option<std::path::PathBuf>,
    #[command(flatten)]
    epoch: node::EpochArgs,
}

/// Where the reference comes from.
enum Source {
    Random([control::reference::RandomSmoothReference; 2]),
    Csv(control::reference::CsvTrajectory),
}

impl Source {
    fn at(&self, t_s: f64) -> [(f64, f64); 2] {
        match self {
            Self::Random(refs) => refs.each_ref().map(|r| r.at(t_s)),
            Self::Csv(trajectory) => trajectory.at(t_s),
        }
    }
}

const PERIOD: Duration = Duration::from_millis(1);

fn main() -> Result<()> {
    node::init_tracing();
    let args = Args::parse();
    let domain = args.service.domain()?;
    let node = node::open_node(&domain, "reference")?;
    let publisher = msgs::publisher::<msgs::Reference>(&node, msgs::service::REFERENCE)
        .map_err(anyhow::Error::msg)?;
    let scenario = eval::Scenario::load(args.scenario.as_deref()).map_err(anyhow::Error::msg)?;
    let epoch_ns = args.epoch.epoch_ns();
    let source = match &args.csv {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading the reference CSV {}", path.display()))?;
            let trajectory = control::reference::CsvTrajectory::parse(&text)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            Source::Csv(trajectory)
        }
        None => Source::Random(eval::run::references(&scenario, args.seed)),
    };
    node::systemd::notify_ready();
    let mut watchdog = node::Watchdog::from_env();
    let mut ticker = node::Ticker::new(PERIOD);
    let mut seq = 0u64;
    tracing::info!(seed = args.seed, "reference ready");
    while node.wait(Duration::ZERO).is_ok() {
        let now_ns = node::monotonic_ns();
        let t = node::scenario_time_s(epoch_ns, now_ns).max(0.0);
        let r = source.at(t);
        seq += 1;
        let sample = msgs::Reference {
            header: msgs::Header {
                seq,
                sample_time_ns: now_ns,
            },
            chi_ref_m: r.map(|x| x.0),
            chi_ref_rate_m_per_s: r.map(|x| x.1),
        };
        if let Ok(s) = publisher.loan_uninit() {
            let _ = s.write_payload(sample).send();
        }
        watchdog.tick();
        ticker.wait();
    }
    Ok(())
}
