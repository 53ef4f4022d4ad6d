//! How well the continuous model can describe the truth plant at all,
//! fitted to the plant's own truth (no sensor noise) at 160 deg. The
//! paper's (2), an exponential transition to the branch, leaves a structural
//! error because the sheath has a sharp capstan dead zone; the straight
//! transition (exponent 0) that identification may choose removes most of
//! it. docs/architecture.md quotes these figures.

use control::reference::{RandomSmoothReference, ReferenceShape};
use models::identify::{fit_hysteresis, fit_hysteresis_among};
use plant::{AdsParams, AxisSetpoint, ConfigSchedule, Endoscope, EndoscopeKind, Rig, Tool};

/// Proximal and distal truth of DOF 0 under a random smooth input, 100 Hz.
fn truth_sweep() -> (Vec<f64>, Vec<f64>) {
    let input = RandomSmoothReference::new(
        ReferenceShape {
            min_m: 1.5e-3,
            max_m: 10e-3,
            min_segment_s: 0.8,
            max_segment_s: 2.0,
            min_step_m: 2e-3,
        },
        40.0,
        11,
    );
    let endoscope = Endoscope::nominal(EndoscopeKind::Gastroscope, Tool::BiopsyForceps);
    let mut rig = Rig::new(
        endoscope,
        ConfigSchedule::constant(160.0),
        AdsParams::default(),
        1,
    );
    let (mut u, mut y) = (vec![], vec![]);
    for k in 0..30_000 {
        let cmd = AxisSetpoint {
            position_m: input.at(k as f64 * 1e-3).0,
            tension_ff_n: 0.0,
        };
        let out = rig.step([cmd; 2], 1e-3);
        if k % 10 == 0 {
            u.push(out.truth.chi_in_m[0]);
            y.push(out.truth.chi_out_m[0]);
        }
    }
    (u, y)
}

#[test]
fn a_sharp_transition_describes_the_plant_far_better_than_the_exponential() {
    let (u, y) = truth_sweep();
    let exponential = fit_hysteresis_among(&u, &y, 200, &[1.0]).unwrap();
    let chosen = fit_hysteresis(&u, &y, 200).unwrap();
    let (exp_mm, chosen_mm) = (exponential.rms_error_m * 1e3, chosen.rms_error_m * 1e3);
    eprintln!("exponential (2) on the plant at 160 deg: {exponential:?}, RMS {exp_mm:.3} mm");
    eprintln!("identified transition: {chosen:?}, RMS {chosen_mm:.3} mm");
    assert!((0.15..0.5).contains(&exp_mm), "exponential RMS {exp_mm} mm");
    assert!(
        chosen.params.transition_exponent <= 0.4,
        "a capstan dead zone ends in a corner: {chosen:?}"
    );
    assert!(chosen_mm < 0.3 * exp_mm, "chosen RMS {chosen_mm} mm");
}
