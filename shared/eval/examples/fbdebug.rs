use control::{Gains, Reference, Scheme};
use eval::experiment::calibration_for;
use eval::run::{endoscope_of, run_with_reference};
use eval::Scenario;
fn main() {
    let mut s = Scenario::paper();
    s.duration_s = 20.0;
    s.configuration.initial_phi_l_deg = 160.0;
    s.configuration.changes.clear();
    let cal = calibration_for(&s).unwrap();
    for g in [Gains::untuned(), eval::tune::shipped_gains().unwrap()] {
        let mut c = control::build(Scheme::Feedback, &cal, &g, s.control_period_s);
        let t = run_with_reference(&s, endoscope_of(&s), c.as_mut(), 3, |t| {
            let w = std::f64::consts::TAU * 0.2;
            let x = 4e-3 - 2.5e-3 * (w * t).cos();
            Reference {
                chi_ref_m: [x, x],
                chi_ref_rate_m_per_s: [2.5e-3 * w * (w * t).sin(); 2],
            }
        });
        for i in (5000..20000).step_by(500) {
            print!(
                "{:.2}/{:.2} ",
                t.chi_ref_m[i][0] * 1e3,
                t.chi_in_m[i][0] * 1e3
            );
        }
        println!();
    }
}
