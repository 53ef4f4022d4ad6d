//! One fusion step of one module (gyro propagation, Madgwick or Mahony
//! correction against gravity and the field, the bias Kalman update), with
//! a fresh field sample as the AK8963 gives every second step at 200 Hz.

use ads::fusion::{BiasKalmanParams, Filter, ModuleFusion};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{UnitQuaternion, Vector3};

fn fusion_step(c: &mut Criterion) {
    let filters = [
        ("madgwick", Filter::default()),
        ("mahony", Filter::Mahony { kp: 1.0, ki: 0.0 }),
    ];
    for (name, filter) in filters {
        let dt_s = 5e-3;
        let mut fusion = ModuleFusion::new(
            filter,
            BiasKalmanParams::default(),
            dt_s,
            UnitQuaternion::identity(),
        );
        let mut k = 0u64;
        c.bench_function(&format!("fusion_step/{name}"), |b| {
            b.iter(|| {
                k += 1;
                let t = k as f64 * dt_s;
                let gyro = Vector3::new(0.3 * t.sin(), 0.1, 0.02);
                let accel = Vector3::new(0.1 * t.cos(), 0.05, 9.81);
                let field = Vector3::new(20.0, 3.0 * t.sin(), -40.0);
                let mag = k.is_multiple_of(2).then_some(&field);
                black_box(fusion.update(black_box(&gyro), &accel, mag, dt_s))
            })
        });
    }
}

criterion_group!(benches, fusion_step);
criterion_main!(benches);
