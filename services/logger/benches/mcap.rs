//! Writing one `motor/state` sample (its JSON, as the logger makes it)
//! into an MCAP file in memory, with a chunk closed every 1000 messages as
//! the logger closes one every second at 1 kHz.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use mcap_log::{Channel, McapLog};
use std::io::Cursor;

fn mcap_write(c: &mut Criterion) {
    let channel = Channel {
        topic: msgs::service::MOTOR_STATE.name.into(),
        type_name: "capstan.MotorState.v3".into(),
        schema_json: br#"{"type":"object"}"#.to_vec(),
    };
    let json = serde_json::to_vec(&msgs::MotorState::default()).expect("json");
    let mut log =
        McapLog::create(Cursor::new(Vec::with_capacity(1 << 26)), &[channel]).expect("mcap");
    let mut seq = 0u64;
    c.bench_function("mcap_write/motor_state_json", |b| {
        b.iter(|| {
            seq += 1;
            log.write(0, seq, seq * 1_000_000, seq * 1_000_000, black_box(&json))
                .expect("write");
            if seq.is_multiple_of(1000) {
                log.flush().expect("flush");
            }
        })
    });
    c.bench_function("mcap_encode/motor_state_json", |b| {
        let sample = msgs::MotorState::default();
        let mut out = Vec::with_capacity(1024);
        b.iter(|| {
            out.clear();
            serde_json::to_writer(&mut out, black_box(&sample)).expect("json");
            black_box(out.len())
        })
    });
}

criterion_group!(benches, mcap_write);
criterion_main!(benches);
