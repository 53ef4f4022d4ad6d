//! The offline experiment: the four schemes on the same scenario and seed.

use crate::calibrate::{calibrate, CalibrationError};
use crate::metrics::{metrics, Metrics};
use crate::run::{run_scheme, Trace};
use crate::scenario::Scenario;
use control::{Calibration, Gains, Scheme};
use plant::RigScenario;
use rayon::prelude::*;
use serde::Serialize;

/// Seed of the calibration runs: fixed, so the schemes' models do not
/// depend on the experiment's seed.
pub const CALIBRATION_SEED: u64 = 0xca11;

#[derive(Debug, Clone, Serialize)]
pub struct SchemeResult {
    pub name: Scheme,
    #[serde(flatten)]
    pub metrics: Metrics,
}

#[derive(Debug, Clone, Serialize)]
pub struct ExperimentReport {
    pub scenario: Scenario,
    pub seed: u64,
    pub schemes: Vec<SchemeResult>,
}

/// Calibration for a scenario's endoscope type and tool.
pub fn calibration_for(scenario: &Scenario) -> Result<Calibration, CalibrationError> {
    calibrate(
        scenario.endoscope,
        scenario.tool,
        scenario.calibration.feedforward_phi_l_deg,
        scenario.calibration.adaptive_phi_l_deg,
        scenario.ads_params(),
        CALIBRATION_SEED,
    )
}

/// Runs every scheme (in parallel) and returns the report and the traces.
pub fn run_experiment(
    scenario: &Scenario,
    cal: &Calibration,
    gains: &Gains,
    seed: u64,
) -> (ExperimentReport, Vec<Trace>) {
    let endoscope = scenario.endoscope();
    let traces: Vec<Trace> = Scheme::ALL
        .par_iter()
        .map(|&s| run_scheme(scenario, endoscope, cal, gains, s, seed))
        .collect();
    let onsets = scenario.change_onsets_s();
    let runs = Scheme::ALL.iter().copied().zip(&traces);
    let report = ExperimentReport::scored(scenario.clone(), seed, runs, &onsets);
    (report, traces)
}

impl ExperimentReport {
    /// Each scheme's run scored, the configuration changing at `onsets_s`.
    pub fn scored<'a>(
        scenario: Scenario,
        seed: u64,
        runs: impl IntoIterator<Item = (Scheme, &'a Trace)>,
        onsets_s: &[f64],
    ) -> Self {
        let schemes = runs
            .into_iter()
            .map(|(name, t)| SchemeResult {
                name,
                metrics: metrics(t, onsets_s),
            })
            .collect();
        Self {
            scenario,
            seed,
            schemes,
        }
    }
}

/// The report as an aligned text table.
pub fn table(report: &ExperimentReport) -> String {
    let rows: Vec<_> = report
        .schemes
        .iter()
        .map(|s| (s.name.name(), &s.metrics))
        .collect();
    metrics_table(&rows)
}

/// Labelled rows of metrics as an aligned text table, a column per period
/// and per change (as many as the first row has).
pub fn metrics_table(rows: &[(&str, &Metrics)]) -> String {
    let periods = rows.first().map_or(0, |r| r.1.period_mse_mm2.len());
    let width = rows.iter().map(|r| r.0.len()).fold(12, usize::max);
    let mut out = format!("{:<width$} {:>10} {:>9}", "scheme", "MSE mm^2", "max mm");
    for p in 0..periods {
        out.push_str(&format!(" {:>9}", format!("P{} mm^2", p + 1)));
    }
    for c in 0..periods.saturating_sub(1) {
        out.push_str(&format!(" {:>8}", format!("rec{} s", c + 1)));
    }
    out.push('\n');
    for (label, m) in rows {
        out.push_str(&format!(
            "{label:<width$} {:>10.4} {:>9.3}",
            m.mse_mm2, m.max_abs_error_mm
        ));
        for p in &m.period_mse_mm2 {
            out.push_str(&format!(" {p:>9.4}"));
        }
        for r in &m.recovery_s {
            out.push_str(&format!(" {r:>8.2}"));
        }
        out.push('\n');
    }
    out
}
