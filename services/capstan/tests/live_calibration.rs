//! `capstan calibrate --live`: the whole protocol on the rig through its
//! processes (25 sweeps, each on a fresh `rig-sim` laid out as the bench,
//! `motor-io` and `ads`, after six that calibrate the modules), against
//! the plant's physics, the emulated modules' hard iron and the offline
//! protocol, and the file it writes is one the controller accepts.

use eval::calibration_file::{BenchKind, CalibrationFile};
use plant::{Endoscope, EndoscopeKind, Tool};
use std::process::Command;

const CAPSTAN: &str = env!("CARGO_BIN_EXE_capstan");

fn within(name: &str, value: f64, truth: f64, tolerance: f64) {
    assert!(
        (value / truth - 1.0).abs() <= tolerance,
        "{name}: {value} against {truth} (tolerance {:.0} %)",
        100.0 * tolerance
    );
}

#[test]
fn live_calibration_recovers_the_physics_and_agrees_with_the_offline_protocol() {
    testkit::sibling_binary(CAPSTAN, "rig-sim");
    let dir = testkit::scratch_dir("live-cal");
    let out = dir.join("calibration.toml");
    let run = testkit::succeed(Command::new(CAPSTAN).args([
        "calibrate",
        "--live",
        "--out",
        &out.to_string_lossy(),
    ]));
    assert!(
        String::from_utf8_lossy(&run.stdout).contains("Live bench"),
        "{}",
        String::from_utf8_lossy(&run.stdout)
    );
    let live = CalibrationFile::load(&out).unwrap();
    assert_eq!(live.made_for.bench, BenchKind::Live);
    live.check_fits(&eval::Scenario::paper()).unwrap();

    // The modules: the tip turns about every axis on the bench, the base
    // about the vertical only (its vertical offset moves no heading), the
    // proximal one not at all (its heading error is the Phi_L offset).
    let truth_ut = imu_sim::emulator::EmulatorParams::default().hard_iron_ut;
    let fitted_ut = live.ads.hard_iron_ut;
    let off = |m: usize, axes: usize| -> f64 {
        (0..axes)
            .map(|a| (fitted_ut[m][a] - truth_ut[m][a]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    assert!(
        off(0, 3) < 0.5,
        "tip hard iron {:?} vs {:?}",
        fitted_ut[0],
        truth_ut[0]
    );
    assert!(
        off(1, 2) < 0.5,
        "base hard iron {:?} vs {:?}",
        fitted_ut[1],
        truth_ut[1]
    );
    assert_eq!(fitted_ut[2], [0.0; 3]);
    let phi_offset_deg = live.ads.phi_l_offset_rad.to_degrees();
    assert!(
        phi_offset_deg.abs() > 5.0 && phi_offset_deg.abs() < 45.0,
        "Phi_L offset {phi_offset_deg} deg: the proximal module's hard iron turns its heading by about 20 deg"
    );

    let offline = eval::experiment::calibration_for(&eval::Scenario::paper()).unwrap();
    let truth = Endoscope::nominal(EndoscopeKind::Gastroscope, Tool::BiopsyForceps);
    for d in 0..2 {
        let (l, o) = (&live.calibration.dofs[d], &offline.dofs[d]);
        let chain = truth.dofs[d].chain;
        // Against the plant, as tight as the offline protocol's own test.
        within("mu", l.capstan.mu, chain.mu, 0.1);
        within(
            "k_distal",
            l.capstan.k_distal_n_per_m,
            chain.k_distal_n_per_m,
            0.05,
        );
        within("EA", l.capstan.ea_n, chain.ea_n, 0.25);
        let board = plant::motor::ServoParams::default();
        within("servo frequency", l.servo.natural_hz, board.natural_hz, 0.1);
        within("servo damping", l.servo.damping, board.damping, 0.1);
        // Live the board acts on a command a cycle later than offline.
        let (l_s, o_s) = (l.servo.lag_decay_s(), o.servo.lag_decay_s());
        within("servo settling vs offline", l_s, o_s, 0.1);
        // Against the offline protocol: the same sweeps, sensed by the
        // IMUs and fusion instead of the measurement model.
        within("mu vs offline", l.capstan.mu, o.capstan.mu, 0.03);
        let (l_ff, o_ff) = (l.feedforward.half_gap_m(), o.feedforward.half_gap_m());
        let (l_ad, o_ad) = (l.adaptive_start.half_gap_m(), o.adaptive_start.half_gap_m());
        within("gap at 160 deg", l_ff, o_ff, 0.15);
        within("gap at 180 deg", l_ad, o_ad, 0.15);
        assert!(
            l_ad > l_ff,
            "dof {d}: the gap at 180 deg is not wider than at 160 deg"
        );
        for theta in [0.2, 0.6, 1.0] {
            let (lc, oc) = (l.lookup.chi_out_m(theta), o.lookup.chi_out_m(theta));
            assert!(
                (lc - oc).abs() < 0.1e-3,
                "dof {d}: lookup at {theta} rad: {lc} vs offline {oc} m"
            );
        }
    }
}
