//! No scheme drifts over a long run: the paper's schedule, 160 -> 90 -> 45
//! -> 180 deg and back to 160, repeated six times (four minutes). An
//! adaptive law whose estimates only grow was stable for the paper's 40 s
//! and ran the tip to the stroke after 50 s (max error 12.8 mm).

use control::Scheme;
use eval::experiment::calibration_for;
use eval::metrics::metrics;
use eval::run::{run_scheme, Trace};
use eval::scenario::Change;
use eval::RigScenario;
use eval::Scenario;

const CYCLE_S: f64 = 40.0;
const CYCLES: usize = 6;

fn repeated_schedule() -> Scenario {
    let mut s = Scenario::paper();
    s.duration_s = CYCLE_S * CYCLES as f64;
    s.configuration.changes = (0..CYCLES)
        .flat_map(|k| {
            let start_s = k as f64 * CYCLE_S;
            let back = (k > 0).then_some((start_s, s.configuration.initial_phi_l_deg));
            back.into_iter()
                .chain(
                    [(10.0, 90.0), (20.0, 45.0), (30.0, 180.0)].map(|(at, to)| (start_s + at, to)),
                )
                .collect::<Vec<_>>()
        })
        .map(|(at_s, to_phi_l_deg)| Change { at_s, to_phi_l_deg })
        .collect();
    s
}

/// The MSE (mm^2) of the rows in `[from_s, to_s)`.
fn window_mse(trace: &Trace, from_s: f64, to_s: f64) -> f64 {
    let rows: Vec<usize> = (0..trace.time_s.len())
        .filter(|&i| (from_s..to_s).contains(&trace.time_s[i]))
        .collect();
    rows.iter()
        .map(|&i| {
            let e = |d: usize| (trace.chi_ref_m[i][d] - trace.chi_out_m[i][d]) * 1e3;
            0.5 * (e(0).powi(2) + e(1).powi(2))
        })
        .sum::<f64>()
        / rows.len() as f64
}

#[test]
fn no_scheme_drifts_over_six_cycles_of_the_schedule() {
    let scenario = repeated_schedule();
    scenario.validate().unwrap();
    let cal = calibration_for(&scenario).unwrap();
    let gains = eval::tune::shipped_gains().unwrap();
    for scheme in Scheme::ALL {
        let trace = run_scheme(&scenario, scenario.endoscope(), &cal, &gains, scheme, 1);
        let m = metrics(&trace, &scenario.change_onsets_s());
        let first = window_mse(&trace, 0.0, CYCLE_S);
        let last = window_mse(&trace, scenario.duration_s - CYCLE_S, scenario.duration_s);
        eprintln!(
            "{scheme}: first cycle {first:.4} mm^2, last {last:.4}, max {:.3} mm",
            m.max_abs_error_mm
        );
        // Another stretch of the random reference, so not equal; a drifting
        // law grows without bound.
        assert!(
            last < 2.0 * first + 0.01,
            "{scheme}: MSE {first} mm^2 in the first cycle, {last} in the last"
        );
        assert!(
            m.max_abs_error_mm < 3.0,
            "{scheme}: max error {} mm",
            m.max_abs_error_mm
        );
    }
}
