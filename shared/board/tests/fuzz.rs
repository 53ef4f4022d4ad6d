//! The frame decoder fuzzed with a million structured cases (a property
//! test, seeded so a failure reproduces): valid frames mutated (bit flips,
//! cuts, inserted and dropped bytes), frames with a correct CRC around a
//! random payload (which reach the payload parser), and plain noise. It
//! never panics, every frame between delimiters is either a message or a
//! counted error with a message of its own, and whatever decodes encodes
//! back to itself.

use board::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const CASES: u64 = 1_000_000;

fn random_message(rng: &mut ChaCha8Rng) -> Message {
    let axis_state = |rng: &mut ChaCha8Rng| AxisState {
        encoder_count: rng.gen(),
        torque_count: rng.gen(),
        status: AxisStatus(rng.gen()),
    };
    // Orders on the wire's grid (whole counts and millinewtons).
    let setpoint = |rng: &mut ChaCha8Rng| match rng.gen_range(0..4) {
        0 => AxisOrder::Off,
        1 => AxisOrder::Hold,
        2 => AxisOrder::Position(AxisSetpoint {
            position_m: scale::chi_in_m(i64::from(rng.gen::<i32>())),
            tension_ff_n: f64::from(rng.gen::<i16>()) * 1e-3,
        }),
        _ => AxisOrder::Tension {
            tension_n: f64::from(rng.gen::<i32>()) * 1e-3,
        },
    };
    match rng.gen_range(0..3) {
        0 => Message::State(BoardState {
            seq: rng.gen(),
            board_time_us: rng.gen(),
            ack_seq: rng.gen(),
            flags: BoardFlags(rng.gen()),
            axes: std::array::from_fn(|_| axis_state(rng)),
        }),
        1 => Message::Command {
            seq: rng.gen(),
            axes: std::array::from_fn(|_| setpoint(rng)),
        },
        _ => Message::Heartbeat { seq: rng.gen() },
    }
}

fn wire(msg: &Message) -> Vec<u8> {
    let mut out = [0u8; MAX_WIRE];
    let n = encode(msg, &mut out);
    out[..n].to_vec()
}

/// A frame whose CRC is right but whose kind and payload are random.
fn random_payload_frame(rng: &mut ChaCha8Rng) -> Vec<u8> {
    let len = rng.gen_range(0..frame::MAX_RAW + 8);
    let mut raw: Vec<u8> = (0..len).map(|_| rng.gen()).collect();
    let crc = crc::crc16(&raw);
    raw.extend_from_slice(&crc.to_le_bytes());
    let mut out = vec![0u8; raw.len() + raw.len() / 254 + 2];
    let n = cobs::encode(&raw, &mut out).expect("room for COBS");
    let mut framed = vec![0];
    framed.extend_from_slice(&out[..n]);
    framed.push(0);
    framed
}

/// A valid frame, mutated.
fn mutated_frame(rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut bytes = wire(&random_message(rng));
    for _ in 0..rng.gen_range(1..4) {
        if bytes.is_empty() {
            break;
        }
        let at = rng.gen_range(0..bytes.len());
        match rng.gen_range(0..4) {
            0 => bytes[at] ^= 1 << rng.gen_range(0..8),
            1 => bytes.truncate(at),
            2 => bytes.insert(at, rng.gen()),
            _ => {
                bytes.remove(at);
            }
        }
    }
    bytes
}

#[test]
fn a_million_fuzzed_frames_never_panic_and_every_rejection_is_counted_and_says_why() {
    let mut rng = ChaCha8Rng::seed_from_u64(0xF022);
    let mut decoder = FrameDecoder::new();
    let (mut decoded, mut rejected, mut payload_rejections) = (0u64, 0u64, 0u64);
    for _ in 0..CASES {
        let bytes = match rng.gen_range(0..10) {
            0..=4 => mutated_frame(&mut rng),
            5..=7 => random_payload_frame(&mut rng),
            8 => wire(&random_message(&mut rng)),
            _ => (0..rng.gen_range(0..200)).map(|_| rng.gen()).collect(),
        };
        decoder.push_all(&bytes, |r| match r {
            Ok(msg) => {
                decoded += 1;
                let mut again = FrameDecoder::new();
                let mut back = None;
                again.push_all(&wire(&msg), |r| back = Some(r));
                assert_eq!(back, Some(Ok(msg)), "a decoded message round-trips");
            }
            Err(e) => {
                rejected += 1;
                payload_rejections += u64::from(matches!(e, FrameError::Payload(_)));
                assert!(!e.to_string().is_empty(), "{e:?} says why");
            }
        });
    }
    let s = decoder.stats();
    assert_eq!(s.frames, decoded, "every message is counted");
    assert_eq!(
        s.crc_errors + s.malformed + s.oversize + s.payload_errors,
        rejected,
        "every rejection is counted: {s:?}"
    );
    // The cases reached every stage of the decoder (measured: 110 507
    // messages, 74 363 CRC errors, 392 813 malformed or short, 187 274
    // oversize, 212 266 payload rejections).
    assert!(s.frames > 50_000 && s.crc_errors > 20_000, "{s:?}");
    assert!(s.malformed > 20_000 && s.oversize > 20_000, "{s:?}");
    assert_eq!(payload_rejections, s.payload_errors);
    assert!(
        s.payload_errors > 20_000,
        "the payload parser was reached: {s:?}"
    );
}
