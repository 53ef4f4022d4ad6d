//! At rest, every scheme keeps the tendon where the reference says: a
//! reference held at one point (0 mm, where the distal integral and an
//! unexcited adaptive law have nothing real to learn from) for 30 s
//! through two configuration changes, with the ADS's noise throughout.

use control::{Reference, Scheme};
use eval::experiment::calibration_for;
use eval::run::{run_with_reference, RigLoop};
use eval::RigScenario;
use eval::Scenario;

#[test]
fn every_scheme_holds_a_resting_reference_without_winding_up() {
    let mut scenario = Scenario::paper();
    scenario.duration_s = 30.0;
    scenario.configuration.changes = [(10.0, 90.0), (20.0, 180.0)]
        .map(|(at_s, to_phi_l_deg)| eval::scenario::Change { at_s, to_phi_l_deg })
        .to_vec();
    let cal = calibration_for(&scenario).unwrap();
    let gains = eval::tune::shipped_gains().unwrap();
    let schemes = control::Schemes { cal, gains };
    for rest_mm in [0.0, 4.0] {
        for scheme in Scheme::ALL {
            let c = schemes.build(scheme);
            let rest = Reference {
                chi_ref_m: [rest_mm * 1e-3; 2],
                chi_ref_rate_m_per_s: [0.0; 2],
            };
            let trace =
                run_with_reference(&scenario, scenario.endoscope(), &schemes, c, 3, |_| rest);
            let late = trace.time_s.iter().position(|&t| t > 5.0).unwrap();
            let worst_in_mm = trace.chi_in_m[late..]
                .iter()
                .flatten()
                .fold(0.0f64, |w, x| w.max((x * 1e3 - rest_mm).abs()));
            let worst_out_mm = trace.chi_out_m[late..]
                .iter()
                .flatten()
                .fold(0.0f64, |w, x| w.max((x * 1e3 - rest_mm).abs()));
            eprintln!("{scheme} at {rest_mm} mm: input within {worst_in_mm:.2} mm, tip within {worst_out_mm:.2} mm");
            // The input sits a dead zone's width off the tip at most (5.5 mm
            // at 450 deg); a wound-up law walks to the stroke (20 mm).
            assert!(
                worst_in_mm < 6.0,
                "{scheme} at {rest_mm} mm: input {worst_in_mm} mm off"
            );
            if scheme.needs_shape() {
                // The schemes that see the tip hold it.
                assert!(
                    worst_out_mm < 1.5,
                    "{scheme} at {rest_mm} mm: tip {worst_out_mm} mm off"
                );
            }
        }
    }
}

/// Between two live runs the reference returns to 0 mm and rests, and the
/// next scheme takes over there from the last one. Feedback leaves the tip
/// on the release branch, a backlash above the reference; a scheme that
/// sees the tip must bring it down before time 0, whichever side of the
/// dead zone it found the tendon on, and feedforward, blind to the tip,
/// must start its inverse on that branch (from the tendon's travel).
#[test]
fn a_scheme_switched_in_at_rest_brings_the_tip_to_the_reference() {
    let scenario = Scenario::paper();
    let cal = calibration_for(&scenario).unwrap();
    let gains = eval::tune::shipped_gains().unwrap();
    // Up to 5 mm and back to rest at 0 mm by 3 s.
    let reference = |t: f64| {
        let (x, rate) = if t < 3.0 {
            let w = std::f64::consts::PI / 3.0;
            (5e-3 * (w * t).sin().powi(2), 5e-3 * w * (2.0 * w * t).sin())
        } else {
            (0.0, 0.0)
        };
        Reference {
            chi_ref_m: [x; 2],
            chi_ref_rate_m_per_s: [rate; 2],
        }
    };
    for (from, to) in [
        (Scheme::Feedback, Scheme::Mixed),
        (Scheme::Feedback, Scheme::Adaptive),
        (Scheme::Feedback, Scheme::Feedforward),
        (Scheme::Feedforward, Scheme::Mixed),
    ] {
        let schemes = control::Schemes {
            cal: cal.clone(),
            gains,
        };
        let mut rig = RigLoop::new(
            &scenario,
            scenario.endoscope(),
            4,
            0.0,
            &schemes,
            schemes.build(from),
        );
        let mut tip_at_switch_mm = 0.0;
        let mut worst_late_mm = 0.0f64;
        for k in 0..8000 {
            if k == 5000 {
                rig.switch_to(to);
            }
            let (out, _) = rig.step(reference);
            if k == 5000 {
                assert_eq!(rig.scheme(), to, "{from} -> {to}: {:?}", rig.switch_reply());
            }
            let tip_mm = out.truth.chi_out_m[0]
                .abs()
                .max(out.truth.chi_out_m[1].abs())
                * 1e3;
            if k == 5000 {
                tip_at_switch_mm = tip_mm;
            }
            // 1.75 s after the switch: a live run's time 0.
            if k >= 6750 {
                worst_late_mm = worst_late_mm.max(tip_mm);
            }
        }
        eprintln!(
            "{from} -> {to} at rest: tip {tip_at_switch_mm:.2} mm off at the switch, \
             within {worst_late_mm:.3} mm from 1.75 s on"
        );
        // Mixed inverts the static model at the measured configuration;
        // adaptive crosses the dead zone at rest at its rest speed (the
        // ADS's delay), so at 1.75 s it may still be on the way; a
        // feedforward inverse started at the loop's centre holds the tip
        // where feedback left it.
        let bound_mm = match to {
            Scheme::Mixed => 0.15,
            _ => 0.5 * tip_at_switch_mm,
        };
        assert!(
            worst_late_mm < bound_mm,
            "{from} -> {to} at rest: tip {worst_late_mm} mm off 1.75 s after the switch \
             ({tip_at_switch_mm} mm at it)"
        );
    }
}
