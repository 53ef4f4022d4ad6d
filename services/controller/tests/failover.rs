//! Two controller instances, the real processes: a primary that commands
//! and a `--standby` shadow. A planned handover (`capstan switch
//! --instance`) is seamless; a SIGKILLed primary makes `motor-io` hold
//! within 20 ms of its last command (from the logged timestamps) and the
//! standby takes over, continuing from the primary's last command. A
//! holder that sends invalid commands (played by `capstan fault commands`)
//! is refused and held, and a healthy instance takes the lease from it.

use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};
use testkit::{LiveRig, Proc, Start};

/// One rig at a time: the tests time holds in milliseconds, and three rigs
/// side by side (18 processes, six of them spinning at 1 kHz, on this
/// 2-core host) stalled a controller for over a command timeout, which no
/// handover could prevent.
static ONE_RIG_AT_A_TIME: Mutex<()> = Mutex::new(());

fn binary(name: &str) -> PathBuf {
    testkit::sibling_binary(env!("CARGO_BIN_EXE_controller"), name)
}

fn id(name: &str) -> u64 {
    msgs::InstanceName::parse(name).unwrap().id()
}

/// rig-sim, motor-io, reference, logger, and the two instances.
struct Rig {
    live: LiveRig,
    log: PathBuf,
    /// The log's folder, removed after the processes stop.
    _dir: testkit::ScratchDir,
    /// Held until the rig is gone.
    _alone: MutexGuard<'static, ()>,
}

impl Rig {
    fn start(tag: &str) -> Self {
        // A test that failed while holding it leaves it poisoned, not wrong.
        let alone = ONE_RIG_AT_A_TIME
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        let dir = testkit::scratch_dir(tag);
        let log = dir.join("run.mcap");
        let log_s = log.to_string_lossy().to_string();
        let live = LiveRig::system(
            env!("CARGO_BIN_EXE_controller"),
            tag,
            None,
            &[
                Start::new("rig-sim", &[]),
                Start::new("motor-io", &[]),
                Start::new("reference", &[]),
                Start::new("logger", &["--out", &log_s]),
                Start::labelled("controller", "primary", &["--instance", "primary"]),
                Start::labelled(
                    "controller",
                    "standby",
                    &["--instance", "standby", "--standby"],
                ),
            ],
        );
        Self {
            live,
            log,
            _dir: dir,
            _alone: alone,
        }
    }

    /// The rig's iceoryx2 domain.
    fn domain(&self) -> String {
        self.live.domain.clone()
    }

    fn take(&mut self, name: &str) -> Proc {
        self.live.take(name)
    }

    /// Stops everything (the logger finishes its file) and reads the log.
    fn stop_and_read(self) -> Vec<(String, serde_json::Value)> {
        let _dir = self.live.stop();
        let bytes = std::fs::read(&self.log).unwrap();
        mcap_log::read(&bytes)
            .unwrap()
            .messages
            .into_iter()
            .map(|m| (m.topic, serde_json::from_slice(&m.json).unwrap()))
            .collect()
    }
}

