//! The one automatic gain-tuning procedure every scheme goes through:
//! Nelder-Mead (with restarts) minimising the tracking MSE over runs of the
//! *tuning* scenario, which differs from the evaluation scenario in
//! schedule and seeds, on endoscopes from several batches. No scheme is
//! tuned by hand. Each scheme starts from the common untuned point,
//! restarts from where that ended, and starts once more from the gains it
//! ran with before, so a re-tune after a code change never ends worse than
//! those.
//!
//! The cost is `MSE * sqrt(effort ratio)`: where the MSE is flat in the
//! gains (feedback, whose error is the sheath's, not the loop's), the
//! search would otherwise wander into oscillating loops that a clinical
//! user would never accept.

use crate::metrics::{effort_ratio, metrics};
use crate::run::run_scheme;
use crate::scenario::{Scenario, TUNING_BATCH_SEEDS};
use control::gains::Bound;
use control::{Calibration, Gains, Scheme};
use models::optimize::{nelder_mead, NelderMeadOptions};
use plant::Endoscope;
use rayon::prelude::*;

/// Seeds of the tuning runs, one per tuning batch (the evaluation uses
/// others).
pub const TUNING_SEEDS: [u64; TUNING_BATCH_SEEDS.len()] =
    [1001, 1002, 1003, 1004, 1005, 1006, 1007, 1008];
/// Evaluations per Nelder-Mead start.
const EVALS_PER_START: usize = 220;
const STARTS: usize = 2;

/// The tuned gains of one scheme and the cost they reached.
#[derive(Debug, Clone)]
pub struct Tuned {
    pub scheme: Scheme,
    pub gains: Vec<f64>,
    /// The tuning cost reached (MSE weighted by effort, mm^2).
    pub cost: f64,
    pub evals: usize,
}

/// Tuning cost of `scheme` with gains `x`: the mean over the tuning runs
/// (each batch with its seed) of `MSE * sqrt(effort ratio)`.
fn cost(
    scenario: &Scenario,
    cal: &Calibration,
    base: &Gains,
    scheme: Scheme,
    bounds: &[Bound],
    x: &[f64],
) -> f64 {
    if bounds
        .iter()
        .zip(x)
        .any(|(b, &v)| !(v >= b.min && v <= b.max))
    {
        return f64::INFINITY;
    }
    let gains = base.with_vector(scheme, x);
    let onsets = scenario.change_onsets_s();
    TUNING_BATCH_SEEDS
        .iter()
        .zip(TUNING_SEEDS)
        .map(|(&batch_seed, seed)| {
            let endoscope = Endoscope::from_batch(scenario.endoscope, scenario.tool, batch_seed);
            let trace = run_scheme(scenario, endoscope, cal, &gains, scheme, seed);
            metrics(&trace, &onsets).mse_mm2 * effort_ratio(&trace).sqrt()
        })
        .sum::<f64>()
        / TUNING_SEEDS.len() as f64
}

/// Tunes one scheme from the common starting point, and from `previous`.
pub fn tune_scheme(
    scenario: &Scenario,
    cal: &Calibration,
    scheme: Scheme,
    previous: &Gains,
) -> Tuned {
    let base = Gains::untuned();
    let bounds = Gains::bounds(scheme);
    let steps: Vec<f64> = bounds.iter().map(|b| 0.2 * (b.max - b.min)).collect();
    let mut x = base.vector(scheme);
    let mut best = f64::INFINITY;
    let mut evals = 0;
    let warm = previous.vector(scheme);
    for start in 0..=STARTS {
        let from = if start == STARTS {
            warm.clone()
        } else {
            x.clone()
        };
        let m = nelder_mead(
            |v| cost(scenario, cal, &base, scheme, &bounds, v),
            &from,
            &steps,
            NelderMeadOptions {
                max_evals: EVALS_PER_START,
                f_tol: 1e-7,
            },
        );
        evals += m.evals;
        if m.cost < best {
            best = m.cost;
            x = m.x;
        }
    }
    Tuned {
        scheme,
        gains: x,
        cost: best,
        evals,
    }
}

/// Tunes `schemes` (in parallel), starting also from `previous`, and returns
/// the gains file's content: the others keep their `previous` gains.
pub fn tune(
    scenario: &Scenario,
    cal: &Calibration,
    previous: &Gains,
    schemes: &[Scheme],
) -> (Gains, Vec<Tuned>) {
    let tuned: Vec<Tuned> = schemes
        .par_iter()
        .map(|&s| tune_scheme(scenario, cal, s, previous))
        .collect();
    let gains = tuned
        .iter()
        .fold(*previous, |g, t| g.with_vector(t.scheme, &t.gains));
    (gains, tuned)
}

pub use setup::gains::{shipped_gains, TUNED_GAINS_TOML};
