//! The calibration protocol, run on the (simulated) rig exactly as on the
//! bench: a lookup table from a detached bending section, tension sweeps
//! over custom sheath lengths and angles for `mu` and `P(L)`, elongation for
//! `EA`, and hysteresis sweeps at the configurations the schemes need. Every
//! number the schemes use comes out of `models::identify` here.

use control::lookup::{LookupError, LookupTable};
use control::reference::{RandomSmoothReference, ReferenceShape};
use control::{Calibration, DofCalibration};
use models::identify::{self, ElongationSample, IdentifyError, TensionSample};
use models::servo::{self, ServoModel, ServoSample, StepRecord};
use models::{CapstanModel, Direction};
use plant::{AdsParams, AxisSetpoint, ConfigSchedule, Endoscope, EndoscopeKind, Rig, Tool};

#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("calibration: {0}")]
    Identify(#[from] IdentifyError),
    #[error("calibration: {0}")]
    Lookup(#[from] LookupError),
    #[error("calibration: {0}")]
    Bench(String),
}

const DT_S: f64 = 1e-3;
/// Sheath lengths of the custom endoscopes (the paper's Fig. 9).
const LENGTHS_M: [f64; 5] = [0.04, 0.25, 0.5, 0.75, 1.0];
/// Configurations of the tension sweeps.
const SWEEP_ANGLES_DEG: [f64; 4] = [48.0, 90.0, 180.0, 450.0];

/// One sweep's set-up: which endoscope, cut to which sheath length, laid
/// out at which fixed configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepSetup {
    pub kind: EndoscopeKind,
    pub tool: Tool,
    pub length_m: f64,
    pub phi_l_deg: f64,
    pub seed: u64,
}

/// One board cycle of a sweep: the motors' side and the bench's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepStep {
    /// Since the sweep's start.
    pub time_s: f64,
    pub chi_in_m: [f64; 2],
    pub t_in_n: [f64; 2],
    pub bench: plant::BenchReading,
}

/// What a sweep recorded: every board cycle, and every ADS sample with the
/// cycle it was taken in.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Sweep {
    pub steps: Vec<SweepStep>,
    pub ads: Vec<(usize, [f64; 2])>,
}

/// Where the protocol's sweeps run: the in-process plant ([`OfflineBench`])
/// or the live rig through its processes (`capstan calibrate --live`).
pub trait Bench {
    /// Drives both axes' proximal positions along `setpoint_m(t)` for
    /// `duration_s` on the endoscope of `setup`, recording the sweep.
    fn sweep(
        &mut self,
        setup: &SweepSetup,
        setpoint_m: &dyn Fn(f64) -> f64,
        duration_s: f64,
    ) -> Result<Sweep, CalibrationError>;
}

/// The protocol on the in-process plant, its ADS the measurement model.
#[derive(Debug, Clone, Copy)]
pub struct OfflineBench {
    pub ads: AdsParams,
}

impl Bench for OfflineBench {
    fn sweep(
        &mut self,
        setup: &SweepSetup,
        setpoint_m: &dyn Fn(f64) -> f64,
        duration_s: f64,
    ) -> Result<Sweep, CalibrationError> {
        let endoscope = Endoscope::nominal(setup.kind, setup.tool).with_length(setup.length_m);
        let schedule = ConfigSchedule::constant(setup.phi_l_deg);
        let mut rig = Rig::new(endoscope, schedule, self.ads, setup.seed);
        let n = (duration_s / DT_S) as usize;
        let mut s = Sweep {
            steps: Vec::with_capacity(n),
            ads: Vec::new(),
        };
        for k in 0..n {
            let time_s = k as f64 * DT_S;
            let command = AxisSetpoint {
                position_m: setpoint_m(time_s),
                tension_ff_n: 0.0,
            };
            let out = rig.step([command; 2], DT_S);
            s.steps.push(SweepStep {
                time_s,
                chi_in_m: out.board.axes.map(|a| a.chi_in_m()),
                t_in_n: out.board.axes.map(|a| a.t_in_n()),
                bench: rig.bench_reading(),
            });
            if let Some(a) = out.ads {
                let index = ((a.sample_time_s / DT_S).round() as usize)
                    .saturating_sub(1)
                    .min(k);
                s.ads.push((index, a.theta_rad));
            }
        }
        Ok(s)
    }
}

