//! Controllers never emit a non-finite command: a non-finite proximal
//! reading or reference makes every scheme hold its last command, and a
//! non-finite ADS sample is ignored.

use control::{Measurements, Proximal, Reference, Scheme, Shape};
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
