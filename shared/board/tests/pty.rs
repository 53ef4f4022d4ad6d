//! Frames cross a real pseudo-terminal, the same Linux serial path as the
//! board's RS-232 adapter, and come out whole and in order.

use board::*;
use serialport::{SerialPort, TTYPort};
use std::io::{Read, Write};
use std::time::{Duration, Instant};

#[test]
fn a_thousand_state_frames_cross_a_pty() {
    let (mut master, mut slave) = TTYPort::pair().expect("a pseudo-terminal pair");
    // serialport's default timeout is 0: set one.
    slave.set_timeout(Duration::from_millis(100)).unwrap();
    let writer = std::thread::spawn(move || {
        let mut out = [0u8; MAX_WIRE];
        for seq in 0..1000u16 {
            let msg = Message::State(BoardState {
                seq,
                board_time_us: u32::from(seq) * 1000,
                ack_seq: seq,
                ..Default::default()
            });
            let n = encode(&msg, &mut out);
            master.write_all(&out[..n]).unwrap();
        }
        master.flush().unwrap();
        master // keep the master open until the reader is done
    });
    let mut decoder = FrameDecoder::new();
    let mut received = vec![];
    let mut buf = [0u8; 4096];
    let deadline = Instant::now() + Duration::from_secs(20);
    while received.len() < 1000 && Instant::now() < deadline {
        match slave.read(&mut buf) {
            Ok(n) => decoder.push_all(&buf[..n], |r| received.push(r)),
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
            Err(e) => panic!("reading the pty: {e}"),
        }
    }
    let _master = writer.join().unwrap();
    assert_eq!(received.len(), 1000);
    for (seq, r) in received.into_iter().enumerate() {
        assert_eq!(r.map(|m| m.seq()), Ok(seq as u16));
    }
    let s = decoder.stats();
    assert_eq!(
        (s.frames, s.lost, s.crc_errors, s.malformed),
        (1000, 0, 0, 0)
    );
}
