//! Encoding and decoding one board state frame (the 1 kHz hot path).

use board::{encode, AxisState, BoardState, FrameDecoder, Message, MAX_WIRE};
use criterion::{black_box, criterion_group, criterion_main, Criterion};

fn sample(seq: u16) -> Message {
    Message::State(BoardState {
        seq,
        board_time_us: 123_456,
        ack_seq: seq,
        axes: [AxisState {
            encoder_count: 40_000,
            torque_count: 5,
            ..Default::default()
        }; 3],
        ..Default::default()
    })
}

fn codec(c: &mut Criterion) {
    let mut out = [0u8; MAX_WIRE];
    c.bench_function("frame/encode_state", |b| {
        b.iter(|| encode(black_box(&sample(7)), &mut out))
    });
    let n = encode(&sample(7), &mut out);
    let bytes = out[..n].to_vec();
    let mut decoder = FrameDecoder::new();
    c.bench_function("frame/decode_state", |b| {
        b.iter(|| {
            let mut got = None;
            decoder.push_all(black_box(&bytes), |r| got = Some(r));
            got
        })
    });
}

criterion_group!(benches, codec);
criterion_main!(benches);
