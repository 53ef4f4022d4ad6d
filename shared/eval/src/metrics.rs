//! Tracking metrics between the reference and the real distal displacement
//! (both DOFs), in mm: MSE overall and per period between changes, maximum
//! absolute error, and recovery time after each change.

use crate::run::Trace;
use serde::{Deserialize, Serialize};

/// Error band of the recovery time.
pub const RECOVERY_BAND_MM: f64 = 0.5;
/// How long the error must stay in the band to count as recovered.
pub const RECOVERY_HOLD_S: f64 = 1.0;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub mse_mm2: f64,
    pub max_abs_error_mm: f64,
    /// One per period: start to first change, between changes, last to end.
    pub period_mse_mm2: Vec<f64>,
    /// One per change: from its onset until the error stays within
    /// [`RECOVERY_BAND_MM`] for [`RECOVERY_HOLD_S`] (to the end if never).
    pub recovery_s: Vec<f64>,
}

/// Squared error averaged over DOFs, and the larger absolute error, per row.
fn errors_mm(trace: &Trace) -> (Vec<f64>, Vec<f64>) {
    trace
        .chi_ref_m
        .iter()
        .zip(&trace.chi_out_m)
        .map(|(r, y)| {
            let e = [(r[0] - y[0]) * 1e3, (r[1] - y[1]) * 1e3];
            (
                0.5 * (e[0] * e[0] + e[1] * e[1]),
                e[0].abs().max(e[1].abs()),
            )
        })
        .unzip()
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Mean squared proximal speed relative to the reference's: how much the
/// motors work for the tracking they achieve (1.0 when they move exactly as
/// the reference does).
pub fn effort_ratio(trace: &Trace) -> f64 {
    let rate_sq = |rows: &[[f64; 2]]| {
        let dt = |i: usize| trace.time_s[i] - trace.time_s[i - 1];
        let n = rows.len().saturating_sub(1).max(1) as f64;
        (1..rows.len())
            .map(|i| {
                let d = [rows[i][0] - rows[i - 1][0], rows[i][1] - rows[i - 1][1]];
                (d[0] * d[0] + d[1] * d[1]) / dt(i).powi(2)
            })
            .sum::<f64>()
            / n
    };
    rate_sq(&trace.chi_in_m) / rate_sq(&trace.chi_ref_m).max(1e-18)
}

pub fn metrics(trace: &Trace, change_onsets_s: &[f64]) -> Metrics {
    let (sq, abs) = errors_mm(trace);
    let end_s = trace.time_s.last().copied().unwrap_or(0.0);
    let index_at = |t: f64| trace.time_s.partition_point(|&x| x < t);
    let mut bounds = vec![0];
    bounds.extend(change_onsets_s.iter().map(|&t| index_at(t)));
    bounds.push(sq.len());
    let period_mse_mm2 = bounds.windows(2).map(|w| mean(&sq[w[0]..w[1]])).collect();
    let recovery_s = change_onsets_s
        .iter()
        .map(|&onset| {
            let mut inside_since: Option<f64> = None;
            let from = index_at(onset);
            for (&t, &error) in trace.time_s[from..].iter().zip(&abs[from..]) {
                if error < RECOVERY_BAND_MM {
                    let since = *inside_since.get_or_insert(t);
                    if t - since >= RECOVERY_HOLD_S {
                        return since - onset;
                    }
                } else {
                    inside_since = None;
                }
            }
            end_s - onset
        })
        .collect();
    Metrics {
        mse_mm2: mean(&sq),
        max_abs_error_mm: abs.iter().copied().fold(0.0, f64::max),
        period_mse_mm2,
        recovery_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace(err_mm: impl Fn(f64) -> f64) -> Trace {
        let mut t = Trace::default();
        for k in 0..10_000 {
            let time = k as f64 * 1e-3;
            t.time_s.push(time);
            t.chi_ref_m.push([0.0; 2]);
            let e = err_mm(time) * 1e-3;
            t.chi_out_m.push([e, e]);
            t.chi_in_m.push([0.0; 2]);
            t.phi_l_rad.push(0.0);
        }
        t
    }

    #[test]
    fn mse_periods_and_recovery() {
        // 1 mm error for 2 s after a change at 4 s, else 0.1 mm.
        let t = trace(|s| if (4.0..6.0).contains(&s) { 1.0 } else { 0.1 });
        let m = metrics(&t, &[4.0]);
        assert!((m.max_abs_error_mm - 1.0).abs() < 1e-12);
        assert!((m.period_mse_mm2[0] - 0.01).abs() < 1e-9);
        let expected_late = (2000.0 * 1.0 + 4000.0 * 0.01) / 6000.0;
        assert!((m.period_mse_mm2[1] - expected_late).abs() < 1e-9);
        assert!((m.recovery_s[0] - 2.0).abs() < 2e-3, "{:?}", m.recovery_s);
    }

    #[test]
    fn never_recovered_counts_to_the_end() {
        let t = trace(|s| if s >= 4.0 { 2.0 } else { 0.0 });
        let m = metrics(&t, &[4.0]);
        assert!((m.recovery_s[0] - 5.999).abs() < 1e-9, "{:?}", m.recovery_s);
    }
}
