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
/// How long the reference takes back to its start between two runs: about
/// the trajectory's own slowest segment, well within its rates.
const RETURN_S: f64 = 1.5;

/// The way back to the trajectory's start before a run that follows
/// another: from where the last run left the reference, at rest at both ends.
#[derive(Debug, Clone, Copy)]
struct Return {
    from_m: [f64; 2],
    start_ns: u64,
    duration_s: f64,
}

/// The reference at `now_ns` of the run that starts at `epoch_ns`.
fn reference_at(
    source: &Source,
    back: Option<Return>,
    epoch_ns: u64,
    now_ns: u64,
) -> [(f64, f64); 2] {
    let t = node::scenario_time_s(epoch_ns, now_ns);
    match back {
        Some(b) if t < 0.0 => {
            let elapsed_s = node::scenario_time_s(b.start_ns, now_ns);
            let start = source.at(0.0);
            [0, 1].map(|d| {
                control::reference::raised_cosine(b.from_m[d], start[d].0, elapsed_s, b.duration_s)
            })
        }
        _ => source.at(t.max(0.0)),
    }
}

fn main() -> Result<()> {
    node::init_tracing();
    let args = Args::parse();
    let domain = args.service.domain()?;
    let node = node::open_node(&domain, "reference")?;
    let publisher = msgs::publisher::<msgs::Reference>(&node, msgs::service::REFERENCE)?;
    let scenario = setup::Scenario::load(args.scenario.as_deref())?;
    let mut runs = msgs::run::RunFollower::open(&node, args.epoch.epoch_ns())?;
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
    node::systemd::notify_ready();
    let mut watchdog = node::Watchdog::from_env();
    let mut ticker = node::Ticker::new(PERIOD);
    let mut seq = 0u64;
    let mut back = None;
    let mut last_m = [0.0; 2];
    tracing::info!(seed = args.seed, "reference ready");
    while node::keep_running(&node, Duration::ZERO) {
        let now_ns = node::monotonic_ns();
        if let Some(epoch_ns) = runs.poll() {
            let until_s = -node::scenario_time_s(epoch_ns, now_ns);
            back = Some(Return {
                from_m: last_m,
                start_ns: now_ns,
                duration_s: RETURN_S.min(until_s.max(0.0)),
            });
            tracing::info!(until_s, "the next run: the reference returns to its start");
        }
        let r = reference_at(&source, back, runs.epoch_ns(), now_ns);
        last_m = r.map(|x| x.0);
        seq += 1;
        let sample = msgs::Reference {
            header: msgs::Header {
                seq,
                sample_time_ns: now_ns,
            },
            chi_ref_m: last_m,
            chi_ref_rate_m_per_s: r.map(|x| x.1),
            run_epoch_ns: runs.epoch_ns(),
        };
        if let Ok(s) = publisher.loan_uninit() {
            let _ = s.write_payload(sample).send();
        }
        watchdog.tick();
        ticker.wait();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn between_runs_the_reference_returns_smoothly_then_holds_the_start() {
        let scenario = setup::Scenario::paper();
        let source = Source::Random(scenario.references(1));
        let s = 1_000_000_000u64;
        let epoch_ns = 10 * s;
        let back = Some(Return {
            from_m: [5e-3, 2e-3],
            start_ns: 7 * s,
            duration_s: 1.5,
        });
        let at = |t_ns: u64| reference_at(&source, back, epoch_ns, t_ns);
        let start = source.at(0.0);
        assert_eq!(at(7 * s)[0], (5e-3, 0.0), "from where the last run left it");
        let mid = at(7 * s + 750_000_000);
        assert!(
            (mid[1].0 - (2e-3 + start[1].0) / 2.0).abs() < 1e-12,
            "half way"
        );
        assert!(mid[0].1 < 0.0, "moving back");
        assert_eq!(at(9 * s), start, "held at the start");
        assert_eq!(at(epoch_ns + s), source.at(1.0), "then the run itself");
        assert_eq!(reference_at(&source, None, epoch_ns, 5 * s), start);
    }
}
