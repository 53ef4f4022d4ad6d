//! The teleop process with the reference process, driven through a FIFO
//! that stands in for `/dev/input/js0`: teleoperation starts in FAULT with
//! no device, DISABLED once one opens; enabled, it takes the reference's
//! lease, and the system's reference follows the stick only while the
//! deadman is held, holds within a cycle when it is released, holds
//! through an unplug (FAULT) and a replug (DISABLED, no jump), skips bytes
//! that are no events, notices the lease lost when reference restarts, and
//! fades back to the generator when disabled.

use std::io::Write;
use std::time::{Duration, Instant};
use teleop::{JsEvent, JsKind};
use testkit::{LiveRig, Start};

type Ipc = iceoryx2::prelude::ipc::Service;

/// What the test sees of the system.
struct Watch {
    _node: iceoryx2::node::Node<Ipc>,
    references: iceoryx2::port::subscriber::Subscriber<Ipc, msgs::Reference, ()>,
    states: iceoryx2::port::subscriber::Subscriber<Ipc, msgs::TeleopState, ()>,
    commands: iceoryx2::port::client::Client<Ipc, msgs::TeleopCommand, (), msgs::TeleopReply, ()>,
    /// Every reference sample seen: (time ns, DOF 1 and 2 m).
    seen: Vec<(u64, [f64; 2])>,
    state: Option<msgs::TeleopState>,
}

impl Watch {
    fn open(domain: &str) -> Self {
        let node = node::open_node(&node::Domain::new(domain).unwrap(), "test-observer").unwrap();
        Self {
            references: msgs::subscriber(&node, msgs::service::REFERENCE).unwrap(),
            states: msgs::subscriber(&node, msgs::service::TELEOP_STATE).unwrap(),
            commands: msgs::client(&node, msgs::service::TELEOP_COMMAND).unwrap(),
            _node: node,
            seen: vec![],
            state: None,
        }
    }

    fn poll(&mut self) {
        while let Ok(Some(r)) = self.references.receive() {
            self.seen.push((r.header.sample_time_ns, r.chi_ref_m));
        }
        while let Ok(Some(s)) = self.states.receive() {
            self.state = Some(*s);
        }
    }

