//! The change detector as a process on the live sensing path: a minute
//! with the tube still (the tip moving under feedback) raises no alarm,
//! and each of three changes is detected within 150 ms of the plant's
//! onset, dated back to it, and settles at the new configuration.

use std::time::{Duration, Instant};
use testkit::LiveRig;

const STILL_S: f64 = 60.0;
const CHANGES: [(f64, f64); 3] = [
    (STILL_S, 90.0),
    (STILL_S + 4.0, 45.0),
    (STILL_S + 8.0, 180.0),
];

#[test]
fn no_false_alarm_in_a_still_minute_and_every_change_detected_within_150_ms() {
    let mut scenario = eval::Scenario::paper();
    scenario.duration_s = STILL_S + 12.0;
    scenario.configuration.changes = CHANGES
        .map(|(at_s, to_phi_l_deg)| eval::scenario::Change { at_s, to_phi_l_deg })
        .to_vec();
    let mut rig = LiveRig::start(
        env!("CARGO_BIN_EXE_change-detector"),
        "det",
        &scenario.to_commented_toml(),
        &[],
    );
    rig.add("controller", &[]);
    rig.add("ads", &["--initial-phi-l-deg", "160"]);
    rig.add("change-detector", &[]);

    let node = node::open_node(&node::Domain::new(&rig.domain).unwrap(), "test-observer").unwrap();
    let truth = msgs::subscriber::<msgs::Truth>(&node, msgs::service::TRUTH).unwrap();
    let states = msgs::subscriber::<msgs::ConfigState>(&node, msgs::service::CONFIG_STATE).unwrap();
    let events = msgs::listener(&node, msgs::service::CONFIG_CHANGE).unwrap();
    let (mut truths, mut seen, mut onsets) = (vec![], vec![], 0);
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs_f64(STILL_S + 11.0) {
        while let Ok(Some(t)) = truth.receive() {
            truths.push((t.header.sample_time_ns, t.phi_l_rad.to_degrees()));
        }
        while let Ok(Some(s)) = states.receive() {
            seen.push(*s);
        }
        let _ = events.try_wait(|a| {
            if a.id.as_value() == msgs::config_change::ONSET {
                onsets += a.count;
            }
        });
        std::thread::sleep(Duration::from_millis(2));
    }
    rig.stop();

    // The plant's onsets: where the true Phi_L, having arrived at each
    // settled value, leaves it again.
    let mut true_onsets = vec![];
    let (mut settled_deg, mut arrived) = (scenario.configuration.initial_phi_l_deg, true);
    for &(t, phi) in &truths {
        let away = (phi - settled_deg).abs() > 0.05;
        if arrived && away {
            true_onsets.push(t);
            let Some(&(_, to)) = CHANGES.get(true_onsets.len() - 1) else {
                break;
            };
            (settled_deg, arrived) = (to, false);
        } else if !away {
            arrived = true;
        }
    }
    assert_eq!(true_onsets.len(), CHANGES.len(), "the plant's changes");
    // Alarms: config/state going from settled to changing.
    let first_settled = seen
        .iter()
        .position(|s| s.settled == 1)
        .expect("settled at start");
    let alarms: Vec<&msgs::ConfigState> = seen[first_settled..]
        .windows(2)
        .filter(|w| w[0].settled == 1 && w[1].settled == 0)
        .map(|w| &w[1])
        .collect();
    let still_span_s = (true_onsets[0] - seen[first_settled].header.sample_time_ns) as f64 * 1e-9;
    assert!(still_span_s > 50.0, "only {still_span_s} s watched still");
    assert_eq!(
        alarms.len(),
        CHANGES.len(),
        "one alarm per change and none in {still_span_s:.0} s still: {:?}",
        alarms
            .iter()
            .map(|a| a.header.sample_time_ns)
            .collect::<Vec<_>>()
    );
    assert_eq!(onsets, CHANGES.len() as u64, "config/change onset events");
    for ((alarm, onset_ns), (_, to)) in alarms.iter().zip(&true_onsets).zip(CHANGES) {
        let latency_ms = (alarm.header.sample_time_ns as f64 - *onset_ns as f64) * 1e-6;
        let dating_ms = (alarm.onset_time_ns as f64 - *onset_ns as f64) * 1e-6;
        eprintln!(
            "change to {to} deg: detected {latency_ms:.0} ms after onset, dated {dating_ms:+.0} ms"
        );
        assert!(
            (0.0..150.0).contains(&latency_ms),
            "detected after {latency_ms} ms"
        );
        assert!(dating_ms.abs() < 100.0, "onset dated {dating_ms} ms off");
        let settled = seen
            .iter()
            .find(|s| s.settled == 1 && s.header.sample_time_ns > alarm.header.sample_time_ns)
            .expect("settled again");
        let phi_deg = settled.phi_l_rad.to_degrees();
        assert!(
            (phi_deg - to).abs() < 4.0,
            "settled at {phi_deg} deg, not {to}"
        );
    }
}
