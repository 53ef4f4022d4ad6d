//! Every scheme tracks a slow sine on a fixed configuration, through the
//! real calibration protocol and the shipped gains.

use control::{Reference, Scheme};
use eval::experiment::calibration_for;
use eval::run::run_with_reference;
use eval::RigScenario;
use eval::Scenario;

fn fixed(phi_l_deg: f64) -> Scenario {
    let mut s = Scenario::paper();
    s.duration_s = 20.0;
    s.configuration.initial_phi_l_deg = phi_l_deg;
    s.configuration.changes.clear();
    s
}

fn sine(t: f64) -> Reference {
    let w = std::f64::consts::TAU * 0.2;
    let x = 4e-3 - 2.5e-3 * (w * t).cos();
    let v = 2.5e-3 * w * (w * t).sin();
    Reference {
        chi_ref_m: [x, x],
        chi_ref_rate_m_per_s: [v, v],
    }
}

/// RMS distal error and RMS proximal error after the first 5 s, in mm.
fn track(scheme: Scheme, phi_l_deg: f64) -> (f64, f64) {
    let s = fixed(phi_l_deg);
    let cal = calibration_for(&s).unwrap();
    let gains = eval::tune::shipped_gains().unwrap();
    let schemes = control::Schemes { cal, gains };
    let c = schemes.build(scheme);
    let t = run_with_reference(&s, s.endoscope(), &schemes, c, 3, sine);
    let rows: Vec<usize> = (0..t.time_s.len()).filter(|&i| t.time_s[i] > 5.0).collect();
    let rms = |f: &dyn Fn(usize) -> f64| {
        (rows.iter().map(|&i| f(i).powi(2)).sum::<f64>() / rows.len() as f64).sqrt() * 1e3
    };
    (
        rms(&|i| t.chi_ref_m[i][0] - t.chi_out_m[i][0]),
        rms(&|i| t.chi_ref_m[i][0] - t.chi_in_m[i][0]),
    )
}

#[test]
fn feedback_tracks_the_proximal_end_but_not_the_tip() {
    let (distal, proximal) = track(Scheme::Feedback, 160.0);
    assert!(proximal < 0.2, "proximal RMS {proximal} mm");
    // It assumes chi_out = chi_in: the sheath's elongation and backlash remain.
    assert!(distal > 0.5 && distal < 4.0, "distal RMS {distal} mm");
}

#[test]
fn model_based_schemes_track_the_tip() {
    let (feedback, _) = track(Scheme::Feedback, 160.0);
    // The (2)-(3) inverse alone leaves the model's structural error (it has
    // one slope for both branches; the sheath's branches differ).
    let (ff, _) = track(Scheme::Feedforward, 160.0);
    assert!(
        ff < 0.5 && ff < 0.5 * feedback,
        "feedforward: distal RMS {ff} mm, feedback {feedback} mm"
    );
    for phi in [160.0, 90.0] {
        for scheme in [Scheme::Adaptive, Scheme::Mixed] {
            let (distal, _) = track(scheme, phi);
            assert!(
                distal < 0.3,
                "{scheme}: distal RMS {distal} mm at {phi} deg"
            );
        }
    }
}
