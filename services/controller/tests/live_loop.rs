//! The live loop as processes: rig-sim, motor-io, reference and the
//! feedback controller, each its own process in one domain. The proximal
//! end follows the reference on the real serial path.

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};
use testkit::{LiveRig, Start};

fn binary(name: &str) -> PathBuf {
    testkit::sibling_binary(env!("CARGO_BIN_EXE_controller"), name)
}

fn controller_error(args: &[&str]) -> String {
    let domain = format!("r{}", std::process::id());
    let out = Command::new(env!("CARGO_BIN_EXE_controller"))
        .args(["--domain", &domain, "--sensing-timeout-s", "0.5"])
        .args(args)
        .output()
        .unwrap();
    assert!(!out.status.success(), "{args:?} started");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn ads_schemes_refuse_to_start_without_ads_shape() {
    let err = controller_error(&["--scheme", "mixed"]);
    assert!(err.contains("ads/shape"), "{err}");
    let err = controller_error(&["--scheme", "adaptive"]);
    assert!(err.contains("ads/shape"), "{err}");
}

#[test]
fn feedback_drives_the_proximal_end_along_the_reference() {
    let rig = LiveRig::system(
        env!("CARGO_BIN_EXE_controller"),
        "l",
        None,
        &[
            Start::new("rig-sim", &[]),
            Start::new("motor-io", &[]),
            Start::new("reference", &["--seed", "3"]),
            Start::new("controller", &["--scheme", "feedback"]),
        ],
    );
    let tag = rig.domain.clone();

    let node = node::open_node(&node::Domain::new(&tag).unwrap(), "test-observer").unwrap();
    let truth = msgs::subscriber::<msgs::Truth>(&node, msgs::service::TRUTH).unwrap();
    let refs = msgs::subscriber::<msgs::Reference>(&node, msgs::service::REFERENCE).unwrap();
    let commands =
        msgs::subscriber::<msgs::MotorCommand>(&node, msgs::service::MOTOR_COMMAND).unwrap();
    let states = msgs::subscriber::<msgs::MotorState>(&node, msgs::service::MOTOR_STATE).unwrap();

    // Wait until the controller commands, then record 3 s.
    let deadline = Instant::now() + Duration::from_secs(15);
    while commands.receive().unwrap().is_none() {
        assert!(Instant::now() < deadline, "the controller never commanded");
        std::thread::sleep(Duration::from_millis(5));
    }
    let (mut truth_rows, mut ref_rows) = (vec![], vec![]);
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(3) {
        while let Ok(Some(t)) = truth.receive() {
            truth_rows.push((t.header.sample_time_ns, t.chi_in_m[0], t.chi_out_m[0]));
        }
        while let Ok(Some(r)) = refs.receive() {
            ref_rows.push((r.header.sample_time_ns, r.chi_ref_m[0]));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(
        truth_rows.len() > 1000 && ref_rows.len() > 1000,
        "{} truth, {} reference samples",
        truth_rows.len(),
        ref_rows.len()
    );
    // Compare over the last 2 s, each truth sample with the reference
    // sampled at the same CLOCK_MONOTONIC time.
    let from = truth_rows.last().unwrap().0 - 2_000_000_000;
    let mut proximal = vec![];
    let mut distal = vec![];
    for &(t, chi_in, chi_out) in truth_rows.iter().filter(|r| r.0 > from) {
        let i = ref_rows.partition_point(|r| r.0 <= t);
        if i == 0 {
            continue;
        }
        let r = ref_rows[i - 1].1;
        proximal.push((r - chi_in) * 1e3);
        distal.push((r - chi_out) * 1e3);
    }
    let rms = |v: &[f64]| (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt();
    assert!(rms(&proximal) < 0.5, "proximal RMS {} mm", rms(&proximal));
    // Feedback assumes chi_out = chi_in: the sheath's lost motion remains.
    let feedback_distal = rms(&distal);
    assert!(
        feedback_distal > rms(&proximal),
        "distal {feedback_distal} vs proximal {}",
        rms(&proximal)
    );

    // Hot swap to feedforward at runtime; mixed is refused (no ADS yet).
    let capstan = |args: &[&str]| Command::new(binary("capstan")).args(args).output().unwrap();
    let refused = capstan(&["switch", "mixed", "--domain", &tag]);
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("ads/shape"));
    // Switch while recording every command.
    while commands.receive().unwrap().is_some() {}
    let mut switch = Command::new(binary("capstan"))
        .args(["switch", "feedforward", "--domain", &tag])
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let (mut truth_rows, mut ref_rows, mut command_rows) = (vec![], vec![], vec![]);
    let mut board_time_us = std::collections::HashMap::new();
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(3) {
        while let Ok(Some(s)) = states.receive() {
            board_time_us.insert(s.header.seq, s.board_time_us);
        }
        while let Ok(Some(t)) = truth.receive() {
            truth_rows.push((t.header.sample_time_ns, t.chi_out_m[0]));
        }
        while let Ok(Some(r)) = refs.receive() {
            ref_rows.push((r.header.sample_time_ns, r.chi_ref_m[0]));
        }
        while let Ok(Some(c)) = commands.receive() {
            command_rows.push((c.header.seq, c.state_seq, c.axes.map(|a| a.position_m)));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(switch.wait().unwrap().success(), "capstan switch failed");
    // Across the switch, every command step stays within the guard's slew
    // limit over the board time between the states the two commands answer
    // (1 ms, or more when a loaded machine made a cycle late): the
    // controller asks only for what the guard lets through. (Before the
    // position loop limited itself, the feedforward's lead term right after
    // the switch asked for up to 103 % of it.)
    let max_speed = guard::Limits::default().max_speed_m_per_s;
    let consecutive = command_rows.windows(2).filter(|w| w[1].0 == w[0].0 + 1);
    let steps: Vec<(f64, f64)> = consecutive
        .filter_map(|w| {
            let (a, b) = (board_time_us.get(&w[0].1)?, board_time_us.get(&w[1].1)?);
            let dt_s = f64::from(b.wrapping_sub(*a)).max(1000.0) * 1e-6;
            Some((0..2).map(move |d| ((w[1].2[d] - w[0].2[d]).abs(), max_speed * dt_s)))
        })
        .flatten()
        .collect();
    assert!(
        steps.len() > 2000,
        "{} consecutive command pairs",
        steps.len()
    );
    for (step_m, limit_m) in steps {
        assert!(
            step_m <= limit_m + 1e-9,
            "a command step of {step_m} m exceeds the slew limit {limit_m} m over its cycle"
        );
    }
    let from = truth_rows.last().unwrap().0 - 2_000_000_000;
    let distal: Vec<f64> = truth_rows
        .iter()
        .filter(|r| r.0 > from)
        .filter_map(|&(t, chi_out)| {
            let i = ref_rows.partition_point(|r| r.0 <= t);
            (i > 0).then(|| (ref_rows[i - 1].1 - chi_out) * 1e3)
        })
        .collect();
    let feedforward_distal = rms(&distal);
    assert!(
        feedforward_distal < 0.6 * feedback_distal,
        "after the switch the tip tracks better: feedforward {feedforward_distal} mm vs feedback {feedback_distal} mm"
    );

    rig.stop();
}
