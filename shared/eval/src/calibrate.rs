//! The calibration protocol, run on the (simulated) rig exactly as on the
//! bench: a lookup table from a detached bending section, tension sweeps
//! over custom sheath lengths and angles for `mu` and `P(L)`, elongation for
//! `EA`, and hysteresis sweeps at the configurations the schemes need. Every
//! number the schemes use comes out of `models::identify` here.

use control::lookup::{LookupError, LookupTable};
use control::reference::{RandomSmoothReference, ReferenceShape};
use control::{Calibration, DofCalibration};
use models::identify::{self, ElongationSample, IdentifyError, TensionSample};
use models::{CapstanModel, Direction};
use plant::{AdsParams, AxisCommand, ConfigSchedule, Endoscope, EndoscopeKind, Rig, Tool};

#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("calibration: {0}")]
    Identify(#[from] IdentifyError),
    #[error("calibration: {0}")]
    Lookup(#[from] LookupError),
}

const DT_S: f64 = 1e-3;
/// Sheath lengths of the custom endoscopes (the paper's Fig. 9).
const LENGTHS_M: [f64; 5] = [0.04, 0.25, 0.5, 0.75, 1.0];
/// Configurations of the tension sweeps.
const SWEEP_ANGLES_DEG: [f64; 4] = [48.0, 90.0, 180.0, 450.0];

/// Samples of one sweep: per step the encoder positions, and per ADS sample
/// its step index and angles.
struct Sweep {
    chi_in_m: Vec<[f64; 2]>,
    t_in_n: Vec<[f64; 2]>,
    bench: Vec<plant::BenchReading>,
    ads: Vec<(usize, [f64; 2])>,
}

fn sweep(
    endoscope: Endoscope,
    phi_l_deg: f64,
    ads: AdsParams,
    seed: u64,
    setpoint: impl Fn(f64) -> f64,
    duration_s: f64,
) -> Sweep {
    let mut rig = Rig::new(endoscope, ConfigSchedule::constant(phi_l_deg), ads, seed);
    let steps = (duration_s / DT_S) as usize;
    let mut s = Sweep {
        chi_in_m: Vec::with_capacity(steps),
        t_in_n: Vec::with_capacity(steps),
        bench: Vec::with_capacity(steps),
        ads: Vec::new(),
    };
    for k in 0..steps {
        let x = setpoint(k as f64 * DT_S);
        let out = rig.step(
            [AxisCommand {
                position_m: x,
                tension_ff_n: 0.0,
            }; 2],
            DT_S,
        );
        s.chi_in_m.push(out.board.axes.map(|a| a.chi_in_m()));
        s.t_in_n.push(out.board.axes.map(|a| a.t_in_n()));
        s.bench.push(rig.bench_reading());
        if let Some(a) = out.ads {
            let index = ((a.sample_time_s / DT_S).round() as usize)
                .saturating_sub(1)
                .min(k);
            s.ads.push((index, a.theta_rad));
        }
    }
    s
}

/// Slow up-and-down sweep of a detached bending section: theta against the
/// bench's displacement and tension, binned into a table.
fn record_lookup(
    kind: EndoscopeKind,
    tool: Tool,
    ads: AdsParams,
    seed: u64,
) -> Result<[LookupTable; 2], CalibrationError> {
    let bench = Endoscope::nominal(kind, tool).with_length(0.04);
    let triangle = |t: f64| 12e-3 * (1.0 - (t / 5.0 - 1.0).abs());
    let s = sweep(bench, 0.0, ads, seed, triangle, 10.0);
    let table = |dof: usize| {
        const BINS: usize = 48;
        let rows: Vec<(f64, f64, f64)> = s
            .ads
            .iter()
            .map(|&(k, theta)| {
                (
                    theta[dof],
                    s.bench[k].chi_out_m[dof],
                    s.bench[k].t_out_n[dof],
                )
            })
            .collect();
        let (lo, hi) = rows
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), r| (a.min(r.0), b.max(r.0)));
        let mut sums = vec![(0.0, 0.0, 0.0, 0usize); BINS];
        for r in &rows {
            let i = (((r.0 - lo) / (hi - lo)) * BINS as f64).min(BINS as f64 - 1.0) as usize;
            let e = &mut sums[i];
            *e = (e.0 + r.0, e.1 + r.1, e.2 + r.2, e.3 + 1);
        }
        let (mut th, mut chi, mut t) = (vec![], vec![], vec![]);
        for (a, b, c, n) in sums.into_iter().filter(|e| e.3 > 0) {
            let n = n as f64;
            th.push(a / n);
            chi.push(b / n);
            t.push(c / n);
        }
        LookupTable::new(th, chi, t)
    };
    Ok([table(0)?, table(1)?])
}

