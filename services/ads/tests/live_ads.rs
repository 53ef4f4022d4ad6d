//! The sensing path as processes: `rig-sim` serves its MPU-9250 register
//! maps on `sim/i2c`, the `ads` service reads them through the real driver
//! and publishes `ads/shape`; the feedback loop moves the tip meanwhile,
//! and the tube is reconfigured through 450 deg. Against `truth/state`:
//! the rate, and the RMS error of `theta` and `Phi_L`. A recording during
//! which the rig itself fell behind real time is made again (the rig
//! stands for the physical world, which does not stall): under load here
//! the rig froze for 136 ms, its bus stopped answering and every module
//! was reset.

use eval::pace::{self, Pace};
use std::convert::Infallible;
use std::time::{Duration, Instant};
use testkit::LiveRig;

/// A rig stall longer than this froze the register maps while the modules'
/// gyros were integrated on: the recording shows the host, not the ADS.
const MAX_RIG_GAP_S: f64 = 0.025;

/// What one live run leaves: `truth/state` (stamp, `theta`, `Phi_L`),
/// `ads/shape` and `ads/imu`, in arrival order.
struct Recording {
    truths: Vec<(u64, [f64; 2], f64)>,
    samples: Vec<msgs::AdsShape>,
    imu: Vec<msgs::AdsImu>,
}

/// 15 s of the sensing path on a fresh rig, and how the rig kept pace
/// after the modules' start.
fn record() -> (Recording, Pace) {
    let mut scenario = eval::Scenario::paper();
    scenario.configuration.changes = [(3.0, 90.0), (6.0, 45.0), (9.0, 180.0), (12.0, 450.0)]
        .map(|(at_s, to_phi_l_deg)| eval::scenario::Change { at_s, to_phi_l_deg })
        .to_vec();
    let mut rig = LiveRig::start(
        env!("CARGO_BIN_EXE_ads"),
        "ads",
        &scenario.to_commented_toml(),
        &[],
    );
    rig.add("controller", &[]);
    rig.add("ads", &["--initial-phi-l-deg", "160"]);
    let tag = rig.domain.clone();
    let node = node::open_node(&node::Domain::new(&tag).unwrap(), "test-observer").unwrap();
    let truth = msgs::subscriber::<msgs::Truth>(&node, msgs::service::TRUTH).unwrap();
    let shapes = msgs::subscriber::<msgs::AdsShape>(&node, msgs::service::ADS_SHAPE).unwrap();
    let raw = msgs::subscriber::<msgs::AdsImu>(&node, msgs::service::ADS_IMU).unwrap();
    let mut r = Recording {
        truths: vec![],
        samples: vec![],
        imu: vec![],
    };
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(15) {
        while let Ok(Some(t)) = truth.receive() {
            r.truths
                .push((t.header.sample_time_ns, t.theta_rad, t.phi_l_rad));
        }
        while let Ok(Some(s)) = shapes.receive() {
            r.samples.push(*s);
        }
        while let Ok(Some(s)) = raw.receive() {
            r.imu.push(*s);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    rig.stop();
    let from_ns = r.samples.first().map_or(0, |s| s.header.sample_time_ns) + 2_000_000_000;
    let steady: Vec<f64> = r
        .truths
        .iter()
        .filter(|t| t.0 > from_ns)
        .map(|t| t.0 as f64 * 1e-9)
        .collect();
    let span_s = steady
        .last()
        .zip(steady.first())
        .map_or(0.0, |(l, f)| l - f);
    (r, Pace::of(steady.iter().copied(), span_s.max(1e-3)))
}

#[test]
fn ads_set_to_200_hz_delivers_at_least_100_hz_within_1_deg_of_theta_and_3_deg_of_phi_l() {
    let kept = pace::repeat_until_kept(&"the ADS recording", MAX_RIG_GAP_S, |_| {
        Ok::<_, Infallible>(record())
    })
    .unwrap();
    eprintln!("the rig kept {}", kept.pace);
    let Recording {
        truths,
        samples,
        imu,
    } = kept.recording;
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
        // The truth of the same millisecond: when this observer was starved,
        // its subscriber dropped truth samples, and the one before such a
        // gap is not what the modules felt.
        let i = truths.partition_point(|t| t.0 <= s.header.sample_time_ns);
        let Some(t) = i.checked_sub(1).map(|i| &truths[i]) else {
            continue;
        };
        if s.header.sample_time_ns - t.0 > 2_000_000 {
            continue;
        }
        for (got, want) in s.theta_rad.iter().zip(t.1) {
            theta_sq += (got - want).to_degrees().powi(2);
        }
        phi_sq += (s.phi_l_rad - t.2).to_degrees().powi(2);
        n += 1.0;
    }
    assert!(
        n > 0.8 * steady.len() as f64,
        "only {n} of {} samples had a truth sample within 2 ms",
        steady.len()
    );
    let theta_rms = (theta_sq / (2.0 * n)).sqrt();
    let phi_rms = (phi_sq / n).sqrt();
    eprintln!(
        "ads/shape at {rate_hz:.1} Hz: theta RMS {theta_rms:.3} deg, Phi_L RMS {phi_rms:.3} deg ({n} of {} samples matched)",
        steady.len()
    );
    // 200 Hz configured; the sensing path must deliver at least 100 Hz.
    // (A shared 2-core machine running the whole live system held
    // 185-200 Hz.)
    assert!(rate_hz >= 100.0, "{rate_hz} Hz (200 Hz configured)");
    assert!(theta_rms < 1.0, "theta RMS {theta_rms} deg");
    assert!(phi_rms < 3.0, "Phi_L RMS {phi_rms} deg");

    // ads/imu carries every module's raw reading with the shape's stamp:
    // gravity on the accelerometers, a fresh field every other sample
    // (the AK8963 measures at 100 Hz).
    let late: Vec<_> = imu
        .iter()
        .filter(|m| m.header.sample_time_ns > first + 2_000_000_000)
        .collect();
    assert!(
        late.len() + 20 >= steady.len(),
        "{} raw samples",
        late.len()
    );
    for m in &late {
        for module in &m.modules[..3] {
            assert_ne!(module.valid & msgs::ImuSample::INERTIAL, 0);
            let g = module
                .accel_m_per_s2
                .iter()
                .map(|a| a * a)
                .sum::<f32>()
                .sqrt();
            assert!((g - 9.81).abs() < 0.5, "|accel| {g} m/s^2");
        }
    }
    let fresh = late
        .iter()
        .filter(|m| m.modules[0].valid & msgs::ImuSample::FIELD != 0)
        .count() as f64
        / late.len() as f64;
    assert!(
        (0.3..0.7).contains(&fresh),
        "fresh field in {fresh} of the samples"
    );
}
