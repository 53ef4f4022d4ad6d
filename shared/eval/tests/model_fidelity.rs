//! How well the paper's continuous model (2)-(3) can describe the truth
//! plant at all: fitted to the plant's own truth (no sensor noise) at
//! 160 deg, it still leaves a structural error, because it has one slope
//! for both branches and an exponential transition where the sheath has a
//! sharp capstan dead zone. The README quotes this figure.

use control::reference::{RandomSmoothReference, ReferenceShape};
use plant::{AdsParams, AxisCommand, ConfigSchedule, Endoscope, EndoscopeKind, Rig, Tool};

#[test]
fn hysteresis_model_leaves_a_structural_error_on_the_plant() {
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
        let cmd = AxisCommand {
            position_m: input.at(k as f64 * 1e-3).0,
            tension_ff_n: 0.0,
        };
        let out = rig.step([cmd; 2], 1e-3);
        if k % 10 == 0 {
            u.push(out.truth.chi_in_m[0]);
            y.push(out.truth.chi_out_m[0]);
        }
    }
    let fit = models::identify::fit_hysteresis(&u, &y, 200).unwrap();
    let rms_mm = fit.rms_error_m * 1e3;
    eprintln!(
        "(2)-(3) on the plant at 160 deg: {:?}, RMS {rms_mm:.3} mm",
        fit.params
    );
    assert!((0.15..0.5).contains(&rms_mm), "RMS {rms_mm} mm");
}
