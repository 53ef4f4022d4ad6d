//! `capstan`: the command line of the Capstan endoscope control system.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use control::{Gains, Scheme};
use eval::experiment::{calibration_for, run_experiment, table};
use eval::Scenario;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(
    name = "capstan",
    version,
    about = "Control of a tendon-driven robotic flexible endoscope"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print a scenario as TOML, every field commented with its unit.
    Scenario {
        #[arg(value_parser = ["default", "tuning"], default_value = "default")]
        which: String,
    },
    /// Run the four schemes on one scenario and print the metrics.
    Experiment {
        /// Run offline: the simulated rig in this process, faster than real time.
        #[arg(long)]
        offline: bool,
        #[arg(long)]
        scenario: Option<PathBuf>,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[command(flatten)]
        outputs: Outputs,
    },
    /// The full evaluation: subjects x tools x schemes x trials, with ANOVA.
    Study {
        #[arg(long, default_value_t = 20)]
        subjects: u32,
        #[arg(long, default_value_t = 3)]
        trials: u32,
        #[command(flatten)]
        outputs: Outputs,
    },
    /// Switch the running controller to SCHEME at its next cycle, bumpless.
    Switch {
        scheme: Scheme,
        #[arg(long, default_value = "capstan")]
        domain: String,
    },
    /// Tune every scheme's gains by the same automatic procedure on the
    /// tuning scenario and write the gains file.
    Tune {
        #[arg(long, default_value = "data/gains.toml")]
        out: PathBuf,
        /// Evaluation scenario whose ADS, endoscope and calibration the
        /// tuning scenario takes (default: the paper's).
        #[arg(long)]
        scenario: Option<PathBuf>,
    },
}

/// Where a run writes its results, and which gains it runs with.
#[derive(clap::Args)]
struct Outputs {
    /// Write the results as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write the PNG figures into this folder.
    #[arg(long)]
    plots: Option<PathBuf>,
    /// Gains file (default: the tuned gains shipped with Capstan).
    #[arg(long)]
    gains: Option<PathBuf>,
}

fn load_gains(path: Option<&Path>) -> Result<Gains> {
    match path {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading gains file {}", p.display()))?;
            Gains::from_toml(&text).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))
        }
        None => eval::tune::shipped_gains().map_err(|e| anyhow::anyhow!("shipped gains: {e}")),
    }
}

fn load_scenario(path: Option<&Path>) -> Result<Scenario> {
    match path {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading scenario file {}", p.display()))?;
            Scenario::from_toml(&text).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))
        }
        None => Ok(Scenario::paper()),
    }
}

fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(value)?;
    std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))
}

fn experiment(offline: bool, scenario: Option<&Path>, seed: u64, out: &Outputs) -> Result<()> {
    if !offline {
        bail!("only --offline is available: the live experiment is not implemented yet");
    }
    let scenario = load_scenario(scenario)?;
    let gains = load_gains(out.gains.as_deref())?;
    let cal = calibration_for(&scenario)?;
    let (report, traces) = run_experiment(&scenario, &cal, &gains, seed);
    print!("{}", table(&report));
    if let Some(p) = &out.json {
        write_json(p, &report)?;
    }
    if let Some(dir) = &out.plots {
        let pairs: Vec<_> = Scheme::ALL.iter().copied().zip(traces.iter()).collect();
        for p in eval::plots::experiment_figures(dir, &pairs)? {
            eprintln!("wrote {}", p.display());
        }
    }
    Ok(())
}

fn study(subjects: u32, trials: u32, out: &Outputs) -> Result<()> {
    if subjects < 4 || trials < 1 {
        bail!("--subjects must be at least 4 (two per endoscope type) and --trials at least 1");
    }
    let gains = load_gains(out.gains.as_deref())?;
    let runs = u64::from(subjects) * 3 * 4 * u64::from(trials);
    let bar = ProgressBar::new(runs).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {elapsed} elapsed, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let start = std::time::Instant::now();
    let report =
        eval::study::run_study(eval::study::StudyPlan { subjects, trials }, &gains, &|| {
            bar.inc(1)
        })?;
    bar.finish_and_clear();
    print!("{}", eval::study::table(&report));
    println!(
        "{runs} runs of {} s in {:.1} s",
        Scenario::paper().duration_s,
        start.elapsed().as_secs_f64()
    );
    if let Some(p) = &out.json {
        write_json(p, &report)?;
    }
    if let Some(dir) = &out.plots {
        eprintln!("wrote {}", eval::study::box_plots(dir, &report)?.display());
    }
    Ok(())
}

fn tune(out: &Path, evaluation: Option<&Path>) -> Result<()> {
    let scenario = Scenario::tuning_for(&load_scenario(evaluation)?);
    let cal = calibration_for(&scenario)?;
    eprintln!("tuning every scheme on the tuning scenario (this takes minutes)...");
    let (gains, tuned) = eval::tune::tune_all(&scenario, &cal);
    for t in &tuned {
        eprintln!(
            "{:<12} tuning cost {:.4} mm^2 after {} runs",
            t.scheme.name(),
            t.cost,
            t.evals
        );
    }
    let header = "# Tuned by `capstan tune`: Nelder-Mead on the tuning scenario, the same\n# procedure for every scheme. Do not edit by hand.\n\n";
    std::fs::write(out, format!("{header}{}", gains.to_toml()))
        .with_context(|| format!("writing {}", out.display()))?;
    eprintln!("wrote {}", out.display());
    Ok(())
}

fn switch(scheme: Scheme, domain: &str) -> Result<()> {
    let domain = node::Domain::new(domain)?;
    let node = node::open_node(&domain, "capstan-cli")?;
    let client = node
        .service_builder(&msgs::service::CONTROLLER_SWITCH.try_into()?)
        .request_response::<msgs::SwitchRequest, msgs::SwitchReply>()
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("controller/switch: {e:?}"))?
        .client_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("controller/switch client: {e:?}"))?;
    let code = Scheme::ALL.iter().position(|&s| s == scheme).unwrap_or(0) as u8;
    let pending = client
        .send_copy(msgs::SwitchRequest { scheme: code })
        .map_err(|e| anyhow::anyhow!("sending the switch request: {e:?}"))?;
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(2);
    while std::time::Instant::now() < deadline {
        if let Ok(Some(reply)) = pending.receive() {
            return match (reply.accepted, reply.reason) {
                (1, _) => {
                    println!("switched to {scheme}");
                    Ok(())
                }
                (_, msgs::SwitchReply::NEEDS_SENSING) => {
                    bail!("{scheme} needs ads/shape, which this system does not publish yet")
                }
                (_, r) => bail!("the controller refused {scheme} (reason {r})"),
            };
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    bail!("no controller answered in domain {domain} within 2 s")
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Scenario { which } => {
            let s = if which == "tuning" {
                Scenario::tuning()
            } else {
                Scenario::paper()
            };
            print!("{}", s.to_commented_toml());
            Ok(())
        }
        Command::Experiment {
            offline,
            scenario,
            seed,
            outputs,
        } => experiment(offline, scenario.as_deref(), seed, &outputs),
        Command::Study {
            subjects,
            trials,
            outputs,
        } => study(subjects, trials, &outputs),
        Command::Tune { out, scenario } => tune(&out, scenario.as_deref()),
        Command::Switch { scheme, domain } => switch(scheme, &domain),
    }
}
