//! The live system through whole-machine stalls: every process of a live
//! mixed run is stopped (SIGSTOP) for 25 ms and continued (SIGCONT), three
//! times, as this shared host freezes them now and then. The run goes on,
//! and the mixed scheme still tracks within 30 % of the offline run, its
//! largest error within 1.5 times offline's.
//!
//! The stalls stay under the board's 50 ms heartbeat timeout: a longer one
//! makes the board relax the tendons, by design (the firmware does the
//! same when the PC falls silent), and the live experiment repeats a run
//! with such a gap. What a longer stall did to the controller's own clock
//! (it fell 41 ms behind after 91 ms) is tested in `controller`'s
//! `cycle.rs`.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const CAPSTAN: &str = env!("CARGO_BIN_EXE_capstan");
const STALL: Duration = Duration::from_millis(25);
/// Scenario times of the stalls, s.
const STALLS_AT_S: [f64; 3] = [5.0, 10.0, 15.0];
/// Seconds of the run (the `--duration` below).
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

/// The runs of the live experiment in `domain`, by the epoch (time 0) its
/// truth samples carry: a repeated run has a new one.
struct Runs {
    _node: iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
    truth: iceoryx2::port::subscriber::Subscriber<iceoryx2::service::ipc::Service, msgs::Truth, ()>,
}

impl Runs {
    fn open(domain: &str) -> Self {
        let node = node::open_node(&node::Domain::new(domain).unwrap(), "test-stalls").unwrap();
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            if let Ok(truth) = msgs::subscriber::<msgs::Truth>(&node, msgs::service::TRUTH) {
                return Self { _node: node, truth };
            }
            assert!(Instant::now() < deadline, "no truth/state in {domain}");
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// The epoch of the newest truth sample, if one arrived.
    fn newest_epoch_ns(&self) -> Option<u64> {
        let mut newest = None;
        while let Ok(Some(t)) = self.truth.receive() {
            newest = Some(t.run_epoch_ns);
        }
        newest
    }
}

#[test]
fn stalls_of_every_process_do_not_stop_the_run_or_spoil_the_mixed_scheme() {
    testkit::sibling_binary(CAPSTAN, "rig-sim");
    let dir = testkit::scratch_dir("live-stalls");
    let json = dir.join("live.json");
    let mut experiment = Command::new(CAPSTAN)
        .current_dir(&dir)
        .args(["experiment", "--live", "--scheme", "mixed"])
        .args(["--duration", DURATION_S])
        .args(["--json", &json.to_string_lossy()])
        .args(["--log", &dir.join("run.mcap").to_string_lossy()])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let domain = format!("exp{}", experiment.id());
    // Every run is stalled, a repeated one too (the experiment repeats a
    // run whose board timed out), so the kept run is a stalled one.
    let runs = Runs::open(&domain);
    let (mut stalled, mut epoch_ns) = (0, None);
    while experiment.try_wait().unwrap().is_none() {
        let Some(epoch) = runs.newest_epoch_ns().filter(|&e| Some(e) != epoch_ns) else {
            std::thread::sleep(Duration::from_millis(20));
            continue;
        };
        epoch_ns = Some(epoch);
        for at_s in STALLS_AT_S {
            let at_ns = epoch + (at_s * 1e9) as u64;
            std::thread::sleep(Duration::from_nanos(
                at_ns.saturating_sub(node::monotonic_ns()),
            ));
            let pids = processes_of(&domain, experiment.id());
            stall(&pids);
            stalled = stalled.max(pids.len());
        }
    }
    let epoch_ns = epoch_ns.expect("the run's truth samples");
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
        gap_s >= 0.02,
        "the stalls fell inside the run: gap {gap_s} s"
    );
    let log = mcap_log::read(&std::fs::read(dir.join("run.mcap")).unwrap()).unwrap();
    let timed_out = log
        .messages
        .iter()
        .filter(|m| m.topic == msgs::service::MOTOR_STATE.name)
        .filter_map(|m| serde_json::from_slice::<serde_json::Value>(&m.json).ok())
        .filter(|s| {
            let t = s["header"]["sample_time_ns"].as_u64().unwrap_or(0);
            (epoch_ns..epoch_ns + 20_000_000_000).contains(&t)
        })
        .filter(|s| s["board_flags"].as_u64().unwrap_or(0) & 1 != 0)
        .count();
    assert_eq!(
        timed_out, 0,
        "the board's heartbeat timed out during the run"
    );
    let of = |section: &serde_json::Value, key: &str| section[0][key].as_f64().unwrap();
    let (live, offline) = (&report["schemes"], &report["offline"]["schemes"]);
    let (live_mse, offline_mse) = (of(live, "mse_mm2"), of(offline, "mse_mm2"));
    assert!(
        (live_mse - offline_mse).abs() <= 0.3 * offline_mse,
        "mixed through three stalls: live MSE {live_mse} vs offline {offline_mse} mm^2"
    );
    // A stall that throws the tip shows in the largest error, which live
    // noise hardly moves (the MSE moved -5..+21 % over six live runs with
    // and without stalls, the largest error +4..+8 %): offline, a 25 ms
    // stall held the set-point the position loop had driven past the
    // target just after a dead-zone traverse, and the tip went 0.24 mm off
    // (the re-tuned gains of c6d1838). And when a stall outlasted the
    // guard's 10 ms timeout, motor-io's hold dropped the tension
    // feed-forward, the rig's catch-up ran without it, the servo sagged
    // 0.17 mm and the tip went 0.12 mm off (3 of 55 runs). With the shipped
    // gains and the hold keeping it: 0.075 mm offline, 0.067-0.079 live in
    // 25 runs.
    let (live_max, offline_max) = (
        of(live, "max_abs_error_mm"),
        of(offline, "max_abs_error_mm"),
    );
    assert!(
        live_max <= 1.5 * offline_max,
        "mixed through three stalls: largest error {live_max} mm live vs {offline_max} offline"
    );
}