/// The bench with the bending section detached: 4 cm of sheath, straight.
fn detached_section(kind: EndoscopeKind, tool: Tool, seed: u64) -> SweepSetup {
    SweepSetup {
        kind,
        tool,
        length_m: 0.04,
        phi_l_deg: 0.0,
        seed,
    }
}

/// Slow up-and-down sweep of a detached bending section: theta against the
/// bench's displacement and tension, binned into a table.
fn record_lookup(
    bench: &mut dyn Bench,
    kind: EndoscopeKind,
    tool: Tool,
    seed: u64,
) -> Result<[LookupTable; 2], CalibrationError> {
    let setup = detached_section(kind, tool, seed);
    let triangle = |t: f64| 12e-3 * (1.0 - (t / 5.0 - 1.0).abs());
    let s = bench.sweep(&setup, &triangle, 10.0)?;
    let table = |dof: usize| {
        const BINS: usize = 48;
        // The sweep bends past 180 deg, where the live ADS's angle wraps to
        // -180: taken as read, those rows put 11 mm at -176 deg, first in
        // the table, and a tip bent a little read 0.5 mm off between them
        // and the first true row.
        let thetas = unwrapped(s.ads.iter().map(|(_, theta)| theta[dof]));
        let rows: Vec<(f64, f64, f64)> = s
            .ads
            .iter()
            .zip(thetas)
            .map(|(&(k, _), theta)| {
                let b = s.steps[k].bench;
                (theta, b.chi_out_m[dof], b.t_out_n[dof])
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

/// The set-point steps of the servo sweep: up and down between these, each
/// moved at the command guard's slew limit (as every command is) and held.
const SERVO_STEP_LOW_M: f64 = 2e-3;
const SERVO_STEP_HIGH_M: f64 = 5e-3;
const SERVO_STEPS: usize = 4;
const SERVO_HOLD_S: f64 = 0.5;
/// Time to reach the first step's start from wherever the motor is, and to
/// come to rest there.
const SERVO_LEAD_IN_S: f64 = 0.6;
/// Of the rest before each step, what its record keeps.
const SERVO_REST_BEFORE_S: f64 = 0.05;

/// Steps of the proximal position on the detached bending section (the
/// lightest load the bench has): each axis's servo fitted to them.
fn servo_models(
    bench: &mut dyn Bench,
    kind: EndoscopeKind,
    tool: Tool,
    seed: u64,
) -> Result<[ServoModel; 2], CalibrationError> {
    let setup = detached_section(kind, tool, seed);
    let step_m = SERVO_STEP_HIGH_M - SERVO_STEP_LOW_M;
    let move_s = step_m / guard::MAX_SPEED_M_PER_S;
    let period_s = move_s + SERVO_HOLD_S;
    let setpoint = |t: f64| {
        let since = t - SERVO_LEAD_IN_S;
        if since < 0.0 {
            return SERVO_STEP_LOW_M;
        }
        let n = (since / period_s) as usize;
        let moved = ((since - n as f64 * period_s) / move_s).min(1.0) * step_m;
        if n.is_multiple_of(2) {
            SERVO_STEP_LOW_M + moved
        } else {
            SERVO_STEP_HIGH_M - moved
        }
    };
    let duration_s = SERVO_LEAD_IN_S + SERVO_STEPS as f64 * period_s;
    let s = bench.sweep(&setup, &setpoint, duration_s)?;
    let axis = |dof: usize| -> Result<ServoModel, CalibrationError> {
        let records: Vec<StepRecord> = (0..SERVO_STEPS)
            .map(|n| {
                let starts_s = SERVO_LEAD_IN_S + n as f64 * period_s;
                let window = (starts_s - SERVO_REST_BEFORE_S)..(starts_s + period_s);
                let samples = s
                    .steps
                    .iter()
                    .filter(|st| window.contains(&st.time_s))
                    .map(|st| ServoSample {
                        time_s: st.time_s,
                        setpoint_m: setpoint(st.time_s),
                        position_m: st.chi_in_m[dof],
                    })
                    .collect();
                StepRecord { samples }
            })
            .collect();
        Ok(servo::fit_servo(&records)?)
    };
    Ok([axis(0)?, axis(1)?])
}

/// A sequence of angles made continuous: each step taken the short way round.
fn unwrapped(angles: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut out: Vec<f64> = vec![];
    for a in angles {
        out.push(out.last().map_or(a, |&last| ads::nearest_turn_rad(a, last)));
    }
    out
}

/// Consecutive windows of `width` ADS samples, all taken at sweep times
/// within `keep`.
fn windows<'a>(
    s: &'a Sweep,
    width: usize,
    keep: impl Fn(f64) -> bool + 'a,
) -> impl Iterator<Item = &'a [(usize, [f64; 2])]> + 'a {
    s.ads
        .chunks(width)
        .filter(move |w| w.len() == width && w.iter().all(|(k, _)| keep(s.steps[*k].time_s)))
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    sum / n.max(1) as f64
}

/// Pull-phase tension ratios over lengths and angles.
fn tension_samples(
    bench: &mut dyn Bench,
    kind: EndoscopeKind,
    tool: Tool,
    lookup: &[LookupTable; 2],
    seed: u64,
) -> Result<Vec<TensionSample>, CalibrationError> {
    let mut samples = vec![];
    for (i, &length_m) in LENGTHS_M.iter().enumerate() {
        for (j, &deg) in SWEEP_ANGLES_DEG.iter().enumerate() {
            let setup = SweepSetup {
                kind,
                tool,
                length_m,
                phi_l_deg: deg,
                seed: seed + (i * 10 + j) as u64,
            };
            let ramp = |t: f64| 12e-3 * (t / 3.0).min(1.0);
            let s = bench.sweep(&setup, &ramp, 3.0)?;
            // Full sliding in the second half of the ramp.
            for w in windows(&s, 10, |t| t > 1.5 && t < 3.0) {
                for dof in 0..2 {
                    samples.push(TensionSample {
                        length_m,
                        phi_l_rad: deg.to_radians(),
                        t_in_n: mean(w.iter().map(|(k, _)| s.steps[*k].t_in_n[dof])),
                        t_out_n: mean(w.iter().map(|(_, th)| lookup[dof].t_out_n(th[dof]))),
                    });
                }
            }
        }
    }
    Ok(samples)
}

/// Elongation in full sliding, pulling and releasing, at the type's length.
fn elongation_samples(
    bench: &mut dyn Bench,
    (kind, tool): (EndoscopeKind, Tool),
    lookup: &[LookupTable; 2],
    capstan: &CapstanModel,
    seed: u64,
) -> Result<[Vec<ElongationSample>; 2], CalibrationError> {
    let mut out = [vec![], vec![]];
    for (j, deg) in [90.0_f64, 180.0].into_iter().enumerate() {
        let setup = SweepSetup {
            kind,
            tool,
            length_m: kind.length_m(),
            phi_l_deg: deg,
            seed: seed + 100 + j as u64,
        };
        // 0 -> 11 mm in 3 s, back to 1 mm in 3 s.
        let triangle = |t: f64| {
            if t < 3.0 {
                11e-3 * t / 3.0
            } else {
                11e-3 - 10e-3 * (t - 3.0) / 3.0
            }
        };
        let s = bench.sweep(&setup, &triangle, 6.0)?;
        let x = capstan.mu * capstan.effective_angle_rad(deg.to_radians());
        for (direction, range) in [(Direction::Pull, 1.5..3.0), (Direction::Release, 4.5..6.0)] {
            for w in windows(&s, 10, |t| range.contains(&t)) {
                for dof in 0..2 {
                    let chi_out = mean(w.iter().map(|(_, th)| lookup[dof].chi_out_m(th[dof])));
                    out[dof].push(ElongationSample {
                        direction,
                        friction_exponent: x,
                        t_out_n: mean(w.iter().map(|(_, th)| lookup[dof].t_out_n(th[dof]))),
                        elongation_m: mean(w.iter().map(|(k, _)| s.steps[*k].chi_in_m[dof]))
                            - chi_out,
                    });
                }
            }
        }
    }
    Ok(out)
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
    bench: &mut dyn Bench,
    (kind, tool): (EndoscopeKind, Tool),
    phi_l_deg: f64,
    lookup: &[LookupTable; 2],
    seed: u64,
) -> Result<[models::HysteresisParams; 2], CalibrationError> {
    let input = excitation(EXCITATION_SEED);
    let setup = SweepSetup {
        kind,
        tool,
        length_m: kind.length_m(),
        phi_l_deg,
        seed,
    };
    let s = bench.sweep(&setup, &|t| input.at(t).0, HYSTERESIS_SWEEP_S)?;
    let fit = |dof: usize| {
        let chi_in: Vec<f64> = s
            .ads
            .iter()
            .map(|(k, _)| s.steps[*k].chi_in_m[dof])
            .collect();
        let chi_out: Vec<f64> = s
            .ads
            .iter()
            .map(|(_, th)| lookup[dof].chi_out_m(th[dof]))
            .collect();
        identify::fit_hysteresis(&chi_in, &chi_out, 200).map(|f| f.params)
    };
    Ok([fit(0)?, fit(1)?])
}

/// The protocol on the in-process plant (see [`calibrate_on`]).
pub fn calibrate(
    kind: EndoscopeKind,
    tool: Tool,
    feedforward_phi_l_deg: f64,
    adaptive_phi_l_deg: f64,
    ads: AdsParams,
    seed: u64,
) -> Result<Calibration, CalibrationError> {
    let protocol = Protocol {
        kind,
        tool,
        feedforward_phi_l_deg,
        adaptive_phi_l_deg,
        seed,
    };
    calibrate_on(&mut OfflineBench { ads }, &protocol)
}

/// What the protocol calibrates: one endoscope type and tool, the
/// batch-mean endoscope (the paper's "modified gastroscope / colonoscope"),
/// with hysteresis identified at the two configurations the schemes need.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Protocol {
    pub kind: EndoscopeKind,
    pub tool: Tool,
    pub feedforward_phi_l_deg: f64,
    pub adaptive_phi_l_deg: f64,
    pub seed: u64,
}

/// The sweeps [`calibrate_on`] runs, in order, for a progress report.
pub const SWEEPS: usize = 1 + 1 + LENGTHS_M.len() * SWEEP_ANGLES_DEG.len() + 2 + 2;

/// Runs the whole protocol on `bench`.
pub fn calibrate_on(bench: &mut dyn Bench, p: &Protocol) -> Result<Calibration, CalibrationError> {
    let (kind, tool, seed) = (p.kind, p.tool, p.seed);
    let lookup = record_lookup(bench, kind, tool, seed)?;
    let servo = servo_models(bench, kind, tool, seed + 300)?;
    let fit = identify::fit_capstan(&tension_samples(bench, kind, tool, &lookup, seed + 1)?)?;
    let length_m = kind.length_m();
    let first_guess = CapstanModel {
        mu: fit.mu,
        penalty: fit.penalty,
        length_m,
        ea_n: 1.0,
        t0_n: 1.0,
        k_distal_n_per_m: 1.0,
    };
    let elongation = elongation_samples(bench, (kind, tool), &lookup, &first_guess, seed + 2)?;
    let ff = identify_hysteresis(
        bench,
        (kind, tool),
        p.feedforward_phi_l_deg,
        &lookup,
        seed + 3,
    )?;
    let ad = identify_hysteresis(bench, (kind, tool), p.adaptive_phi_l_deg, &lookup, seed + 4)?;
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
            servo: servo[d],
        })
    };
    Ok(Calibration {
        dofs: [dof(0)?, dof(1)?],
        feedforward_phi_l_rad: p.feedforward_phi_l_deg.to_radians(),
        adaptive_phi_l_rad: p.adaptive_phi_l_deg.to_radians(),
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
    fn angles_past_half_a_turn_are_unwrapped() {
        let angles = unwrapped([3.0, -3.1, -2.9, 3.1, 0.5].into_iter());
        let turn = std::f64::consts::TAU;
        let expected = [3.0, turn - 3.1, turn - 2.9, 3.1, 0.5];
        for (a, e) in angles.iter().zip(expected) {
            assert!((a - e).abs() < 1e-12, "{angles:?}");
        }
    }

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
        // The board servo, as the lightly loaded bench sees it.
        let board = plant::motor::ServoParams::default();
        for dof in &cal.dofs {
            let s = dof.servo;
            assert!((s.natural_hz / board.natural_hz - 1.0).abs() < 0.1, "{s:?}");
            assert!((s.damping / board.damping - 1.0).abs() < 0.1, "{s:?}");
            assert!(s.delay_s.abs() < 2e-3, "{s:?}");
        }
    }
}
