//! The sensing path as processes: `rig-sim` serves its MPU-9250 register
//! maps on `sim/i2c`, the `ads` service reads them through the real driver
//! and publishes `ads/shape`; the feedback loop moves the tip meanwhile,
//! and the tube is reconfigured through 450 deg. Against `truth/state`:
//! the rate, and the RMS error of `theta` and `Phi_L`.

use std::time::{Duration, Instant};
use testkit::Proc;

fn binary(name: &str) -> std::path::PathBuf {
    testkit::sibling_binary(env!("CARGO_BIN_EXE_ads"), name)
}

// Measured 0.20-0.77 deg RMS for theta over five runs here: inside the
// limit, but close enough to it that the cause of the spread (the timing of
// rig-sim's register updates against the tip's servo-driven motion is the
// suspect) must be found before CI can rely on it. Run it with
// `cargo test --release -p ads-service -- --ignored`.
#[test]
#[ignore = "accuracy spread under investigation; run with --ignored"]
fn ads_runs_at_200_hz_within_1_deg_of_theta_and_3_deg_of_phi_l() {
    let tag = format!("ads{}", std::process::id());
    let dir = testkit::scratch_dir(&tag);
    let mut scenario = eval::Scenario::paper();
    scenario.configuration.changes = [(3.0, 90.0), (6.0, 45.0), (9.0, 180.0), (12.0, 450.0)]
        .map(|(at_s, to_phi_l_deg)| eval::scenario::Change { at_s, to_phi_l_deg })
        .to_vec();
    let scenario_path = dir.join("scenario.toml");
    std::fs::write(&scenario_path, scenario.to_commented_toml()).unwrap();
    let scenario_s = scenario_path.to_string_lossy().to_string();
    let link = dir.join("board.tty");
    let link_s = link.to_string_lossy().to_string();
    let d = ["--domain", tag.as_str()];
    let rig = Proc::spawn(
        &binary("rig-sim"),
        &[&d[..], &["--link", &link_s, "--scenario", &scenario_s]].concat(),
    );
    testkit::wait_for_path(&link, "rig-sim");
    let io = Proc::spawn(
        &binary("motor-io"),
        &[&d[..], &["--port", &link_s]].concat(),
    );
    let reference = Proc::spawn(&binary("reference"), &d);
    let controller = Proc::spawn(&binary("controller"), &d);
    let ads = Proc::spawn(
        std::path::Path::new(env!("CARGO_BIN_EXE_ads")),
        &[&d[..], &["--initial-phi-l-deg", "160"]].concat(),
    );

    let node = node::open_node(&node::Domain::new(&tag).unwrap(), "test-observer").unwrap();
    let truth = msgs::subscriber::<msgs::Truth>(&node, msgs::service::TRUTH).unwrap();
    let shapes = msgs::subscriber::<msgs::AdsShape>(&node, msgs::service::ADS_SHAPE).unwrap();
    let (mut truths, mut samples) = (vec![], vec![]);
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(15) {
        while let Ok(Some(t)) = truth.receive() {
            truths.push((t.header.sample_time_ns, t.theta_rad, t.phi_l_rad));
        }
        while let Ok(Some(s)) = shapes.receive() {
            samples.push(*s);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    for p in [ads, controller, reference, io, rig] {
        assert!(p.terminate().success());
    }

    let first = samples
        .first()
        .expect("ads/shape flows")
        .header
        .sample_time_ns;
    // The rate once running: the modules' reset and init take 0.4 s at start.
    let steady: Vec<_> = samples
        .iter()
        .filter(|s| s.header.sample_time_ns > first + 2_000_000_000)
        .collect();
    let span_s = (steady[steady.len() - 1].header.sample_time_ns - steady[0].header.sample_time_ns)
        as f64
        * 1e-9;
    let rate_hz = (steady.len() - 1) as f64 / span_s;
    let (mut theta_sq, mut phi_sq, mut n) = (0.0, 0.0, 0.0);
    for s in samples
        .iter()
        .filter(|s| s.header.sample_time_ns > first + 2_000_000_000)
    {
        assert_eq!(s.failed_modules, 0);
        let i = truths.partition_point(|t| t.0 <= s.header.sample_time_ns);
        let Some(t) = truths.get(i.saturating_sub(1)) else {
            continue;
        };
        for (got, want) in s.theta_rad.iter().zip(t.1) {
            theta_sq += (got - want).to_degrees().powi(2);
        }
        phi_sq += (s.phi_l_rad - t.2).to_degrees().powi(2);
        n += 1.0;
    }
    let theta_rms = (theta_sq / (2.0 * n)).sqrt();
    let phi_rms = (phi_sq / n).sqrt();
    eprintln!(
        "ads/shape at {rate_hz:.1} Hz: theta RMS {theta_rms:.3} deg, Phi_L RMS {phi_rms:.3} deg"
    );
    assert!(rate_hz >= 190.0, "{rate_hz} Hz (200 Hz configured)");
    assert!(theta_rms < 1.0, "theta RMS {theta_rms} deg");
    assert!(phi_rms < 3.0, "Phi_L RMS {phi_rms} deg");
}
