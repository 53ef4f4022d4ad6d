//! `docs/results.md`: every result table of the offline reproduction, as
//! markdown, from the runs that make them. `capstan results` writes it and
//! a golden-file test keeps the file equal to what the code gives, so no
//! number in it is copied by hand.

use crate::calibrate::CalibrationError;
use crate::experiment::{calibration_for, run_experiment, ExperimentReport};
use crate::metrics::Metrics;
use crate::operator::{run_operator, OperatorReport};
use crate::study::{run_study, PeriodSummary, StudyError, StudyPlan, StudyReport};
use crate::Scenario;
use control::{Gains, Scheme};
use setup::{EndoscopeKind, Tool};
use std::fmt::Write;

/// The scenario with a faster angle-detecting system, and its gains.
pub const ADS_100HZ_SCENARIO_TOML: &str = include_str!("../../../scenarios/ads-100hz.toml");
pub const ADS_100HZ_GAINS_TOML: &str = include_str!("../../../data/gains-ads-100hz.toml");

/// The seeds the experiment is reported on.
pub const SEEDS: std::ops::RangeInclusive<u64> = 1..=6;

/// The runs behind the tables.
pub struct Results {
    /// The paper's experiment on [`SEEDS`], shipped gains.
    pub paper: Vec<ExperimentReport>,
    /// Seed 1 with the 100 Hz ADS and its gains.
    pub ads_100hz: ExperimentReport,
    /// The full study.
    pub study: StudyReport,
    /// The shipped operator trace, seed 1.
    pub operator: OperatorReport,
}

