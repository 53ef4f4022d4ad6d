fn main() {
    let scenario = eval::Scenario::paper();
    let text = std::fs::read_to_string("data/calibration-sim.toml").unwrap();
    let cal = eval::calibration_file::CalibrationFile::from_toml(&text)
        .unwrap()
        .calibration;
    let gains = eval::tune::shipped_gains().unwrap();
    let e = eval::run::endoscope_of(&scenario);
    let t = eval::run::run_scheme(&scenario, e, &cal, &gains, control::Scheme::Adaptive, 1);
    for k in (0..2500).step_by(50) {
        println!(
            "{:.3} ref {:.3} {:.3} out {:.3} {:.3} in {:.3} {:.3}",
            t.time_s[k],
            t.chi_ref_m[k][0] * 1e3,
            t.chi_ref_m[k][1] * 1e3,
            t.chi_out_m[k][0] * 1e3,
            t.chi_out_m[k][1] * 1e3,
            t.chi_in_m[k][0] * 1e3,
            t.chi_in_m[k][1] * 1e3
        );
    }
}
