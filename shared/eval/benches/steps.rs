//! One control step of each scheme, and one step of the truth plant (two
//! stick-slip chains of N = 50 nodes, motors, sensors, ADS).

use control::{Measurements, Proximal, Reference, Scheme, Shape};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use eval::experiment::calibration_for;
use eval::RigScenario;
use eval::Scenario;
use plant::{AxisSetpoint, Rig};

fn controller_steps(c: &mut Criterion) {
    let scenario = Scenario::paper();
    let cal = calibration_for(&scenario).expect("calibration");
    let gains = eval::tune::shipped_gains().expect("gains");
    let dt = scenario.control_period_s;
    for scheme in Scheme::ALL {
        let mut ctl = control::build(scheme, &cal, &gains);
        let mut k = 0u64;
        c.bench_function(&format!("controller_step/{scheme}"), |b| {
            b.iter(|| {
                k += 1;
                let t = k as f64 * dt;
                let x = 4e-3 + 2e-3 * (t * 1.3).sin();
                let m = Measurements {
                    time_s: t,
                    proximal: [Proximal {
                        chi_in_m: x * 1.2,
                        t_in_n: 9.0,
                    }; 2],
                    // A shape sample every tenth cycle, as from a 100 Hz ADS.
                    shape: k.is_multiple_of(10).then_some(Shape {
                        sample_time_s: t - 0.02,
                        theta_rad: [x / 3.5e-3; 2],
                        phi_l_rad: 2.8,
                    }),
                    configuration: None,
                };
                let r = Reference {
                    chi_ref_m: [x; 2],
                    chi_ref_rate_m_per_s: [2.6e-3; 2],
                };
                black_box(ctl.step(black_box(&m), &r, dt))
            })
        });
    }
}

fn plant_step(c: &mut Criterion) {
    let scenario = Scenario::paper();
    let mut rig = Rig::new(
        scenario.endoscope(),
        scenario.schedule(),
        scenario.ads_params(),
        1,
    );
    let mut k = 0u64;
    c.bench_function("plant_step/two_chains_n50", |b| {
        b.iter(|| {
            k += 1;
            let x = 4e-3 + 3e-3 * (k as f64 * 1e-3).sin();
            black_box(rig.step(
                [AxisSetpoint {
                    position_m: x,
                    tension_ff_n: 0.0,
                }; 2],
                1e-3,
            ))
        })
    });
}

criterion_group!(benches, controller_steps, plant_step);
criterion_main!(benches);
