//! `capstan bench` end to end: each benchmark runs its real processes and
//! reports every figure it promises. Timing is not judged here (the
//! machine is shared; BENCHMARKS.md has the figures) beyond bounds no
//! working loop comes near: that each figure was measured, of the samples
//! it names, on one clock, and that the figures derived from others agree
//! with them.

use std::process::Command;

/// One bench at a time, as each is meant to run: `bench zenoh` times
/// zenoh with nothing else running, and beside `bench loop`'s systems its
/// congestion-dropping publisher lost a put on a loaded 2-core host.
static ONE_BENCH: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn bench(args: &[&str], json: &std::path::Path) -> serde_json::Value {
    let _one = ONE_BENCH.lock().unwrap_or_else(|e| e.into_inner());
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

/// The `key` of each entry of a report's list, in order.
fn names<'a>(entries: &'a [serde_json::Value], key: &str) -> Vec<&'a str> {
    entries.iter().map(|e| e[key].as_str().unwrap()).collect()
}

/// A distribution of `samples` measured latencies or deviations: every
/// figure there, none of them zero where a wait was timed (a missing stamp
/// reads as 0), and none as long as a second, which a sample of a 1 kHz
/// loop only shows when stamped on another clock or in other units.
fn summary_is_whole(s: &serde_json::Value, what: &str, samples: std::ops::RangeInclusive<u64>) {
    let at = |key: &str| {
        s[key]
            .as_u64()
            .unwrap_or_else(|| panic!("{what}: no {key} in {s}"))
    };
    assert!(
        samples.contains(&at("samples")),
        "{what}: not {samples:?} samples in {s}"
    );
    for key in ["p50_ns", "p99_ns", "p999_ns", "max_ns"] {
        assert!(at(key) < 1_000_000_000, "{what}: {key} in {s}");
    }
    assert!(s["mean_ns"].as_f64().unwrap() > 0.0, "{what}: {s}");
}

/// A latency: no message arrives in the instant it was sent.
fn latency_is_whole(s: &serde_json::Value, what: &str, samples: std::ops::RangeInclusive<u64>) {
    summary_is_whole(s, what, samples);
    assert!(s["p50_ns"].as_u64() > Some(0), "{what}: {s}");
}

/// The loop's own figures: a period deviation for each cycle seen, a
/// frame-to-command time for each or a missed deadline, and its period
/// within 1 ms of 1 ms in at least half its cycles.
fn loop_is_whole(report: &serde_json::Value, what: &str) {
    let cycles = report["cycles"].as_u64().unwrap();
    let misses = report["deadline_misses"].as_u64().unwrap();
    let jitter = &report["period_jitter"];
    summary_is_whole(jitter, what, cycles..=cycles);
    assert!(
        jitter["p50_ns"].as_u64() < Some(1_000_000),
        "{what}: {jitter}"
    );
    let unseen = report["unseen_samples"].as_u64().unwrap();
    let answered = cycles.saturating_sub(misses)..=cycles + 1 + unseen;
    latency_is_whole(&report["frame_to_command"], what, answered);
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
    assert_eq!(
        names(transports, "transport"),
        ["iceoryx2-event", "iceoryx2-poll", "unix-socket", "pipe"]
    );
    for t in transports {
        let name = t["transport"].as_str().unwrap();
        assert_eq!(t["lost"], 0, "{name} lost samples");
        latency_is_whole(&t["one_way"], name, 300..=300);
    }
    // The ratios are of the figures above.
    let p = |i: usize, key: &str| transports[i]["one_way"][key].as_u64().unwrap() as f64;
    let ratios = &report["ratios"];
    for (ratio, of) in [
        (
            "unix_socket_p50_over_iceoryx2_event_p50",
            p(2, "p50_ns") / p(0, "p50_ns"),
        ),
        (
            "unix_socket_p99_over_iceoryx2_event_p99",
            p(2, "p99_ns") / p(0, "p99_ns"),
        ),
        (
            "pipe_p50_over_iceoryx2_event_p50",
            p(3, "p50_ns") / p(0, "p50_ns"),
        ),
        (
            "pipe_p99_over_iceoryx2_event_p99",
            p(3, "p99_ns") / p(0, "p99_ns"),
        ),
    ] {
        let r = ratios[ratio].as_f64().unwrap();
        assert!((r - of).abs() < 1e-9 * of, "{ratio}: {r}, not {of}");
    }
    let path = &report["frame_to_command"];
    loop_is_whole(path, "frame to command");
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
    assert_eq!(
        names(setups, "setup"),
        [
            "default",
            "gateway",
            "viz",
            "fifo",
            "fifo+gateway",
            "fifo+viz",
            "hog",
            "fifo+hog"
        ]
    );
    let cpus = report["machine"]["cpus"].as_f64().unwrap();
    for s in setups {
        let name = s["setup"].as_str().unwrap();
        ran_through(s, 1.0);
        loop_is_whole(s, name);
        let processes = s["processes"].as_array().unwrap();
        let beside = s["beside"].as_str().unwrap();
        let expected: Vec<&str> = msgs::graph::process_names()
            .filter(|p| {
                let process = msgs::graph::process(p).unwrap();
                !process.optional
                    || (*p == "gateway" && beside == "gateway")
                    || (*p == "viz" && beside == "live_view")
            })
            .collect();
        if beside == "live_view" {
            // The client read what the view sent: some 900 messages a second.
            let read = s["viewer_messages"].as_u64().unwrap();
            assert!(
                read > 100,
                "{name}: the Foxglove client read {read} messages"
            );
        }
        assert_eq!(names(processes, "name"), expected, "{name}");
        for p in processes {
            assert!(p["rss_kib"].as_u64().unwrap() > 0, "{name}: {p}");
            let cpu = p["cpu_percent"].as_f64().unwrap();
            assert!(cpu <= 100.0 * cpus, "{name}: {p}");
            // The processes that work every 1 ms cannot have used none.
            if ["rig-sim", "motor-io", "controller"].contains(&p["name"].as_str().unwrap()) {
                assert!(cpu > 0.0, "{name}: {p}");
            }
        }
    }
}

#[test]
fn zenoh_times_every_put_to_its_callback() {
    let dir = testkit::scratch_dir("bench-zenoh");
    let report = bench(
        &["zenoh", "--messages", "200", "--hz", "200"],
        &dir.join("zenoh.json"),
    );
    assert_eq!(report["messages"], 200);
    // Over TLS on loopback nothing is lost: each put is timed.
    latency_is_whole(&report["put_to_callback"], "zenoh", 200..=200);
}
