//! The offline commands: the experiment and the study on the simulated rig
//! in this process (faster than real time), and the tuner.

use crate::output::{check_writable, write_json, write_text};
use crate::Outputs;
use anyhow::{bail, Context, Result};
use control::{Gains, Scheme};
use eval::experiment::{calibration_for, run_experiment, table};
use eval::Scenario;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;

pub fn load_gains(path: Option<&Path>) -> Result<Gains> {
    match path {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading gains file {}", p.display()))?;
            Gains::from_toml(&text).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))
        }
        None => eval::tune::shipped_gains().map_err(|e| anyhow::anyhow!("shipped gains: {e}")),
    }
}

pub fn load_scenario(path: Option<&Path>) -> Result<Scenario> {
    Ok(Scenario::load(path)?)
}

/// The calibration file given, or the offline protocol's on `scenario`.
fn load_calibration(path: Option<&Path>, scenario: &Scenario) -> Result<control::Calibration> {
    Ok(match path {
        Some(p) => {
            eval::calibration_file::CalibrationFile::load_checked(Some(p), scenario)?.calibration
        }
        None => calibration_for(scenario)?,
    })
}

/// What an offline run runs on: the scenario, the gains and the
/// calibration, each from its file or the default.
fn load_run(
    scenario: Option<&Path>,
    calibration: Option<&Path>,
    out: &Outputs,
) -> Result<(Scenario, Gains, control::Calibration)> {
    let scenario = load_scenario(scenario)?;
    let gains = load_gains(out.gains.as_deref())?;
    let cal = load_calibration(calibration, &scenario)?;
    Ok((scenario, gains, cal))
}

pub fn experiment(
    scenario: Option<&Path>,
    seed: u64,
    calibration: Option<&Path>,
    out: &Outputs,
) -> Result<()> {
    out.check_writable()?;
    let (scenario, gains, cal) = load_run(scenario, calibration, out)?;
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

/// `capstan experiment --offline --operator TRACE`: the four schemes on
/// the operator's trace through the teleop core, as docs/results.md has it.
pub fn operator(
    trace: &Path,
    scenario: Option<&Path>,
    seed: u64,
    calibration: Option<&Path>,
    out: &Outputs,
) -> Result<()> {
    out.check_writable()?;
    let text = std::fs::read_to_string(trace)
        .with_context(|| format!("reading the operator trace {}", trace.display()))?;
    let parsed =
        teleop::OperatorTrace::parse(&text).with_context(|| trace.display().to_string())?;
    let (scenario, gains, cal) = load_run(scenario, calibration, out)?;
    let r = eval::operator::run_operator(&parsed, &scenario, &cal, &gains, seed);
    print!("{}", table(&r.experiment));
    for (s, holds) in r.experiment.schemes.iter().zip(&r.holds) {
        let worst = holds.iter().map(|h| h.drift_mm).fold(0.0, f64::max);
        println!(
            "{}: RMS {:.3} mm; {} holds, the largest drift {worst:.4} mm",
            s.name,
            s.metrics.mse_mm2.sqrt(),
            holds.len()
        );
    }
    if let Some(p) = &out.json {
        let holds: serde_json::Map<_, _> = r
            .experiment
            .schemes
            .iter()
            .zip(&r.holds)
            .map(|(s, h)| (s.name.to_string(), serde_json::json!(h)))
            .collect();
        let value = serde_json::json!({
            "mode": "offline-operator",
            "trace": trace,
            "scenario": r.experiment.scenario,
            "seed": seed,
            "schemes": r.experiment.schemes,
            "teleop": { "holds_by_scheme": holds },
        });
        write_json(p, &value)?;
    }
    Ok(())
}

/// `capstan results`: the experiments and the study, as `docs/results.md`.
pub fn results() -> Result<()> {
    let plan = eval::results::STUDY_PLAN;
    let bar = ProgressBar::new(u64::from(plan.subjects) * 3 * 4 * u64::from(plan.trials))
        .with_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} study runs, eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
    let results = eval::results::gather(&|| bar.inc(1))?;
    bar.finish_and_clear();
    print!("{}", eval::results::markdown(&results));
    Ok(())
}

pub fn study(subjects: u32, trials: u32, out: &Outputs) -> Result<()> {
    if subjects < 4 || trials < 1 {
        bail!("--subjects must be at least 4 (two per endoscope type) and --trials at least 1");
    }
    out.check_writable()?;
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
    let wall_s = start.elapsed().as_secs_f64();
    print!("{}", eval::study::table(&report));
    let run_s = Scenario::paper().duration_s;
    let simulated_s = runs as f64 * run_s;
    println!(
        "{runs} runs of {run_s} s in {wall_s:.1} s on {} cores: {:.0} simulated s per wall s",
        cores(),
        simulated_s / wall_s
    );
    if let Some(p) = &out.json {
        let mut value = serde_json::to_value(&report)?;
        value["throughput"] = serde_json::json!({
            "runs": runs,
            "wall_s": wall_s,
            "simulated_s": simulated_s,
            "simulated_s_per_wall_s": simulated_s / wall_s,
            "cores": cores(),
        });
        write_json(p, &value)?;
    }
    if let Some(dir) = &out.plots {
        eprintln!("wrote {}", eval::study::box_plots(dir, &report)?.display());
    }
    Ok(())
}

pub fn tune(out: &Path, evaluation: Option<&Path>, schemes: &[Scheme]) -> Result<()> {
    check_writable(out)?;
    let scenario = Scenario::tuning_for(&load_scenario(evaluation)?);
    let cal = calibration_for(&scenario)?;
    let schemes = if schemes.is_empty() {
        &Scheme::ALL[..]
    } else {
        schemes
    };
    let names: Vec<&str> = schemes.iter().map(|s| s.name()).collect();
    eprintln!(
        "tuning {} on the tuning scenario (this takes minutes)...",
        names.join(", ")
    );
    // The gains the schemes ran with before: the file being replaced, if any.
    let previous = load_gains(out.exists().then_some(out))?;
    let (gains, tuned) = eval::tune::tune(&scenario, &cal, &previous, schemes);
    for t in &tuned {
        eprintln!(
            "{:<12} tuning cost {:.4} mm^2 after {} runs",
            t.scheme.name(),
            t.cost,
            t.evals
        );
    }
    let header = "# Tuned by `capstan tune`: Nelder-Mead on the tuning scenario, the same\n# procedure for every scheme. Do not edit by hand.\n\n";
    write_text(out, &format!("{header}{}", gains.to_toml()))?;
    eprintln!("wrote {}", out.display());
    Ok(())
}

/// The cores the study's runs spread over (rayon's default pool).
fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
