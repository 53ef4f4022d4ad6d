//! At rest, every scheme keeps the tendon where the reference says: a
//! reference held at one point (0 mm, where the distal integral and an
//! unexcited adaptive law have nothing real to learn from) for 30 s
//! through two configuration changes, with the ADS's noise throughout.

use control::{Reference, Scheme};
use eval::experiment::calibration_for;
use eval::run::{endoscope_of, run_with_reference};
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
    for rest_mm in [0.0, 4.0] {
        for scheme in Scheme::ALL {
            let mut c = control::build(scheme, &cal, &gains, scenario.control_period_s);
            let rest = Reference {
                chi_ref_m: [rest_mm * 1e-3; 2],
                chi_ref_rate_m_per_s: [0.0; 2],
            };
            let trace =
                run_with_reference(&scenario, endoscope_of(&scenario), c.as_mut(), 3, |_| rest);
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
