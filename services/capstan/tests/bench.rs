//! `capstan bench` end to end: each benchmark runs its real processes and
//! reports every figure it promises. Timing is not judged here (the
//! machine is shared; BENCHMARKS.md has the figures), only that each was
//! measured: samples arrived, none was lost, the JSON is complete.

use std::process::Command;

fn bench(args: &[&str], json: &std::path::Path) -> serde_json::Value {
    testkit::sibling_binary(env!("CARGO_BIN_EXE_capstan"), "rig-sim");
    let out = Command::new(env!("CARGO_BIN_EXE_capstan"))
        .arg("bench")
        .args(args)
        .arg("--json")
        .arg(json)
        .output()
        .expect("capstan runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&std::fs::read(json).unwrap()).unwrap()
}

fn summary_is_whole(s: &serde_json::Value, what: &str) {
    for key in ["p50_ns", "p99_ns", "p999_ns", "max_ns"] {
        assert!(s[key].as_u64().is_some(), "{what}: no {key} in {s}");
    }
    assert!(s["p50_ns"].as_u64() <= s["p99_ns"].as_u64(), "{what}: {s}");
    assert!(s["p99_ns"].as_u64() <= s["max_ns"].as_u64(), "{what}: {s}");
}

/// The 1 kHz loop ran through its window, not stopping early: at least a
/// quarter of the cycles the CPU the hypervisor left would allow. How many
/// it gets is BENCHMARKS.md's, not this test's: under steal it loses more
/// than its share (CI runs' loops got 50 % of them at 40 % steal, 48 % at
/// 44 %).
fn ran_through(report: &serde_json::Value, seconds: f64) {
    let steal = report["steal_percent"]
        .as_f64()
        .unwrap_or(0.0)
        .clamp(0.0, 100.0);
    let floor = 0.25 * 1000.0 * seconds * (1.0 - steal / 100.0);
    let cycles = report["cycles"].as_u64().unwrap() as f64;
    assert!(
        cycles > floor,
        "{cycles} cycles, under {floor:.0}: {report}"
    );
}

#[test]
fn ipc_measures_every_transport_and_the_path_through_the_processes() {
    let dir = testkit::scratch_dir("bench-ipc");
    let report = bench(
        &["ipc", "--messages", "300", "--loop-seconds", "2"],
        &dir.join("ipc.json"),
    );
    let transports = report["transports"].as_array().unwrap();
    let names: Vec<&str> = transports
        .iter()
        .map(|t| t["transport"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["iceoryx2-event", "iceoryx2-poll", "unix-socket", "pipe"]
    );
    for t in transports {
        let name = t["transport"].as_str().unwrap();
        assert_eq!(t["lost"], 0, "{name} lost samples");
        assert_eq!(t["one_way"]["samples"], 300, "{name}");
        summary_is_whole(&t["one_way"], name);
    }
    assert!(report["ratios"]["unix_socket_p99_over_iceoryx2_event_p99"].is_f64());
    let path = &report["frame_to_command"];
    summary_is_whole(&path["frame_to_command"], "frame to command");
    ran_through(path, 2.0);
    assert_eq!(
        report["payload_bytes"].as_u64().unwrap() as usize,
        std::mem::size_of::<msgs::MotorState>()
    );
}

#[test]
fn loop_reports_each_setup_and_every_process() {
    let dir = testkit::scratch_dir("bench-loop");
    let report = bench(&["loop", "--seconds", "1"], &dir.join("loop.json"));
    let setups = report["setups"].as_array().unwrap();
    let names: Vec<&str> = setups
        .iter()
        .map(|s| s["setup"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["default", "fifo", "hog", "fifo+hog"]);
    for s in setups {
        let name = s["setup"].as_str().unwrap();
        ran_through(s, 1.0);
        summary_is_whole(&s["period_jitter"], name);
        summary_is_whole(&s["frame_to_command"], name);
        assert!(s["deadline_misses"].is_u64(), "{name}");
        let processes = s["processes"].as_array().unwrap();
        assert_eq!(processes.len(), 7, "{name}: {processes:?}");
        for p in processes {
            assert!(p["rss_kib"].as_u64().unwrap() > 0, "{name}: {p}");
            assert!(p["cpu_percent"].as_f64().unwrap() >= 0.0, "{name}: {p}");
        }
    }
}
