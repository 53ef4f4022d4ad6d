//! `reference`: the paper's random smooth reference per DOF (seeded, the
//! same as the offline experiment's) or a CSV trajectory, published on
//! `reference` at 1 kHz; or, while a teleop process holds the
//! `reference/lease`, the operator's.

use anyhow::{Context, Result};
use clap::Parser;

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

mod arbiter;
mod core;
mod generator;
mod ports;

use generator::{Generator, Source, PERIOD};

fn main() -> Result<()> {
    node::init_tracing();
    let args = Args::parse();
    let node = node::open_node(&args.service.domain()?, "reference")?;
    let scenario = setup::Scenario::load(args.scenario.as_deref())?;
    let source = match &args.csv {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading the reference CSV {}", path.display()))?;
            let trajectory = control::reference::CsvTrajectory::parse(&text)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            Source::Csv(trajectory)
        }
        None => Source::Random(scenario.references(args.seed)),
    };
    let epoch_ns = args.epoch.epoch_ns();
    let mut process = node::Process::new(
        core::ReferenceCore::new(Generator::new(source, epoch_ns)),
        ports::Ports::open(&node, epoch_ns)?,
    );
    tracing::info!(seed = args.seed, "reference ready");
    // The operator's samples are forwarded as they come, not at the next
    // period: each would otherwise wait up to a period on its way.
    process.run_woken(&node, PERIOD, |p| &p.operator_ready);
    Ok(())
}