/// Means over consecutive windows of `width` ADS samples within `keep`.
fn windows<'a>(
    s: &'a Sweep,
    width: usize,
    keep: impl Fn(usize) -> bool + 'a,
) -> impl Iterator<Item = &'a [(usize, [f64; 2])]> + 'a {
    s.ads
        .chunks(width)
        .filter(move |w| w.len() == width && w.iter().all(|(k, _)| keep(*k)))
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    sum / n.max(1) as f64
}

/// Pull-phase tension ratios over lengths and angles.
fn tension_samples(
    kind: EndoscopeKind,
    tool: Tool,
    lookup: &[LookupTable; 2],
    ads: AdsParams,
    seed: u64,
) -> Vec<TensionSample> {
    let mut samples = vec![];
    for (i, &length_m) in LENGTHS_M.iter().enumerate() {
        for (j, &deg) in SWEEP_ANGLES_DEG.iter().enumerate() {
            let e = Endoscope::nominal(kind, tool).with_length(length_m);
            let ramp = |t: f64| 12e-3 * (t / 3.0).min(1.0);
            let s = sweep(e, deg, ads, seed + (i * 10 + j) as u64, ramp, 3.0);
            // Full sliding in the second half of the ramp.
            for w in windows(&s, 10, |k| k > 1500 && k < 3000) {
                for dof in 0..2 {
                    samples.push(TensionSample {
                        length_m,
                        phi_l_rad: deg.to_radians(),
                        t_in_n: mean(w.iter().map(|(k, _)| s.t_in_n[*k][dof])),
                        t_out_n: mean(w.iter().map(|(_, th)| lookup[dof].t_out_n(th[dof]))),
                    });
                }
            }
        }
    }
    samples
}

/// Elongation in full sliding, pulling and releasing, at the type's length.
fn elongation_samples(
    kind: EndoscopeKind,
    tool: Tool,
    lookup: &[LookupTable; 2],
    capstan: &CapstanModel,
    ads: AdsParams,
    seed: u64,
) -> [Vec<ElongationSample>; 2] {
    let mut out = [vec![], vec![]];
    for (j, deg) in [90.0_f64, 180.0].into_iter().enumerate() {
        let e = Endoscope::nominal(kind, tool);
        // 0 -> 11 mm in 3 s, back to 1 mm in 3 s.
        let triangle = |t: f64| {
            if t < 3.0 {
                11e-3 * t / 3.0
            } else {
                11e-3 - 10e-3 * (t - 3.0) / 3.0
            }
        };
        let s = sweep(e, deg, ads, seed + 100 + j as u64, triangle, 6.0);
        let x = capstan.mu * capstan.effective_angle_rad(deg.to_radians());
        for (direction, range) in [
            (Direction::Pull, 1500..3000),
            (Direction::Release, 4500..6000),
        ] {
            for w in windows(&s, 10, |k| range.contains(&k)) {
                for dof in 0..2 {
                    let chi_out = mean(w.iter().map(|(_, th)| lookup[dof].chi_out_m(th[dof])));
                    out[dof].push(ElongationSample {
                        direction,
                        friction_exponent: x,
                        t_out_n: mean(w.iter().map(|(_, th)| lookup[dof].t_out_n(th[dof]))),
                        elongation_m: mean(w.iter().map(|(k, _)| s.chi_in_m[*k][dof])) - chi_out,
                    });
                }
            }
        }
    }
    out
}

/// The excitation of the hysteresis sweeps: a random smooth input over the
/// working stroke.
fn excitation(seed: u64) -> RandomSmoothReference {
    let shape = ReferenceShape {
        min_m: 1.5e-3,
        max_m: 10e-3,
        min_segment_s: 0.8,
        max_segment_s: 2.0,
        min_step_m: 2e-3,
    };
    RandomSmoothReference::new(shape, 40.0, seed)
}

const HYSTERESIS_SWEEP_S: f64 = 30.0;

/// Seed of the hysteresis excitation: the same sweep at every
/// configuration, so parameters identified at different `Phi_L` differ by
/// the configuration, not by the motion.
const EXCITATION_SEED: u64 = 0x5eeb;

