//! Controllers never emit a non-finite command: a non-finite proximal
//! reading or reference makes every scheme hold its last command, and a
//! non-finite ADS sample is ignored: each scheme, unwrapped from the hold
//! every scheme runs behind, commands exactly as if it had not come.

use control::{Calibration, Controller, Gains, Measurements, Proximal, Reference, Scheme, Shape};
use eval::experiment::calibration_for;
use eval::Scenario;

fn good(t: f64) -> Measurements {
    Measurements {
        time_s: t,
        proximal: [Proximal {
            chi_in_m: 3e-3,
            t_in_n: 9.0,
        }; 2],
        shape: Some(Shape {
            sample_time_s: t - 0.03,
            theta_rad: [0.7; 2],
            phi_l_rad: 2.8,
        }),
        configuration: None,
    }
}

#[test]
fn every_scheme_holds_on_non_finite_input() {
    let s = Scenario::paper();
    let cal = calibration_for(&s).unwrap();
    let gains = eval::tune::shipped_gains().unwrap();
    let r = Reference {
        chi_ref_m: [3e-3; 2],
        chi_ref_rate_m_per_s: [1e-3; 2],
    };
    for scheme in Scheme::ALL {
        let mut c = control::build(scheme, &cal, &gains);
        let mut last = c.step(&good(0.001), &r, 1e-3);
        for k in 2..200 {
            last = c.step(&good(k as f64 * 1e-3), &r, 1e-3);
        }
        assert!(last.is_finite());
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut m = good(0.2);
            m.proximal[1].chi_in_m = bad;
            let held = c.step(&m, &r, 1e-3);
            assert_eq!(held, last, "{scheme} must hold its last command on {bad}");
            let mut m = good(0.2);
            m.proximal[0].t_in_n = bad;
            assert_eq!(c.step(&m, &r, 1e-3), last, "{scheme}: non-finite tension");
        }
        let mut bad_ref = r;
        bad_ref.chi_ref_m[0] = f64::NAN;
        assert_eq!(
            c.step(&good(0.2), &bad_ref, 1e-3),
            last,
            "{scheme}: non-finite reference"
        );
        let mut m = good(0.201);
        m.shape = Some(Shape {
            sample_time_s: 0.18,
            theta_rad: [f64::NAN, f64::INFINITY],
            phi_l_rad: f64::NAN,
        });
        let cmd = c.step(&m, &r, 1e-3);
        assert!(
            cmd.is_finite(),
            "{scheme}: non-finite ADS sample leaked into {cmd:?}"
        );
        for k in 202..400 {
            assert!(
                c.step(&good(k as f64 * 1e-3), &r, 1e-3).is_finite(),
                "{scheme} after a bad ADS sample"
            );
        }
    }
}

/// `scheme` itself, without the hold `control::build` puts around it.
fn unwrapped(scheme: Scheme, cal: &Calibration, gains: &Gains) -> Box<dyn Controller> {
    match scheme {
        Scheme::Feedback => Box::new(control::feedback::Feedback::new(cal, gains.feedback)),
        Scheme::Feedforward => Box::new(control::feedforward::Feedforward::new(
            cal,
            gains.feedforward,
        )),
        Scheme::Adaptive => Box::new(control::adaptive::Adaptive::new(cal, gains.adaptive)),
        Scheme::Mixed => Box::new(control::mixed::Mixed::new(cal, gains.mixed)),
    }
}

/// The cycle whose ADS sample the test replaces.
const BAD_AT: usize = 200;

/// 400 cycles of a moving reference and tip, with an ADS sample every
/// 10th cycle, except that cycle [`BAD_AT`] gets `at_bad`. The commands.
fn commands(c: &mut dyn Controller, at_bad: Option<Shape>) -> Vec<control::Command> {
    (1..400)
        .map(|k| {
            let t = k as f64 * 1e-3;
            let x = 3e-3 + 1e-3 * (5.0 * t).sin();
            let r = Reference {
                chi_ref_m: [x; 2],
                chi_ref_rate_m_per_s: [5e-3 * (5.0 * t).cos(); 2],
            };
            let mut m = good(t);
            m.proximal[0].chi_in_m = x + 1e-4;
            m.shape = match k {
                BAD_AT => at_bad,
                _ => (k % 10 == 0).then_some(Shape {
                    sample_time_s: t - 0.03,
                    theta_rad: [0.6 + 20.0 * (x - 3e-3); 2],
                    phi_l_rad: 2.8,
                }),
            };
            c.step(&m, &r, 1e-3)
        })
        .collect()
}

#[test]
fn a_non_finite_ads_sample_is_ignored_by_every_scheme_itself() {
    let s = Scenario::paper();
    let cal = calibration_for(&s).unwrap();
    let gains = eval::tune::shipped_gains().unwrap();
    let t_s = BAD_AT as f64 * 1e-3 - 0.03;
    // Every value non-finite (a partly finite sample may be used for
    // what is finite in it: each DOF's angle stands on its own).
    let (nan, inf) = (f64::NAN, f64::INFINITY);
    let bad_samples = [
        [nan, nan, nan, t_s],
        [inf, -inf, inf, t_s],
        [nan, inf, -inf, nan],
    ];
    for scheme in Scheme::ALL {
        // What "ignored" means: the same run without that sample at all.
        let without = commands(unwrapped(scheme, &cal, &gains).as_mut(), None);
        assert!(
            without.iter().all(|c| c.is_finite()),
            "{scheme} on good input"
        );
        for [a, b, phi, time] in bad_samples {
            let bad = Shape {
                sample_time_s: time,
                theta_rad: [a, b],
                phi_l_rad: phi,
            };
            let with = commands(unwrapped(scheme, &cal, &gains).as_mut(), Some(bad));
            for (k, (w, o)) in with.iter().zip(&without).enumerate() {
                assert!(
                    w.is_finite(),
                    "{scheme}: {bad:?} leaked into cycle {k}: {w:?}"
                );
                for (x, y) in w.axes.iter().zip(&o.axes) {
                    assert!(
                        (x.position_m - y.position_m).abs() < 1e-12
                            && (x.tension_ff_n - y.tension_ff_n).abs() < 1e-9,
                        "{scheme}: after {bad:?}, cycle {k} commands {x:?}, without it {y:?}"
                    );
                }
            }
        }
    }
}