    /// Watches for `d`, with `each` called every 10 ms.
    fn run(&mut self, d: Duration, mut each: impl FnMut()) {
        let start = Instant::now();
        while start.elapsed() < d {
            each();
            self.poll();
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn until(&mut self, what: &str, within: Duration, done: impl Fn(&msgs::TeleopState) -> bool) {
        let start = Instant::now();
        while !self.state.as_ref().is_some_and(&done) {
            assert!(
                start.elapsed() < within,
                "{what}: not within {within:?}: {:?}",
                self.state
            );
            self.poll();
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    fn command(&mut self, command: u8) -> msgs::TeleopReply {
        let pending = self
            .commands
            .send_copy(msgs::TeleopCommand { command })
            .unwrap();
        let start = Instant::now();
        loop {
            if let Ok(Some(reply)) = pending.receive() {
                return *reply;
            }
            assert!(
                start.elapsed() < Duration::from_secs(2),
                "no reply to {command}"
            );
            self.poll();
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// The reference samples from `from` on: how far the reference went
    /// per DOF, and its largest step between samples (m).
    fn since(&self, from: usize) -> ([f64; 2], f64) {
        let s = &self.seen[from..];
        let moved = [0, 1].map(|d| s.last().unwrap().1[d] - s[0].1[d]);
        let step = s
            .windows(2)
            .flat_map(|w| (0..2).map(move |d| (w[1].1[d] - w[0].1[d]).abs()))
            .fold(0.0, f64::max);
        (moved, step)
    }
}

fn event(kind: JsKind, number: u8, value: i16, init: bool) -> [u8; 8] {
    JsEvent {
        time_ms: 0,
        value,
        kind,
        init,
        number,
    }
    .to_bytes()
}

/// The gamepad mapping's stick and buttons, as the device writes them.
fn stick(x: f64, deadman: bool) -> Vec<u8> {
    let mut b = event(JsKind::Axis, 0, (x * 32767.0) as i16, false).to_vec();
    b.extend(event(JsKind::Axis, 1, 0, false));
    b.extend(event(JsKind::Button, 4, i16::from(deadman), false));
    b
}

fn plug(fifo: &std::path::Path) -> std::fs::File {
    let mut device = std::fs::OpenOptions::new().write(true).open(fifo).unwrap();
    let mut init = event(JsKind::Axis, 0, 0, true).to_vec();
    init.extend(event(JsKind::Axis, 1, 0, true));
    init.extend(event(JsKind::Button, 4, 0, true));
    init.extend(event(JsKind::Button, 5, 0, true));
    device.write_all(&init).unwrap();
    device
}

#[test]
fn the_operator_drives_the_systems_reference_only_with_the_deadman_held() {
    let dir = testkit::scratch_dir("teleop-fifo");
    let fifo = dir.join("js0");
    assert!(std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let fifo_arg = fifo.to_string_lossy().to_string();
    let rig = LiveRig::system(
        env!("CARGO_BIN_EXE_teleop"),
        "teleop",
        None,
        &[
            Start::new("reference", &[]),
            Start::new("teleop", &["--device", &fifo_arg]),
        ],
    );
    let mut w = Watch::open(&rig.domain);
    w.until("FAULT with no device", Duration::from_secs(10), |s| {
        s.state == 3
    });
    assert_eq!(
        w.command(msgs::TeleopCommand::ENABLE).accepted,
        0,
        "enable refused without a device"
    );

    let mut device = plug(&fifo);
    w.until(
        "DISABLED once the device opens",
        Duration::from_secs(2),
        |s| s.state == 0,
    );
    assert_eq!(w.command(msgs::TeleopCommand::ENABLE).state, 1);
    w.until("leading", Duration::from_secs(2), |s| s.leading == 1);

    // Enabled, the deadman released: the generated reference no longer
    // moves the tip.
    let held_from = w.seen.len();
    w.run(Duration::from_millis(300), || {
        device.write_all(&stick(0.0, false)).unwrap()
    });
    let (moved, step) = w.since(held_from);
    assert!(
        moved == [0.0; 2] && step == 0.0,
        "held: moved {moved:?}, step {step}"
    );

    // The deadman held and the stick at half: DOF 1 moves at 1.5 mm/s.
    let driven_from = w.seen.len();
    w.run(Duration::from_millis(1000), || {
        device.write_all(&stick(0.5, true)).unwrap()
    });
    let (moved, step) = w.since(driven_from);
    assert!(
        (1.0e-3..1.6e-3).contains(&moved[0]),
        "DOF 1 moved {} mm",
        moved[0] * 1e3
    );
    assert_eq!(moved[1], 0.0);
    assert!(step < 10e-6, "a step of {step} m");

    // Released: it holds.
    device.write_all(&stick(0.5, false)).unwrap();
    w.until("the deadman's hold", Duration::from_secs(1), |s| {
        s.hold == 2
    });
    let released = w.seen.len();
    w.run(Duration::from_millis(300), || {
        device.write_all(&stick(0.5, false)).unwrap()
    });
    assert_eq!(w.since(released), ([0.0; 2], 0.0));

    // Bytes that are no events are skipped and counted.
    device.write_all(&[0xff, 0x13, 0x37]).unwrap();
    w.run(Duration::from_millis(100), || {
        device.write_all(&stick(0.0, false)).unwrap()
    });
    assert!(w.state.unwrap().skipped_bytes >= 3, "{:?}", w.state);

    // Unplugged mid-move: FAULT, and the tip holds.
    device.write_all(&stick(0.5, true)).unwrap();
    w.run(Duration::from_millis(200), || {
        device.write_all(&stick(0.5, true)).unwrap()
    });
    drop(device);
    w.until("FAULT when unplugged", Duration::from_secs(1), |s| {
        s.state == 3
    });
    let unplugged = w.seen.len();
    w.run(Duration::from_millis(300), || {});
    assert_eq!(w.since(unplugged), ([0.0; 2], 0.0));

    // Plugged back: DISABLED, no jump; enabled again it holds until the
    // deadman is held.
    let mut device = plug(&fifo);
    w.until("DISABLED when back", Duration::from_secs(2), |s| {
        s.state == 0
    });
    assert_eq!(w.command(msgs::TeleopCommand::ENABLE).state, 1);
    w.run(Duration::from_millis(300), || {
        device.write_all(&stick(0.5, false)).unwrap()
    });
    assert_eq!(w.since(unplugged), ([0.0; 2], 0.0));

    // The reference process restarted while teleop leads: the new one
    // knows no holder, and teleop, seeing its id gone from the system's
    // reference, is DISABLED (not leading) until enabled again; then it
    // leads again.
    let mut rig = rig;
    rig.kill("reference");
    rig.start_one(Start::new("reference", &[]));
    w.until(
        "DISABLED after the lease was lost",
        Duration::from_secs(5),
        |s| s.state == 0 && s.leading == 0,
    );
    assert_eq!(w.command(msgs::TeleopCommand::ENABLE).state, 1);
    w.until("leading again", Duration::from_secs(3), |s| s.leading == 1);

    // Disabled: the generator's reference again, through a fade.
    assert_eq!(w.command(msgs::TeleopCommand::DISABLE).state, 0);
    let handed = w.seen.len();
    w.run(Duration::from_millis(2000), || {});
    let (moved, step) = w.since(handed);
    assert!(moved != [0.0; 2], "the generator's reference moves again");
    assert!(step < 20e-6, "a jump of {step} m in the hand-back");
    drop(device);
    rig.stop();
}
