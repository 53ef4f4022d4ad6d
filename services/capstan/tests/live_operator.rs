//! The operator experiment as a user runs it: the live system driven
//! through teleop by the simulated master device replaying the shipped
//! trace, with the mixed scheme, the device unplugged mid-move and plugged
//! back. The tip tracks the operator's reference, every hold holds (a
//! deadman released with the stick still deflected among them), the
//! unplug is a FAULT whose replug needs the enable the experiment gives,
//! and every input is timed to the wire.

use std::process::Command;

const CAPSTAN: &str = env!("CARGO_BIN_EXE_capstan");
const TRACE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../data/teleop/operator-trace.csv"
);

#[test]
fn an_operator_drives_the_tip_through_holds_and_an_unplug_with_the_mixed_scheme() {
    testkit::sibling_binary(CAPSTAN, "rig-sim");
    testkit::sibling_binary(CAPSTAN, "teleop");
    let dir = testkit::scratch_dir("live-operator");
    let json = dir.join("operator.json");
    let out = testkit::succeed(
        Command::new(CAPSTAN)
            .current_dir(&dir)
            .args(["experiment", "--live", "--operator", TRACE])
            .args(["--scheme", "mixed", "--duration", "30"])
            // At 5 s the stick is held over at 0.6: mid-move.
            .args(["--unplug-at", "5", "--unplug-for", "1"])
            .args(["--json", &json.to_string_lossy()])
            .args(["--log", &dir.join("operator.mcap").to_string_lossy()]),
    );
    eprintln!("{}", String::from_utf8_lossy(&out.stdout));
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let mixed = &report["schemes"][0];
    assert_eq!(mixed["name"], "mixed");
    let rms_mm = mixed["mse_mm2"].as_f64().unwrap().sqrt();
    assert!(
        rms_mm < 0.5,
        "RMS {rms_mm} mm against the operator's reference"
    );
    let teleop = &report["teleop"];
    let holds = teleop["holds"].as_array().unwrap();
    let kinds: Vec<&str> = holds.iter().map(|h| h["kind"].as_str().unwrap()).collect();
    let at = |h: &serde_json::Value| h["at_s"].as_f64().unwrap();
    // The trace's releases and clutch in 30 s, and the unplug's two holds.
    assert_eq!(
        kinds,
        ["deadman", "fault", "disabled", "deadman", "clutch", "deadman"],
        "{holds:?}"
    );
    for h in holds {
        let drift_mm = h["drift_mm"].as_f64().unwrap();
        assert!(drift_mm < 0.1, "the tip drifted {drift_mm} mm in {h}");
    }
    assert!(
        (at(&holds[1]) - 5.0).abs() < 0.05,
        "the unplug at 5 s: {}",
        holds[1]
    );
    assert!(
        (at(&holds[5]) - 27.0).abs() < 0.05,
        "the hurried release: {}",
        holds[5]
    );
    let states: Vec<(&str, f64)> = teleop["states"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| (s["state"].as_str().unwrap(), s["at_s"].as_f64().unwrap()))
        .collect();
    let names: Vec<&str> = states.iter().map(|s| s.0).collect();
    assert_eq!(
        names,
        ["ENABLED", "FAULT", "DISABLED", "ENABLED"],
        "{states:?}"
    );
    assert!((states[2].1 - 6.0).abs() < 0.1, "back at 6 s: {states:?}");
    // Each input event of the 30 s (the stick's every 10 ms) is timed; the
    // figure itself is the benchmark's (`capstan bench teleop`).
    let wire = &teleop["input_to_wire"];
    assert!(wire["samples"].as_u64().unwrap() > 2_000, "{wire}");
    assert!(wire["p99_us"].as_f64().unwrap() > 0.0, "{wire}");
    // `capstan report` finds the session in the log and scores it as the
    // experiment did: it spans the run (from the lease, before time 0, to
    // the disable after it), so it has the same holds and near the RMS.
    let scored = dir.join("report.json");
    testkit::succeed(Command::new(CAPSTAN).args([
        "report",
        &dir.join("operator.mcap").to_string_lossy(),
        "--json",
        &scored.to_string_lossy(),
    ]));
    let scored: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&scored).unwrap()).unwrap();
    let sessions = scored["teleop_sessions"].as_array().unwrap();
    assert_eq!(sessions.len(), 1, "{sessions:?}");
    let s = &sessions[0];
    let duration_s = s["duration_s"].as_f64().unwrap();
    assert!((30.0..35.0).contains(&duration_s), "{duration_s} s");
    let reported: Vec<&str> = s["holds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|h| h["kind"].as_str().unwrap())
        .collect();
    assert_eq!(reported, kinds, "the report's holds");
    let report_rms = s["rms_mm"].as_f64().unwrap();
    assert!(
        (report_rms - rms_mm).abs() < 0.5 * rms_mm + 0.01,
        "report {report_rms} mm, experiment {rms_mm} mm"
    );
    assert!(s["input_to_wire"]["samples"].as_u64().unwrap() > 2_000);
}
