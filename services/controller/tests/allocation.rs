//! Allocation discipline: once started, the `motor-io` and `controller`
//! loops allocate nothing of their own per cycle, whichever scheme runs. Both binaries count
//! allocations (a counting global allocator) and log, when they stop, the
//! count over their steady cycles: their own, and iceoryx2's apart (0.10
//! allocates a small shared state per published sample inside
//! `send_copy`/`loan`, pinned down by `shared/msgs/tests/no_allocation.rs`).
//! This test runs the loop and reads those lines.

use std::path::Path;
use std::time::{Duration, Instant};
use testkit::{LiveRig, Start};

/// `(steady_cycles, own, ipc, published)` from a service's log.
fn audit(log: &Path) -> (u64, u64, u64, u64) {
    let text = std::fs::read_to_string(log).unwrap();
    let line = text
        .lines()
        .find(|l| l.contains("allocation audit"))
        .unwrap_or_else(|| panic!("no allocation audit in {}:\n{text}", log.display()));
    let field = |name: &str| -> u64 {
        let at = line.find(&format!(" {name}=")).unwrap() + name.len() + 2;
        line[at..]
            .split(|c: char| !c.is_ascii_digit())
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    (
        field("steady_cycles"),
        field("own"),
        field("ipc"),
        field("published"),
    )
}

/// The cycle both services' audits start counting from (their warm-up).
const STEADY_FROM: u64 = 2000;

/// Waits until `motor-io` has published `cycles` states: a slow host's
/// start-up must not eat the steady cycles the audit needs.
fn until_cycles(domain: &str, cycles: u64, limit: Duration) {
    let node = node::open_node(&node::Domain::new(domain).unwrap(), "test-observer").unwrap();
    let states = msgs::subscriber::<msgs::MotorState>(&node, msgs::service::MOTOR_STATE).unwrap();
    let start = Instant::now();
    let mut seq = 0;
    while seq < cycles {
        assert!(
            start.elapsed() < limit,
            "motor-io published {seq} states in {limit:?}"
        );
        while let Ok(Some(s)) = states.receive() {
            seq = seq.max(s.header.seq);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn motor_io_and_controller_loops_allocate_nothing_after_start_up() {
    // Every scheme: adaptive and mixed on the ADS and the change detector.
    for scheme in ["feedback", "feedforward", "adaptive", "mixed"] {
        let rig = LiveRig::system(
            env!("CARGO_BIN_EXE_controller"),
            "al",
            None,
            &[
                Start::new("rig-sim", &[]),
                Start::new("motor-io", &[]),
                Start::new("ads", &[]),
                Start::new("change-detector", &[]),
                Start::new("reference", &[]),
                Start::new("controller", &["--scheme", scheme]),
            ],
        );
        // The ADS schemes start once the ADS flows: a margin for their warm-up.
        until_cycles(&rig.domain, STEADY_FROM + 4000, Duration::from_secs(60));
        let (io_log, controller_log) = (rig.log("motor-io"), rig.log("controller"));
        let _dir = rig.stop();
        for (name, log) in [("motor-io", &io_log), ("controller", &controller_log)] {
            let (cycles, own, ipc, published) = audit(log);
            eprintln!(
                "{scheme}: {name}: {own} own allocations, {ipc} in iceoryx2 for {published} published samples, in {cycles} steady cycles"
            );
            assert!(
                cycles > 1000,
                "{scheme}: {name}: only {cycles} steady cycles"
            );
            assert!(
                published >= cycles,
                "{scheme}: {name}: published {published} in {cycles} cycles"
            );
            assert_eq!(
                own, 0,
                "{scheme}: {name}: {own} allocations of its own in {cycles} cycles"
            );
        }
    }
}
