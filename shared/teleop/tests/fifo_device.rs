//! A FIFO stands in for `/dev/input/jsN`: the same open and `read()`, and
//! a writer that closes reads as a device unplugged. The link reports the
//! loss, reopens when a writer returns, and the events come through whole.

use std::io::Write;
use std::ops::ControlFlow;
use std::time::Duration;
use teleop::device::{pump, Link};
use teleop::{JsDecoder, JsEvent, JsKind};

fn axis(value: i16) -> JsEvent {
    JsEvent {
        time_ms: 0,
        value,
        kind: JsKind::Axis,
        init: false,
        number: 0,
    }
}

#[test]
fn a_fifo_unplugged_and_plugged_back_is_a_loss_and_a_reopen() {
    let dir = std::env::temp_dir().join(format!("teleop-fifo-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("js0");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap();
    assert!(made.success());
    let writer_path = fifo.clone();
    let writer = std::thread::spawn(move || {
        for session in [[1, 2], [3, 4]] {
            // Opening for writing waits for the reader, as a device's
            // driver has one.
            let mut w = std::fs::OpenOptions::new()
                .write(true)
                .open(&writer_path)
                .unwrap();
            for v in session {
                w.write_all(&axis(v).to_bytes()).unwrap();
            }
            drop(w);
            std::thread::sleep(Duration::from_millis(100));
        }
    });
    let (mut decoder, mut said) = (JsDecoder::default(), vec![]);
    let mut path = fifo.clone();
    pump(
        &mut path,
        Duration::from_millis(10),
        std::thread::sleep,
        |link| {
            match link {
                Link::Opened => said.push("opened".to_string()),
                Link::Bytes(b) => decoder.push(b, |e| said.push(format!("{}", e.value))),
                Link::Lost(e) => said.push(format!("lost: {:?}", e.kind())),
            }
            match said.iter().filter(|s| s.starts_with("lost")).count() {
                2 => ControlFlow::Break(()),
                _ => ControlFlow::Continue(()),
            }
        },
    );
    writer.join().unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(
        said,
        [
            "opened",
            "1",
            "2",
            "lost: UnexpectedEof",
            "opened",
            "3",
            "4",
            "lost: UnexpectedEof"
        ]
    );
}
