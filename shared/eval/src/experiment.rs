//! The offline experiment: the four schemes on the same scenario and seed.

use crate::calibrate::{calibrate, CalibrationError};
use crate::metrics::{metrics, Metrics};
use crate::run::{endoscope_of, run_scheme, Trace};
use crate::scenario::Scenario;
use control::{Calibration, Gains, Scheme};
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
    let endoscope = endoscope_of(scenario);
    let traces: Vec<Trace> = Scheme::ALL
        .par_iter()
        .map(|&s| run_scheme(scenario, endoscope, cal, gains, s, seed))
        .collect();
    let onsets = scenario.change_onsets_s();
    let schemes = Scheme::ALL
        .iter()
        .zip(&traces)
        .map(|(&name, t)| SchemeResult {
            name,
            metrics: metrics(t, &onsets),
        })
        .collect();
    (
        ExperimentReport {
            scenario: scenario.clone(),
            seed,
            schemes,
        },
        traces,
    )
}

/// The report as an aligned text table.
pub fn table(report: &ExperimentReport) -> String {
    let periods = report
        .schemes
        .first()
        .map_or(0, |s| s.metrics.period_mse_mm2.len());
    let mut out = format!("{:<12} {:>10} {:>9}", "scheme", "MSE mm^2", "max mm");
    for p in 0..periods {
        out.push_str(&format!(" {:>9}", format!("P{} mm^2", p + 1)));
    }
    for c in 0..periods.saturating_sub(1) {
        out.push_str(&format!(" {:>8}", format!("rec{} s", c + 1)));
    }
    out.push('\n');
    for s in &report.schemes {
        let m = &s.metrics;
        out.push_str(&format!(
            "{:<12} {:>10.4} {:>9.3}",
            s.name.name(),
            m.mse_mm2,
            m.max_abs_error_mm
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