#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    #[error(transparent)]
    Setup(#[from] control::FieldError),
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    #[error(transparent)]
    Study(#[from] StudyError),
    #[error(transparent)]
    Trace(#[from] teleop::TraceError),
}

/// The paper's 20 subjects x 3 trials.
pub const STUDY_PLAN: StudyPlan = StudyPlan {
    subjects: 20,
    trials: 3,
};

/// Runs everything the tables need; `tick` is called per study run.
pub fn gather(tick: &(dyn Fn() + Sync)) -> Result<Results, ResultsError> {
    let gains = setup::gains::shipped_gains()?;
    let scenario = Scenario::paper();
    let cal = calibration_for(&scenario)?;
    let paper = SEEDS
        .map(|seed| run_experiment(&scenario, &cal, &gains, seed).0)
        .collect();
    let trace = teleop::OperatorTrace::parse(teleop::trace::SHIPPED_CSV)?;
    Ok(Results {
        operator: run_operator(&trace, &scenario, &cal, &gains, 1),
        paper,
        ads_100hz: ads_100hz()?,
        study: run_study(STUDY_PLAN, &gains, tick)?,
    })
}

/// Seed 1 of the 100 Hz ADS scenario with its own gains.
pub fn ads_100hz() -> Result<ExperimentReport, ResultsError> {
    let scenario = Scenario::from_toml(ADS_100HZ_SCENARIO_TOML)?;
    let gains = Gains::from_toml(ADS_100HZ_GAINS_TOML)?;
    let cal = calibration_for(&scenario)?;
    Ok(run_experiment(&scenario, &cal, &gains, 1).0)
}

/// `docs/results.md`.
pub fn markdown(r: &Results) -> String {
    let mut out = String::from(HEADER);
    let seed_1 = r.paper.iter().find(|p| p.seed == 1).unwrap_or(&r.paper[0]);
    section(&mut out, "The paper's experiment", PAPER_TEXT);
    out.push_str(&experiment_table(seed_1));
    section(&mut out, "Every seed", SEEDS_TEXT);
    out.push_str(&seeds_table(&r.paper));
    section(&mut out, "A faster angle-detecting system", ADS_100HZ_TEXT);
    out.push_str(&experiment_table(&r.ads_100hz));
    section(&mut out, "The full study", STUDY_TEXT);
    out.push_str(&study_means_table(&r.study));
    section(&mut out, "Two-way mixed ANOVA per tool", ANOVA_TEXT);
    out.push_str(&anova_table(&r.study));
    section(&mut out, "MSE per period", PERIODS_TEXT);
    out.push_str(&periods_table(&r.study));
    section(&mut out, "Recovery after each change", RECOVERY_TEXT);
    out.push_str(&recovery_table(&r.study));
    section(
        &mut out,
        "Teleoperated: the shipped operator trace",
        OPERATOR_TEXT,
    );
    out.push_str(&experiment_table(&r.operator.experiment));
    out.push('\n');
    out.push_str(&holds_table(&r.operator));
    out
}

const OPERATOR_TEXT: &str = "`capstan experiment --offline --operator \
data/teleop/operator-trace.csv` (60 s of reaching moves, two clutches and four deadman \
releases, two of them with the stick still deflected, through the teleop core in rate mode; \
the tube as in the paper's experiment, its changes at 10, 20 and 30 s). Scored against the \
operator's reference; below, how still each scheme kept the tip through the holds: the tip's \
largest distance from where it was when a hold began.";

fn holds_table(r: &OperatorReport) -> String {
    let rows: Vec<Vec<String>> = r
        .experiment
        .schemes
        .iter()
        .zip(&r.holds)
        .map(|(s, holds)| {
            let worst = holds
                .iter()
                .filter(|h| h.drift_mm > 0.0)
                .max_by(|a, b| a.drift_mm.total_cmp(&b.drift_mm));
            vec![
                s.name.to_string(),
                format!("{:.3}", s.metrics.mse_mm2.sqrt()),
                holds.len().to_string(),
                worst.map_or("0".into(), |h| format!("{:.4}", h.drift_mm)),
                worst.map_or("-".into(), |h| format!("{} at {:.1} s", h.kind, h.at_s)),
            ]
        })
        .collect();
    table(
        &["scheme", "RMS (mm)", "holds", "largest drift (mm)", "in"],
        &rows,
    )
}

const HEADER: &str = "# Results\n\n\
Written by `capstan results > docs/results.md`; a test keeps this file equal \
to what the code gives. MSE is between the reference and the true distal \
displacement, over both DOFs, in mm^2; `rec` is the time from a change's \
onset until the error stays below 0.5 mm for 1 s. Why the numbers are what \
they are, and what was tried: [findings.md](findings.md).\n";

const PAPER_TEXT: &str = "`capstan experiment --offline` (seed 1; 40 s, gastroscope, L = 1 m, \
biopsy forceps, Phi_L 160 -> 90 -> 45 -> 180 deg; the emulated MPU-9250 modules read \
through the driver and fused at 200 Hz, handed to the schemes at the paper's 12 Hz).";

const SEEDS_TEXT: &str = "`capstan experiment --offline --seed N`: MSE in mm^2, and the \
adaptive scheme's recovery after 45 -> 180 deg.";

const ADS_100HZ_TEXT: &str = "`capstan experiment --offline --scenario scenarios/ads-100hz.toml \
--gains data/gains-ads-100hz.toml` (the ADS measurement model at 100 Hz with 30 ms delay, \
gains tuned for it; its rows compare with each other, not with the tables above).";

const STUDY_TEXT: &str = "`capstan study` (20 subjects, 10 gastroscopes and 10 colonoscopes, \
each from its own manufacturing batch; 3 tools; 4 schemes; 3 trials; 720 runs of 40 s). \
Mean MSE per cell:";

const ANOVA_TEXT: &str = "Controller within subjects, endoscope type between subjects:";

const PERIODS_TEXT: &str = "Over all 180 runs of each scheme, mean / median in mm^2 (P1 \
160 deg, P2 90 deg, P3 45 deg, P4 180 deg):";

const RECOVERY_TEXT: &str = "Median / 90th percentile in s, and the share of runs that took \
more than 2 s (to the end of the run if never):";

fn section(out: &mut String, title: &str, text: &str) {
    let _ = write!(out, "\n## {title}\n\n{text}\n\n");
}

/// A markdown table: a header row and rows of cells.
fn table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut out = format!("| {} |\n", header.join(" | "));
    out.push_str(&format!("|{}\n", " --- |".repeat(header.len())));
    for row in rows {
        out.push_str(&format!("| {} |\n", row.join(" | ")));
    }
    out
}

fn of(report: &ExperimentReport, scheme: Scheme) -> Option<&Metrics> {
    report
        .schemes
        .iter()
        .find(|s| s.name == scheme)
        .map(|s| &s.metrics)
}

/// One experiment: a row per scheme, its periods and recoveries.
pub fn experiment_rows(report: &ExperimentReport) -> Vec<Vec<String>> {
    report
        .schemes
        .iter()
        .map(|s| {
            let m = &s.metrics;
            let mut cells = vec![
                s.name.name().to_string(),
                format!("{:.4}", m.mse_mm2),
                format!("{:.3}", m.max_abs_error_mm),
            ];
            cells.extend(m.period_mse_mm2.iter().map(|p| format!("{p:.4}")));
            cells.extend(m.recovery_s.iter().map(|r| format!("{r:.2}")));
            cells
        })
        .collect()
}

fn experiment_table(report: &ExperimentReport) -> String {
    let mut header = vec!["scheme".to_string(), "MSE".into(), "max error (mm)".into()];
    let initial = report.scenario.configuration.initial_phi_l_deg;
    let phases = std::iter::once(initial).chain(
        report
            .scenario
            .configuration
            .changes
            .iter()
            .map(|c| c.to_phi_l_deg),
    );
    header.extend(
        phases
            .enumerate()
            .map(|(k, deg)| format!("P{} {deg} deg", k + 1)),
    );
    let changes = report.scenario.configuration.changes.len();
    header.extend((1..=changes).map(|c| format!("rec {c} (s)")));
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    table(&header, &experiment_rows(report))
}

fn seeds_table(reports: &[ExperimentReport]) -> String {
    let rows: Vec<Vec<String>> = reports
        .iter()
        .map(|r| {
            let mut cells = vec![r.seed.to_string()];
            cells.extend(
                Scheme::ALL.map(|s| of(r, s).map_or("-".into(), |m| format!("{:.5}", m.mse_mm2))),
            );
            let mixed = of(r, Scheme::Mixed).map_or(0.0, |m| m.max_abs_error_mm);
            cells.push(format!("{mixed:.3}"));
            let rec = of(r, Scheme::Adaptive).and_then(|m| m.recovery_s.last().copied());
            cells.push(rec.map_or("-".into(), |s| format!("{s:.2}")));
            cells
        })
        .collect();
    table(
        &[
            "seed",
            "feedback",
            "feedforward",
            "adaptive",
            "mixed",
            "mixed max error (mm)",
            "adaptive rec 3 (s)",
        ],
        &rows,
    )
}

/// The study's mean MSE per tool, endoscope type and scheme.
pub fn study_means_rows(report: &StudyReport) -> Vec<Vec<String>> {
    let mean = |tool, kind, scheme| {
        report
            .means
            .iter()
            .find(|m| (m.tool, m.endoscope, m.scheme) == (tool, kind, scheme))
            .map_or(f64::NAN, |m| m.mean_mse_mm2)
    };
    let mut rows = vec![];
    for tool in Tool::ALL {
        for kind in EndoscopeKind::ALL {
            let mut cells = vec![tool.to_string(), kind.to_string()];
            cells.extend(Scheme::ALL.map(|s| format!("{:.4}", mean(tool, kind, s))));
            let against = mean(tool, kind, Scheme::Mixed) / mean(tool, kind, Scheme::Adaptive);
            cells.push(format!("{:.0} %", 100.0 * (against - 1.0)));
            rows.push(cells);
        }
    }
    rows
}

fn study_means_table(report: &StudyReport) -> String {
    table(
        &[
            "tool",
            "endoscope",
            "feedback",
            "feedforward",
            "adaptive",
            "mixed",
            "mixed vs adaptive",
        ],
        &study_means_rows(report),
    )
}

/// `p` with two digits and a two-digit exponent.
pub fn p_value(p: f64) -> String {
    let s = format!("{p:.1e}");
    match s.split_once('e') {
        Some((mantissa, exp)) => {
            let (sign, digits) = exp.strip_prefix('-').map_or(("", exp), |d| ("-", d));
            format!("{mantissa}e{sign}{digits:0>2}")
        }
        None => s,
    }
}

pub fn anova_rows(report: &StudyReport) -> Vec<Vec<String>> {
    report
        .anova
        .iter()
        .flat_map(|a| {
            a.effects.iter().map(|e| {
                vec![
                    a.tool.to_string(),
                    e.effect.to_string(),
                    format!("F({:.0}, {:.0}) = {:.1}", e.df_effect, e.df_error, e.f),
                    p_value(e.p),
                ]
            })
        })
        .collect()
}

fn anova_table(report: &StudyReport) -> String {
    table(&["tool", "effect", "F", "p"], &anova_rows(report))
}

fn per_period(
    report: &StudyReport,
    cell: &dyn Fn(&PeriodSummary) -> Option<String>,
) -> Vec<Vec<String>> {
    Scheme::ALL
        .map(|scheme| {
            let mut cells = vec![scheme.name().to_string()];
            cells.extend(
                report
                    .periods
                    .iter()
                    .filter(|p| p.scheme == scheme)
                    .filter_map(cell),
            );
            cells
        })
        .to_vec()
}

pub fn periods_rows(report: &StudyReport) -> Vec<Vec<String>> {
    per_period(report, &|p| {
        Some(format!("{:.4} / {:.4}", p.mean_mse_mm2, p.median_mse_mm2))
    })
}

pub fn recovery_rows(report: &StudyReport) -> Vec<Vec<String>> {
    per_period(report, &|p| {
        p.recovery.as_ref().map(|r| {
            format!(
                "{:.2} / {:.2}, {:.0} %",
                r.median_s,
                r.p90_s,
                100.0 * r.share_multi_second
            )
        })
    })
}

fn periods_table(report: &StudyReport) -> String {
    table(&["scheme", "P1", "P2", "P3", "P4"], &periods_rows(report))
}

fn recovery_table(report: &StudyReport) -> String {
    table(
        &["scheme", "160 -> 90 deg", "90 -> 45 deg", "45 -> 180 deg"],
        &recovery_rows(report),
    )
}
