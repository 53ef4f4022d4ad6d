//! The live system through whole-machine stalls: every process of a live
//! mixed run is stopped for 80 ms (SIGSTOP) and continued (SIGCONT), twice,
//! as this shared host froze them once for 91 ms. The run goes on, and the
//! mixed scheme still tracks within 30 % of the offline run.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const CAPSTAN: &str = env!("CARGO_BIN_EXE_capstan");
const STALL: Duration = Duration::from_millis(80);
/// Scenario times of the stalls, s.
const STALLS_AT_S: [f64; 2] = [6.0, 13.0];
const DURATION_S: &str = "20";

/// The processes whose command line names `domain`, and `also`.
fn processes_of(domain: &str, also: u32) -> Vec<libc::pid_t> {
    let needle = format!("\0{domain}\0");
    let mut pids = vec![also as libc::pid_t];
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Some(pid) = entry.file_name().to_str().and_then(|s| s.parse().ok()) else {
            continue;
        };
        let cmdline = std::fs::read(entry.path().join("cmdline")).unwrap_or_default();
        let cmdline = format!("\0{}", String::from_utf8_lossy(&cmdline));
        if cmdline.contains(&needle) && pid != also as libc::pid_t {
            pids.push(pid);
        }
    }
    pids
}

/// Stops every process in `pids` for `STALL`, then continues them.
fn stall(pids: &[libc::pid_t]) {
    for &p in pids {
        // SAFETY: plain signal to a process of this test's run.
        unsafe { libc::kill(p, libc::SIGSTOP) };
    }
    std::thread::sleep(STALL);
    for &p in pids {
        // SAFETY: as above.
        unsafe { libc::kill(p, libc::SIGCONT) };
    }
}

/// Time 0 of the live run in `domain`: the epoch its truth samples carry.
fn run_epoch_ns(domain: &str) -> u64 {
    let node = node::open_node(&node::Domain::new(domain).unwrap(), "test-stalls").unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Ok(truth) = msgs::subscriber::<msgs::Truth>(&node, msgs::service::TRUTH) {
            loop {
                if let Ok(Some(t)) = truth.receive() {
                    return t.run_epoch_ns;
                }
                assert!(Instant::now() < deadline, "no truth/state in {domain}");
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        assert!(Instant::now() < deadline, "no truth/state in {domain}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn stalls_of_every_process_do_not_stop_the_run_or_spoil_the_mixed_scheme() {
    testkit::sibling_binary(CAPSTAN, "rig-sim");
    let dir = testkit::scratch_dir("live-stalls");
    let json = dir.join("live.json");
    let experiment = Command::new(CAPSTAN)
        .current_dir(&dir)
        .args(["experiment", "--live", "--scheme", "mixed"])
        .args(["--duration", DURATION_S])
        .args(["--json", &json.to_string_lossy()])
        .args(["--log", &dir.join("run.mcap").to_string_lossy()])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let domain = format!("exp{}", experiment.id());
    let epoch_ns = run_epoch_ns(&domain);
    let mut stalled = 0;
    for at_s in STALLS_AT_S {
        let at_ns = epoch_ns + (at_s * 1e9) as u64;
        std::thread::sleep(Duration::from_nanos(
            at_ns.saturating_sub(node::monotonic_ns()),
        ));
        let pids = processes_of(&domain, experiment.id());
        stall(&pids);
        stalled = stalled.max(pids.len());
    }
    let out = experiment.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{stdout}");
    assert!(out.status.success(), "the experiment failed: {stdout}");
    // capstan, rig-sim, motor-io, ads, change-detector, reference,
    // controller, logger.
    assert!(stalled >= 8, "stopped {stalled} processes");
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let gap_s = report["truth"][0]["pace"]["largest_gap_s"]
        .as_f64()
        .unwrap();
    assert!(
        gap_s >= 0.07,
        "the stalls fell inside the run: gap {gap_s} s"
    );
    let mse = |section: &serde_json::Value| section[0]["mse_mm2"].as_f64().unwrap();
    let (live, offline) = (mse(&report["schemes"]), mse(&report["offline"]["schemes"]));
    assert!(
        (live - offline).abs() <= 0.3 * offline,
        "mixed through two stalls: live MSE {live} vs offline {offline} mm^2"
    );
}
