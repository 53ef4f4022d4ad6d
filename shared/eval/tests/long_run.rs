//! No scheme drifts over a long run: the paper's schedule, 160 -> 90 -> 45
//! -> 180 deg and back to 160, repeated six times (four minutes). An
//! adaptive law whose estimates only grow was stable for the paper's 40 s
//! and ran the tip to the stroke after 50 s (max error 12.8 mm).

use control::Scheme;
use eval::experiment::calibration_for;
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

/// The largest tip error (mm) of either DOF in `[from_s, to_s)`.
fn window_max_mm(trace: &Trace, from_s: f64, to_s: f64) -> f64 {
    (0..trace.time_s.len())
        .filter(|&i| (from_s..to_s).contains(&trace.time_s[i]))
        .flat_map(|i| {
            (0..2).map(move |d| (trace.chi_ref_m[i][d] - trace.chi_out_m[i][d]).abs() * 1e3)
        })
        .fold(0.0, f64::max)
}

/// Each cycle of the schedule against the first: the same changes, another
/// stretch of the random reference, so not equal. Over the six cycles on
/// seed 1 no scheme's cycle MSE came above 1.6 times its first cycle's, nor
/// its max error above 2.7 times (mixed: 0.084 mm in the first, 0.22 in the
/// third); a drifting law grows from cycle to cycle without bound.
#[test]
fn no_scheme_drifts_over_six_cycles_of_the_schedule() {
    let scenario = repeated_schedule();
    scenario.validate().unwrap();
    let cal = calibration_for(&scenario).unwrap();
    let gains = eval::tune::shipped_gains().unwrap();
    for scheme in Scheme::ALL {
        let trace = run_scheme(&scenario, scenario.endoscope(), &cal, &gains, scheme, 1);
        let cycles: Vec<(f64, f64)> = (0..CYCLES)
            .map(|k| {
                let from_s = k as f64 * CYCLE_S;
                let to_s = from_s + CYCLE_S;
                (
                    window_mse(&trace, from_s, to_s),
                    window_max_mm(&trace, from_s, to_s),
                )
            })
            .collect();
        eprintln!("{scheme}: (MSE mm^2, max mm) per cycle {cycles:.5?}");
        let (first_mse, first_max) = cycles[0];
        for (k, &(mse, max)) in cycles.iter().enumerate().skip(1) {
            assert!(
                mse < 2.0 * first_mse,
                "{scheme}: MSE {mse} mm^2 in cycle {k}, {first_mse} in the first"
            );
            assert!(
                max < 3.5 * first_max,
                "{scheme}: max error {max} mm in cycle {k}, {first_max} in the first"
            );
        }
    }
}
