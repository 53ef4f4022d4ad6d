//! Hot swap: any scheme takes over from any other at a cycle boundary
//! without a jump in the command, and then tracks as it should.

use control::{Command, Reference, Scheme};
use eval::experiment::calibration_for;
use eval::run::{endoscope_of, measurements, references, OfflineGuard};
use eval::Scenario;
use plant::Rig;

#[test]
fn every_switch_is_bumpless() {
    let scenario = Scenario::paper();
    let cal = calibration_for(&scenario).unwrap();
    let gains = eval::tune::shipped_gains().unwrap();
    let dt = scenario.control_period_s;
    let refs = references(&scenario, 5);
    let reference = |t: f64| {
        let r = refs.each_ref().map(|r| r.at(t));
        Reference {
            chi_ref_m: r.map(|x| x.0),
            chi_ref_rate_m_per_s: r.map(|x| x.1),
        }
    };
    for from in Scheme::ALL {
        for to in Scheme::ALL.into_iter().filter(|&s| s != from) {
            let mut rig = Rig::new(
                endoscope_of(&scenario),
                scenario.schedule(),
                scenario.ads_params(),
                5,
            );
            let mut guard = OfflineGuard::new();
            let mut active = control::build(from, &cal, &gains, dt);
            let mut cmd = Command::default();
            for _ in 0..3000 {
                let out = rig.step(guard.apply(rig.time_s(), &cmd, dt), dt);
                cmd = active.step(&measurements(&out), &reference(out.truth.time_s), dt);
            }
            let last = cmd;
            let mut next = control::build(to, &cal, &gains, dt);
            next.take_over(&last);
            active = next;
            let mut errors = vec![];
            let mut worst_step_m: f64 = 0.0;
            let mut last_rate = reference(rig.time_s()).chi_ref_rate_m_per_s;
            for k in 0..3000 {
                let out = rig.step(guard.apply(rig.time_s(), &cmd, dt), dt);
                let r = reference(out.truth.time_s);
                let reversal = (0..2).any(|d| r.chi_ref_rate_m_per_s[d] * last_rate[d] < 0.0);
                last_rate = r.chi_ref_rate_m_per_s;
                let previous = cmd;
                let m = measurements(&out);
                cmd = active.step(&m, &r, dt);
                // Two steps are by design (the guard slew-limits them): a new
                // ADS sample re-estimates the adaptive and mixed models, and
                // at a reversal the mixed scheme's static model switches
                // branch. Every other step is the switch's or the tracking's
                // and must stay within the slew limit.
                if m.shape.is_none() && !reversal {
                    for (a, b) in cmd.axes.iter().zip(&previous.axes) {
                        worst_step_m = worst_step_m.max((a.position_m - b.position_m).abs());
                    }
                }
                if k == 0 {
                    for (a, b) in cmd.axes.iter().zip(&last.axes) {
                        assert!(
                            (a.position_m - b.position_m).abs() < 1e-9,
                            "{from} -> {to}: position jumped {a:?} vs {b:?}"
                        );
                        assert!(
                            (a.tension_ff_n - b.tension_ff_n).abs() < 0.2,
                            "{from} -> {to}: tension jumped {a:?} vs {b:?}"
                        );
                    }
                }
                if k >= 2000 {
                    errors.push(r.chi_ref_m[0] - out.truth.chi_out_m[0]);
                }
            }
            // The take-over's own fade is bounded to a fifth of the slew
            // limit (unit-tested in `position_loop`); the new loop reacting
            // to the servo's motion adds its usual steps. A kick (a lead
            // term differentiating a jump) is ten times this.
            let max_step_m = 2.0 * guard_slew_m(dt);
            assert!(
                worst_step_m <= max_step_m,
                "{from} -> {to}: a command step of {worst_step_m} m after the switch (bound {max_step_m} m)"
            );
            let rms_mm =
                (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt() * 1e3;
            let bound = if to == Scheme::Feedback { 3.0 } else { 0.6 };
            assert!(
                rms_mm < bound,
                "{from} -> {to}: distal RMS {rms_mm} mm after the switch"
            );
        }
    }
}

/// The command guard's slew limit per cycle (0.1 m/s, `guard::Limits`).
fn guard_slew_m(dt_s: f64) -> f64 {
    0.1 * dt_s
}
