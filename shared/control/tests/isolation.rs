//! No controller can reach plant truth: the control crate depends on
//! neither the plant nor the evaluation crate, and a controller's only input
//! types hold sensor readings.

#[test]
fn control_does_not_depend_on_plant_or_eval() {
    let manifest = include_str!("../Cargo.toml");
    let doc: toml::Table = manifest.parse().expect("control's Cargo.toml parses");
    for section in ["dependencies", "dev-dependencies", "build-dependencies"] {
        if let Some(deps) = doc.get(section).and_then(|d| d.as_table()) {
            for forbidden in ["plant", "eval", "capstan"] {
                assert!(
                    !deps.contains_key(forbidden),
                    "control must not depend on {forbidden} ({section})"
                );
            }
        }
    }
}

#[test]
fn measurements_hold_only_sensor_readings() {
    // Exhaustive destructuring: adding a field (say, a truth value) breaks
    // this test and forces a review of what controllers may see.
    let control::Measurements {
        time_s: _,
        proximal,
        shape,
        configuration,
    } = control::Measurements::default();
    let [control::Proximal {
        chi_in_m: _,
        t_in_n: _,
    }, _] = proximal;
    if let Some(control::Shape {
        sample_time_s: _,
        theta_rad: _,
        phi_l_rad: _,
    }) = shape
    {}
    // The change detector's view, itself derived from the ADS.
    if let Some(control::Configuration {
        phi_l_rad: _,
        changing: _,
    }) = configuration
    {}
}