/// Identifies (2)-(3) at one configuration, per DOF.
fn identify_hysteresis(
    kind: EndoscopeKind,
    tool: Tool,
    phi_l_deg: f64,
    lookup: &[LookupTable; 2],
    ads: AdsParams,
    seed: u64,
) -> Result<[models::HysteresisParams; 2], CalibrationError> {
    let input = excitation(EXCITATION_SEED);
    let s = sweep(
        Endoscope::nominal(kind, tool),
        phi_l_deg,
        ads,
        seed,
        |t| input.at(t).0,
        HYSTERESIS_SWEEP_S,
    );
    let fit = |dof: usize| {
        let chi_in: Vec<f64> = s.ads.iter().map(|(k, _)| s.chi_in_m[*k][dof]).collect();
        let chi_out: Vec<f64> = s
            .ads
            .iter()
            .map(|(_, th)| lookup[dof].chi_out_m(th[dof]))
            .collect();
        identify::fit_hysteresis(&chi_in, &chi_out, 200).map(|f| f.params)
    };
    Ok([fit(0)?, fit(1)?])
}

/// Runs the whole protocol for one endoscope type and tool, on the batch-mean
/// endoscope (the paper's "modified gastroscope / colonoscope").
pub fn calibrate(
    kind: EndoscopeKind,
    tool: Tool,
    feedforward_phi_l_deg: f64,
    adaptive_phi_l_deg: f64,
    ads: AdsParams,
    seed: u64,
) -> Result<Calibration, CalibrationError> {
    let lookup = record_lookup(kind, tool, ads, seed)?;
    let fit = identify::fit_capstan(&tension_samples(kind, tool, &lookup, ads, seed + 1))?;
    let length_m = kind.length_m();
    let first_guess = CapstanModel {
        mu: fit.mu,
        penalty: fit.penalty,
        length_m,
        ea_n: 1.0,
        t0_n: 1.0,
        k_distal_n_per_m: 1.0,
    };
    let elongation = elongation_samples(kind, tool, &lookup, &first_guess, ads, seed + 2);
    let ff = identify_hysteresis(kind, tool, feedforward_phi_l_deg, &lookup, ads, seed + 3)?;
    let ad = identify_hysteresis(kind, tool, adaptive_phi_l_deg, &lookup, ads, seed + 4)?;
    let dof = |d: usize| -> Result<DofCalibration, CalibrationError> {
        let (ea_n, t0_n) = identify::fit_compliance(length_m, &elongation[d])?;
        let capstan = CapstanModel {
            ea_n,
            t0_n,
            k_distal_n_per_m: distal_stiffness(&lookup[d]),
            ..first_guess
        };
        Ok(DofCalibration {
            capstan,
            lookup: lookup[d].clone(),
            feedforward: ff[d],
            adaptive_start: ad[d],
        })
    };
    Ok(Calibration {
        dofs: [dof(0)?, dof(1)?],
        feedforward_phi_l_rad: feedforward_phi_l_deg.to_radians(),
        adaptive_phi_l_rad: adaptive_phi_l_deg.to_radians(),
    })
}

/// Slope of `T_out` over `chi_out` in the lookup table (least squares).
fn distal_stiffness(t: &LookupTable) -> f64 {
    identify::fit_line(&t.chi_out_m, &t.t_out_n).map_or(f64::NAN, |(_, slope)| slope)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calibration_recovers_the_plant_physics() {
        let cal = calibrate(
            EndoscopeKind::Gastroscope,
            Tool::BiopsyForceps,
            160.0,
            180.0,
            AdsParams::default(),
            11,
        )
        .unwrap();
        let truth = Endoscope::nominal(EndoscopeKind::Gastroscope, Tool::BiopsyForceps).dofs[0];
        let c = cal.dofs[0].capstan;
        assert!(
            (c.mu / truth.chain.mu - 1.0).abs() < 0.1,
            "mu {} vs {}",
            c.mu,
            truth.chain.mu
        );
        assert!(
            (c.k_distal_n_per_m / truth.chain.k_distal_n_per_m - 1.0).abs() < 0.05,
            "k {}",
            c.k_distal_n_per_m
        );
        assert!(
            (c.ea_n / truth.chain.ea_n - 1.0).abs() < 0.25,
            "EA {} vs {}",
            c.ea_n,
            truth.chain.ea_n
        );
        // The gap identified at 180 deg is wider than at 160 deg.
        assert!(cal.dofs[0].adaptive_start.half_gap_m() > cal.dofs[0].feedforward.half_gap_m());
    }
}
