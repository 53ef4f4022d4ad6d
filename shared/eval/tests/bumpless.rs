//! Hot swap: any scheme takes over from any other at a cycle boundary
//! without a jump in the command, and then tracks as it should, with the
//! fused modules and behind the slower measurement model (60 ms delay).

use control::{Reference, Scheme};
use eval::experiment::calibration_for;
use eval::run::RigLoop;
use eval::scenario::Sensing;
use eval::RigScenario;
use eval::Scenario;

#[test]
fn every_switch_is_bumpless() {
    for sensing in [Sensing::Imu, Sensing::Model] {
        let mut scenario = Scenario::paper();
        scenario.ads.sensing = sensing;
        switches_are_bumpless(&scenario);
    }
}

fn switches_are_bumpless(scenario: &Scenario) {
    let sensing = scenario.ads.sensing;
    let cal = calibration_for(scenario).unwrap();
    let gains = eval::tune::shipped_gains().unwrap();
    let dt = scenario.control_period_s;
    let refs = scenario.references(5);
    let reference = |t: f64| {
        let r = refs.each_ref().map(|r| r.at(t));
        Reference {
            chi_ref_m: r.map(|x| x.0),
            chi_ref_rate_m_per_s: r.map(|x| x.1),
        }
    };
    for from in Scheme::ALL {
        for to in Scheme::ALL.into_iter().filter(|&s| s != from) {
            let schemes = control::Schemes {
                cal: cal.clone(),
                gains,
            };
            let mut rig = RigLoop::new(
                scenario,
                scenario.endoscope(),
                5,
                0.0,
                &schemes,
                schemes.build(from),
            );
            for _ in 0..3000 {
                rig.step(reference);
            }
            let last = rig.command();
            rig.switch_to(to);
            let mut errors = vec![];
            let mut positions = vec![last.axes.map(|a| a.position_m)];
            for k in 0..3000 {
                let (out, r) = rig.step(reference);
                if k == 0 {
                    assert_eq!(
                        rig.scheme(),
                        to,
                        "{sensing:?}: {from} -> {to}: {:?}",
                        rig.switch_reply()
                    );
                }
                let cmd = rig.command();
                positions.push(cmd.axes.map(|a| a.position_m));
                if k == 0 {
                    for (a, b) in cmd.axes.iter().zip(&last.axes) {
                        assert!(
                            (a.position_m - b.position_m).abs() < 1e-9,
                            "{sensing:?}: {from} -> {to}: position jumped {a:?} vs {b:?}"
                        );
                        assert!(
                            (a.tension_ff_n - b.tension_ff_n).abs() < 0.2,
                            "{sensing:?}: {from} -> {to}: tension jumped {a:?} vs {b:?}"
                        );
                    }
                }
                if k >= 2000 {
                    errors.push(r.chi_ref_m[0] - out.truth.chi_out_m[0]);
                }
            }
            // No kick: a step beyond twice the slew limit that the next
            // step takes back (a lead term differentiating a jump, or a loop
            // chattering). Steps that stay are by design and the guard
            // slew-limits them: a dead-zone crossing at a reversal, a branch
            // switch, a model re-estimated from a new ADS sample.
            let bound_m = 2.0 * guard_slew_m(dt);
            for (k, w) in positions.windows(3).enumerate() {
                for (d, ((a, b), c)) in w[0].iter().zip(&w[1]).zip(&w[2]).enumerate() {
                    let (step, next) = (b - a, c - b);
                    assert!(
                        !(step.abs() > bound_m && (step + next).abs() < 0.5 * step.abs()),
                        "{sensing:?}: {from} -> {to}: a kick of {step} m and back at cycle {k}, DOF {d}"
                    );
                }
            }
            let rms_mm =
                (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt() * 1e3;
            let bound = if to == Scheme::Feedback { 3.0 } else { 0.6 };
            assert!(
                rms_mm < bound,
                "{sensing:?}: {from} -> {to}: distal RMS {rms_mm} mm after the switch"
            );
        }
    }
}

/// The command guard's slew limit per cycle (0.1 m/s, `guard::Limits`).
fn guard_slew_m(dt_s: f64) -> f64 {
    0.1 * dt_s
}
