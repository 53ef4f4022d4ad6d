//! Hot swap: any scheme takes over from any other at a cycle boundary
//! without a bump at the tip, and then tracks as well as it does alone,
//! with the fused modules and behind the slower measurement model (60 ms
//! delay). Both are judged on the truth against runs without a switch on
//! the same reference and seed: the command is slew-limited, so a kick
//! shows at the tip, not as a step in the set-point.

use control::{Reference, Scheme};
use eval::experiment::calibration_for;
use eval::run::RigLoop;
use eval::scenario::Sensing;
use eval::RigScenario;
use eval::Scenario;

/// Cycles before the switch, and after it.
const CYCLES: usize = 3000;
/// How far the take-over's fade moves the set-point from the replaced
/// command at most (`position_loop`'s `FADE_MAX_SPEED_M_PER_S`).
const FADE_MAX_SPEED_M_PER_S: f64 = 0.02;
/// The window after a switch in which the tip may leave the replaced
/// scheme's path only as fast as the fade moves the set-point.
const BUMP_WINDOW_CYCLES: usize = 50;
/// What the servo and the noise add to that (seen up to 0.13 mm in the
/// first 20 ms, before the fade has moved anything).
const BUMP_MARGIN_MM: f64 = 0.15;

/// The tip and its reference, per cycle.
struct Run {
    tip_m: Vec<[f64; 2]>,
    reference_m: Vec<[f64; 2]>,
}

#[test]
fn every_switch_is_bumpless() {
    for sensing in [Sensing::Imu, Sensing::Model] {
        let mut scenario = Scenario::paper();
        scenario.ads.sensing = sensing;
        switches_are_bumpless(&scenario);
    }
}

fn run(scenario: &Scenario, schemes: &control::Schemes, from: Scheme, to: Option<Scheme>) -> Run {
    let refs = scenario.references(5);
    let reference = |t: f64| {
        let r = refs.each_ref().map(|r| r.at(t));
        Reference {
            chi_ref_m: r.map(|x| x.0),
            chi_ref_rate_m_per_s: r.map(|x| x.1),
        }
    };
    let mut rig = RigLoop::new(
        scenario,
        scenario.endoscope(),
        5,
        0.0,
        schemes,
        schemes.build(from),
    );
    let mut out = Run {
        tip_m: vec![],
        reference_m: vec![],
    };
    for k in 0..2 * CYCLES {
        if k == CYCLES {
            if let Some(to) = to {
                rig.switch_to(to);
            }
        }
        let (o, r) = rig.step(reference);
        if k == CYCLES {
            if let Some(to) = to {
                assert_eq!(rig.scheme(), to, "{from} -> {to}: {:?}", rig.switch_reply());
            }
        }
        out.tip_m.push(o.truth.chi_out_m);
        out.reference_m.push(r.chi_ref_m);
    }
    out
}

fn switches_are_bumpless(scenario: &Scenario) {
    let sensing = scenario.ads.sensing;
    let schemes = control::Schemes {
        cal: calibration_for(scenario).unwrap(),
        gains: eval::tune::shipped_gains().unwrap(),
    };
    let dt = scenario.control_period_s;
    let alone: Vec<Run> = Scheme::ALL
        .iter()
        .map(|&s| run(scenario, &schemes, s, None))
        .collect();
    for (i, from) in Scheme::ALL.into_iter().enumerate() {
        for (j, to) in Scheme::ALL.into_iter().enumerate().filter(|&(j, _)| j != i) {
            let switched = run(scenario, &schemes, from, Some(to));
            // No bump: the tip leaves the path it had without the switch no
            // faster than the fade lets the set-point go.
            let window = CYCLES..CYCLES + BUMP_WINDOW_CYCLES;
            let left_mm = departure_mm(&switched.tip_m, &alone[i].tip_m, window);
            let allowed_mm =
                FADE_MAX_SPEED_M_PER_S * BUMP_WINDOW_CYCLES as f64 * dt * 1e3 + BUMP_MARGIN_MM;
            assert!(
                left_mm < allowed_mm,
                "{sensing:?}: {from} -> {to}: the tip left its path by {left_mm} mm in {} ms",
                BUMP_WINDOW_CYCLES as f64 * dt * 1e3
            );
            // Then it tracks as well as the new scheme does alone: two
            // seconds on, within twice its own RMS on the same stretch
            // (seen up to 1.6 times, adaptive after feedback).
            let settled = CYCLES + 2000..2 * CYCLES;
            let (after, own) = (
                rms_mm(&switched, settled.clone()),
                rms_mm(&alone[j], settled),
            );
            assert!(
                after < 2.0 * own + 0.01,
                "{sensing:?}: {from} -> {to}: distal RMS {after} mm after the switch, {own} alone"
            );
        }
    }
}

/// The largest distance (mm) of either DOF between two tip paths over `cycles`.
fn departure_mm(a: &[[f64; 2]], b: &[[f64; 2]], cycles: std::ops::Range<usize>) -> f64 {
    cycles
        .flat_map(|k| (0..2).map(move |d| (a[k][d] - b[k][d]).abs() * 1e3))
        .fold(0.0, f64::max)
}

/// The RMS tip error (mm) of both DOFs over `cycles`.
fn rms_mm(run: &Run, cycles: std::ops::Range<usize>) -> f64 {
    let n = cycles.len() as f64 * 2.0;
    let sum: f64 = cycles
        .flat_map(|k| {
            (0..2).map(move |d| ((run.reference_m[k][d] - run.tip_m[k][d]) * 1e3).powi(2))
        })
        .sum();
    (sum / n).sqrt()
}
