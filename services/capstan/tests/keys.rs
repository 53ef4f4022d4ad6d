//! `capstan teleop --keys` in a real terminal: the command runs on a
//! pseudo-terminal, keys are typed into it, and the FIFO it writes is read
//! as the teleop process reads its device. The terminal goes raw while it
//! runs and is given back as it was.

use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use teleop::{JsDecoder, Mapping, Master};

const CAPSTAN: &str = env!("CARGO_BIN_EXE_capstan");

/// A pseudo-terminal: the side a user types into, and the terminal itself.
fn pty() -> (std::fs::File, OwnedFd) {
    // SAFETY: plain libc calls on descriptors this function owns; each
    // result is checked before use.
    unsafe {
        let master = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY);
        assert!(master >= 0);
        assert_eq!(libc::grantpt(master), 0);
        assert_eq!(libc::unlockpt(master), 0);
        let name = libc::ptsname(master);
        assert!(!name.is_null());
        let slave = libc::open(name, libc::O_RDWR | libc::O_NOCTTY);
        assert!(slave >= 0);
        (
            std::fs::File::from_raw_fd(master),
            OwnedFd::from_raw_fd(slave),
        )
    }
}

fn local_flags(fd: i32) -> libc::tcflag_t {
    // SAFETY: `t` is filled by tcgetattr on an open terminal.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        assert_eq!(libc::tcgetattr(fd, &mut t), 0);
        t.c_lflag
    }
}

#[test]
fn keys_typed_in_a_terminal_become_the_devices_events_and_the_terminal_is_restored() {
    let dir = testkit::scratch_dir("keys");
    let fifo = dir.join("master.fifo");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let (mut typing, terminal) = pty();
    let cooked = local_flags(terminal.as_raw_fd());
    assert!(cooked & libc::ICANON != 0 && cooked & libc::ECHO != 0);
    let io = |fd: &OwnedFd| Stdio::from(fd.try_clone().unwrap());
    let mut child = Command::new(CAPSTAN)
        .args(["teleop", "--keys", "--device"])
        .arg(&fifo)
        .stdin(io(&terminal))
        .stdout(io(&terminal))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The teleop process's side: open to read, as it opens its device.
    let mut device = std::fs::File::open(&fifo).unwrap();
    let (mut decoder, mut master, mapping) = (
        JsDecoder::default(),
        Master::default(),
        Mapping::generic_gamepad(),
    );
    let mut take = |device: &mut std::fs::File, until: &dyn Fn(&Master) -> bool| {
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut buf = [0u8; 256];
        while !until(&master) {
            assert!(Instant::now() < deadline, "not within 5 s: {master:?}");
            let n = device.read(&mut buf).unwrap();
            assert!(n > 0, "the keys closed the device early");
            decoder.push(&buf[..n], |e| master.apply(e, &mapping, 0.0));
        }
        master
    };
    // The device's opening events: the axes centred, the buttons up.
    take(&mut device, &|m| m.last_event_s.is_some());
    // Raw now: no echo, no line editing.
    let raw = local_flags(terminal.as_raw_fd());
    assert_eq!(raw & (libc::ICANON | libc::ECHO), 0, "raw while it runs");
    typing.write_all(b" ").unwrap();
    let m = take(&mut device, &|m| m.deadman);
    assert!(m.deadman);
    // An arrow held: the terminal's repeats, every 30 ms.
    for _ in 0..5 {
        typing.write_all(b"\x1b[C").unwrap();
        std::thread::sleep(Duration::from_millis(30));
    }
    let m = take(&mut device, &|m| m.deflection[0] > 0.9);
    assert_eq!(m.deflection[1], 0.0);
    // Let go: it recentres by itself.
    let m = take(&mut device, &|m| m.deflection[0] == 0.0);
    assert!(m.deadman, "the deadman stays engaged");
    typing.write_all(b"\x1b[A").unwrap();
    let m = take(&mut device, &|m| m.deflection[1] > 0.9);
    assert!(m.deflection[1] > 0.9, "up through the gamepad's inverted y");
    typing.write_all(b"q").unwrap();
    let status = child.wait().unwrap();
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    assert!(status.success(), "{status}: {stderr}");
    // The writer closed: the reader sees the device go, as an unplug.
    let mut rest = vec![];
    device.read_to_end(&mut rest).unwrap();
    let after = local_flags(terminal.as_raw_fd());
    assert_eq!(after, cooked, "the terminal is given back as it was");
    assert_eq!(decoder.skipped_bytes, 0);
}
