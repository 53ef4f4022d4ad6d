//! `rig-sim` as a process: its board appears on a pseudo-terminal at the
//! configured path, follows position commands, relaxes when they stop,
//! serves a client that comes back, and exits cleanly on SIGTERM.

use board::{AxisOrder, AxisSetpoint, FrameDecoder, Message, AXES, MAX_WIRE};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use testkit::Proc;

/// rig-sim with its board's port at a private path.
fn start(tag: &str) -> (testkit::ScratchDir, Proc, PathBuf) {
    let dir = testkit::scratch_dir(&format!("rigsim-{tag}"));
    let link = dir.join("board.tty");
    let domain = format!("t{}{tag}", std::process::id());
    let rig = Proc::spawn(
        std::path::Path::new(env!("CARGO_BIN_EXE_rig-sim")),
        &["--domain", &domain, "--link", &link.to_string_lossy()],
    );
    testkit::wait_for_path(&link, "rig-sim");
    (dir, rig, link)
}

/// Reads state frames for `duration`, sending `command` (if any) every 1 ms.
fn exchange(
    port: &mut dyn serialport::SerialPort,
    command: Option<i32>,
    duration: Duration,
) -> Vec<board::BoardState> {
    let mut decoder = FrameDecoder::new();
    let mut states = vec![];
    let mut buf = [0u8; 4096];
    let mut out = [0u8; MAX_WIRE];
    let start = Instant::now();
    let mut seq = 0u16;
    while start.elapsed() < duration {
        if let Some(counts) = command {
            seq = seq.wrapping_add(1);
            let msg = Message::Command {
                seq,
                axes: [AxisOrder::Position(AxisSetpoint {
                    position_m: board::scale::chi_in_m(i64::from(counts)),
                    tension_ff_n: 0.0,
                }); AXES],
            };
            let n = board::encode(&msg, &mut out);
            port.write_all(&out[..n]).unwrap();
        }
        if let Ok(n) = port.read(&mut buf) {
            decoder.push_all(&buf[..n], |r| {
                if let Ok(Message::State(s)) = r {
                    states.push(s);
                }
            });
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    states
}

#[test]
fn the_emulated_board_follows_commands_and_relaxes_without_them() {
    let (_dir, rig, link) = start("a");
    let mut port = serialport::new(link.to_string_lossy(), board::DEFAULT_BAUD)
        .timeout(Duration::from_millis(2))
        .open()
        .expect("the board's port opens like a real one");
    port.clear(serialport::ClearBuffer::Input).unwrap();
    // 3 mm of tendon in encoder counts (about 7.7 um per count).
    let target = board::scale::encoder_count(3e-3) as i32;
    let states = exchange(port.as_mut(), Some(target), Duration::from_millis(600));
    assert!(
        states.len() > 300,
        "about one state per ms, got {}",
        states.len()
    );
    let last = states.last().unwrap();
    assert!(!last.flags.has(board::BoardFlags::HEARTBEAT_TIMEOUT));
    assert!(last.ack_seq > 0, "commands are acknowledged");
    let reached = last.axes[0].encoder_count;
    assert!(
        (reached - target).abs() < target / 10,
        "encoder {reached} vs target {target}"
    );
    // Silence: after 50 ms the board relaxes toward rest.
    let states = exchange(port.as_mut(), None, Duration::from_millis(400));
    let last = states.last().unwrap();
    assert!(last.flags.has(board::BoardFlags::HEARTBEAT_TIMEOUT));
    assert!(
        last.axes[0].encoder_count < target / 2,
        "relaxed to {}",
        last.axes[0].encoder_count
    );
    // The client goes: the next finds a fresh pseudo-terminal (the old
    // slave keeps the exclusive lock only root could break).
    let first = std::fs::read_link(&link).unwrap();
    drop(port);
    let deadline = Instant::now() + Duration::from_secs(2);
    while std::fs::read_link(&link).ok().as_ref() == Some(&first) {
        assert!(
            Instant::now() < deadline,
            "no fresh pseudo-terminal after the client left"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut port = serialport::new(link.to_string_lossy(), board::DEFAULT_BAUD)
        .timeout(Duration::from_millis(2))
        .open()
        .expect("the fresh port opens");
    let states = exchange(port.as_mut(), Some(target), Duration::from_millis(100));
    assert!(
        states.len() > 30,
        "a restarted client is served: {} states",
        states.len()
    );
    drop(port);
    let status = rig.terminate();
    assert!(status.success(), "clean exit on SIGTERM: {status}");
    assert!(
        link.symlink_metadata().is_err(),
        "the link is removed at exit"
    );
}
