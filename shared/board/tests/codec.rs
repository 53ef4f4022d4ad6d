//! The codec against hand-built frames, corruption and arbitrary bytes.

use board::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn command(seq: u16) -> Message {
    Message::Command {
        seq,
        // On the wire's grid (whole counts, whole millinewtons), so a
        // round trip gives back the very values.
        axes: [
            AxisOrder::Position(AxisSetpoint {
                position_m: scale::chi_in_m(-123_456),
                tension_ff_n: f64::from(-1_234i16) * 1e-3,
            }),
            AxisOrder::Tension {
                tension_n: f64::from(9_500) * 1e-3,
            },
            AxisOrder::Off,
        ],
    }
}

fn state(seq: u16) -> Message {
    Message::State(BoardState {
        seq,
        board_time_us: 0xDEAD_BEEF,
        ack_seq: seq.wrapping_sub(1),
        flags: BoardFlags(BoardFlags::HEARTBEAT_TIMEOUT),
        axes: [
            AxisState {
                encoder_count: i32::MIN,
                torque_count: -3,
                status: AxisStatus(AxisStatus::LIMIT),
            },
            AxisState {
                encoder_count: 0,
                torque_count: 0,
                status: AxisStatus(0),
            },
            AxisState {
                encoder_count: i32::MAX,
                torque_count: i16::MAX,
                status: AxisStatus(0xFF),
            },
        ],
    })
}

fn wire(msg: &Message) -> Vec<u8> {
    let mut out = [0u8; MAX_WIRE];
    let n = encode(msg, &mut out);
    out[..n].to_vec()
}

fn decode_all(bytes: &[u8]) -> (Vec<Message>, Vec<FrameError>, DecodeStats) {
    let mut d = FrameDecoder::new();
    let (mut ok, mut err) = (vec![], vec![]);
    d.push_all(bytes, |r| match r {
        Ok(m) => ok.push(m),
        Err(e) => err.push(e),
    });
    (ok, err, d.stats())
}

#[test]
fn every_message_round_trips() {
    for msg in [command(7), Message::Heartbeat { seq: 65_535 }, state(0)] {
        let bytes = wire(&msg);
        assert_eq!(
            (bytes[0], *bytes.last().unwrap()),
            (0, 0),
            "delimited on both sides"
        );
        assert!(!bytes[1..bytes.len() - 1].contains(&0));
        let (ok, err, _) = decode_all(&bytes);
        assert_eq!((ok, err), (vec![msg], vec![]));
    }
}

#[test]
fn resynchronises_after_garbage_and_counts_it() {
    let mut bytes = vec![0x13, 0x37, 0xFF, 0x42];
    bytes.extend(wire(&state(1)));
    bytes.extend([0x55; 200]); // a long run without delimiter: oversize
    bytes.push(0);
    bytes.extend(wire(&state(2)));
    let (ok, err, stats) = decode_all(&bytes);
    assert_eq!(
        ok,
        vec![state(1), state(2)],
        "garbage is skipped, later frames survive"
    );
    assert_eq!(err.len(), 2, "the garbage and the long run: {err:?}");
    assert_eq!(stats.oversize, 1);
    assert_eq!(stats.frames, 2);
}

#[test]
fn every_single_bit_flip_is_caught() {
    let clean = wire(&command(3));
    for byte in 0..clean.len() - 1 {
        for bit in 0..8 {
            let mut bytes = clean.clone();
            bytes[byte] ^= 1 << bit;
            bytes.extend(wire(&command(4)));
            let (ok, _, stats) = decode_all(&bytes);
            assert!(
                !ok.contains(&command(3)),
                "flip at {byte}.{bit} went unnoticed"
            );
            assert!(
                ok.contains(&command(4)),
                "flip at {byte}.{bit} lost the next frame"
            );
            assert!(
                stats.crc_errors + stats.malformed + stats.payload_errors + stats.oversize >= 1
            );
        }
    }
}

#[test]
fn lost_and_reordered_frames_are_counted() {
    let mut bytes = vec![];
    for seq in [65_534u16, 65_535, 0, 3, 2, 4] {
        bytes.extend(wire(&state(seq)));
    }
    let (ok, _, stats) = decode_all(&bytes);
    assert_eq!(ok.len(), 6, "late frames are still delivered");
    // The sequence wraps; 1 and 2 are skipped; 2 then arrives late.
    assert_eq!(stats.lost, 2);
    assert_eq!(stats.out_of_order, 1);
}

#[test]
fn bad_payloads_name_what_was_expected() {
    // A valid frame around a command with mode 9 on axis 1.
    let mut raw = vec![0x01, 5, 0];
    // Per axis: mode, value (4 bytes), load feed-forward (2 bytes).
    raw.extend([
        2, 0, 0, 0, 0, 0, 0, 9, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
    ]);
    let crc = board::crc::crc16(&raw);
    raw.extend(crc.to_le_bytes());
    let mut enc = [0u8; 64];
    let n = board::cobs::encode(&raw, &mut enc).unwrap();
    let mut bytes = vec![0];
    bytes.extend(&enc[..n]);
    bytes.push(0);
    let (ok, err, stats) = decode_all(&bytes);
    assert!(ok.is_empty());
    assert_eq!(stats.payload_errors, 1);
    assert_eq!(err[0].to_string(), "axis 1: mode 9 (expected 0-3)");
}

/// Random streams, random splices of valid frames and random corruption:
/// the decoder never panics, and the valid frames that were left intact
/// all come out.
#[test]
fn arbitrary_bytes_never_panic() {
    let mut rng = ChaCha8Rng::seed_from_u64(0xB0A2D);
    let mut d = FrameDecoder::new();
    let mut seen = 0u64;
    for _ in 0..20_000 {
        let len = rng.gen_range(0..300);
        let mut bytes: Vec<u8> = (0..len).map(|_| rng.gen()).collect();
        if rng.gen_bool(0.5) {
            let at = rng.gen_range(0..=bytes.len());
            let frame = wire(&state(rng.gen()));
            bytes.splice(at..at, frame);
        }
        d.push_all(&bytes, |_| seen += 1);
    }
    let s = d.stats();
    assert_eq!(
        seen,
        s.frames + s.crc_errors + s.malformed + s.oversize + s.payload_errors
    );
    assert!(s.frames > 5_000, "intact frames must decode: {s:?}");
}