/// Waits until `motor/state` names `instance` as the lease holder.
fn wait_for_holder(tag: &str, instance: &str, within: Duration) {
    let node = node::open_node(&node::Domain::new(tag).unwrap(), "test-observer").unwrap();
    let states = msgs::subscriber::<msgs::MotorState>(&node, msgs::service::MOTOR_STATE).unwrap();
    let deadline = Instant::now() + within;
    loop {
        while let Ok(Some(s)) = states.receive() {
            if s.lease_instance_id == id(instance) {
                return;
            }
        }
        assert!(Instant::now() < deadline, "{instance} never held the lease");
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn commands_of<'a>(
    log: &'a [(String, serde_json::Value)],
    instance: &str,
) -> impl Iterator<Item = &'a serde_json::Value> + 'a {
    let wanted = id(instance);
    log.iter()
        .filter(|(t, _)| t == msgs::service::MOTOR_COMMAND.name)
        .map(|(_, v)| v)
        .filter(move |v| v["instance_id"].as_u64() == Some(wanted))
}

fn stamp(v: &serde_json::Value) -> u64 {
    v["header"]["sample_time_ns"].as_u64().unwrap()
}

fn position_mm(v: &serde_json::Value) -> f64 {
    v["axes"][0]["position_m"].as_f64().unwrap() * 1e3
}

fn holding(v: &serde_json::Value) -> bool {
    v["io_flags"].as_u64().unwrap() & u64::from(msgs::MotorState::HOLDING) != 0
}

#[test]
fn a_sigkilled_primary_holds_the_tendon_within_20_ms_and_the_standby_takes_over() {
    let tag = format!("fo{}", std::process::id());
    let mut rig = Rig::start(&tag);
    let tag = rig.domain();
    wait_for_holder(&tag, "primary", Duration::from_secs(15));
    std::thread::sleep(Duration::from_secs(1));
    rig.take("primary").kill();
    wait_for_holder(&tag, "standby", Duration::from_secs(5));
    std::thread::sleep(Duration::from_millis(500));
    let log = rig.stop_and_read();

    let last = commands_of(&log, "primary")
        .last()
        .expect("primary commanded")
        .clone();
    let first_hold = log
        .iter()
        .filter(|(t, v)| {
            t == msgs::service::MOTOR_STATE.name && stamp(v) > stamp(&last) && holding(v)
        })
        .map(|(_, v)| stamp(v))
        .next()
        .expect("motor-io held after the primary died");
    let hold_ms = (first_hold - stamp(&last)) as f64 * 1e-6;
    eprintln!("motor-io held {hold_ms:.2} ms after the primary's last command");
    assert!(hold_ms <= 20.0, "held {hold_ms} ms after the last command");

    let first = commands_of(&log, "standby")
        .find(|v| stamp(v) > stamp(&last))
        .expect("the standby commanded");
    let takeover_ms = (stamp(first) - stamp(&last)) as f64 * 1e-6;
    let jump_mm = (position_mm(first) - position_mm(&last)).abs();
    eprintln!("standby commanded {takeover_ms:.1} ms later, {jump_mm:.3} mm from the last command");
    assert!(takeover_ms < 500.0, "took {takeover_ms} ms");
    assert!(jump_mm < 0.2, "the take-over jumped {jump_mm} mm");
}

#[test]
fn a_planned_handover_is_seamless() {
    let tag = format!("ho{}", std::process::id());
    let rig = Rig::start(&tag);
    let tag = rig.domain();
    wait_for_holder(&tag, "primary", Duration::from_secs(15));
    std::thread::sleep(Duration::from_millis(500));
    testkit::succeed(std::process::Command::new(binary("capstan")).args([
        "switch",
        "--instance",
        "standby",
        "--domain",
        &tag,
    ]));
    wait_for_holder(&tag, "standby", Duration::from_secs(2));
    std::thread::sleep(Duration::from_millis(500));
    let log = rig.stop_and_read();

    let first = commands_of(&log, "standby")
        .next()
        .expect("the standby commanded")
        .clone();
    let before: Vec<_> = commands_of(&log, "primary")
        .filter(|v| stamp(v) < stamp(&first))
        .collect();
    let last = *before.last().unwrap();
    let jump_mm = (position_mm(&first) - position_mm(last)).abs();
    assert!(jump_mm < 0.1, "the handover jumped {jump_mm} mm");
    // motor-io never held across the handover: the set-point went straight
    // from the old holder's last command to the new holder's commands. The
    // window is the handover (from the primary's last command until the
    // standby has commanded for a few timeouts), not the time around it: a
    // hold before it is a stall of the primary on a loaded machine, which
    // the handover neither causes nor could prevent.
    let timeout_ns = (guard::Limits::default().command_timeout_s * 1e9) as u64;
    let window_ns = stamp(last)..stamp(&first) + 3 * timeout_ns;
    let held = log
        .iter()
        .filter(|(t, v)| {
            t == msgs::service::MOTOR_STATE.name && window_ns.contains(&stamp(v)) && holding(v)
        })
        .count();
    if held > 0 {
        let mut last_lease = None;
        let mut last_inst = None;
        for (t, v) in &log {
            let dt = (stamp(v) as f64 - stamp(&first) as f64) * 1e-6;
            if t == msgs::service::MOTOR_STATE.name {
                let l = (v["lease_instance_id"].as_u64(), holding(v));
                if Some(l) != last_lease {
                    eprintln!(
                        "{dt:9.3} ms state lease {:?} holding {}",
                        l.0.map(|x| x % 1000),
                        l.1
                    );
                    last_lease = Some(l);
                }
            } else if t == msgs::service::MOTOR_COMMAND.name {
                let i = v["instance_id"].as_u64().map(|x| x % 1000);
                if i != last_inst {
                    eprintln!("{dt:9.3} ms command from {i:?} epoch {}", v["lease_epoch"]);
                    last_inst = i;
                }
            }
        }
    }
    assert_eq!(held, 0, "{held} holding cycles around the handover");
    // The primary is a shadow now: it sends nothing more.
    let after = commands_of(&log, "primary").filter(|v| stamp(v) > stamp(&first) + 5_000_000);
    assert_eq!(after.count(), 0, "the old holder kept commanding");
}

#[test]
fn a_holder_sending_invalid_commands_is_held_and_a_healthy_instance_takes_over() {
    for kind in ["nan", "absurd"] {
        let tag = format!("bad{kind}{}", std::process::id());
        let rig = Rig::start(&tag);
        let tag = rig.domain();
        wait_for_holder(&tag, "primary", Duration::from_secs(15));
        std::thread::sleep(Duration::from_millis(500));
        let out = testkit::succeed(
            std::process::Command::new(binary("capstan"))
                .args(["fault", "commands", kind, "--for-s", "1", "--domain", &tag]),
        );
        let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        eprintln!("{kind}: {r}");
        let log = rig.stop_and_read();
        assert_eq!(r["lease_granted"], true, "{kind}: {r}");
        assert!(r["rejected_commands"].as_u64().unwrap() > 0, "{kind}: {r}");
        assert!(r["states_rejecting"].as_u64().unwrap() > 0, "{kind}: {r}");
        // motor-io holds 10 ms after the last valid command, the instances
        // fail over after 20 held cycles: tens of ms, with a margin.
        let lost_s = r["lease_lost_after_s"]
            .as_f64()
            .expect("a healthy instance took over");
        assert!(lost_s < 0.5, "{kind}: took {lost_s} s");
        // Never toward the command: 1 m, clamped, would have run the tendon
        // toward the end of its stroke at the 0.1 m/s slew limit until the
        // failover (3 mm in 30 ms). What it does move is the servo settling
        // on the last valid command (0.2 mm here).
        let moved_m = r["largest_motion_while_holding_m"].as_f64().unwrap();
        assert!(moved_m < 1e-3, "{kind}: moved {moved_m} m");
        let healthy = ["primary", "standby"]
            .iter()
            .map(|i| {
                commands_of(&log, i)
                    .filter(|v| position_mm(v).is_finite())
                    .count()
            })
            .sum::<usize>();
        assert!(healthy > 0);
        let broken_from = commands_of(&log, "fault-broken").map(stamp).min().unwrap();
        let commanding_again = log.iter().any(|(t, v)| {
            let holder = v["lease_instance_id"].as_u64();
            t == msgs::service::MOTOR_STATE.name
                && stamp(v) > broken_from
                && [Some(id("primary")), Some(id("standby"))].contains(&holder)
                && !holding(v)
        });
        assert!(
            commanding_again,
            "{kind}: a healthy instance commands again"
        );
    }
}
