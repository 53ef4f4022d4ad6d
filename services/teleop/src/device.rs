//! The master device on a thread of its own: a device read blocks until
//! the operator moves, so the control loop takes what it read through a
//! channel and never waits on the device.

use crate::core::{DeviceNews, CHUNK_BYTES};
use std::io::{Read, Write};
use std::ops::ControlFlow;
use std::os::fd::AsRawFd;
use std::os::unix::net::UnixStream;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::time::Duration;

/// How often a device that is gone is looked for again.
const RETRY: Duration = Duration::from_millis(100);
/// News waiting for the loop; a full channel drops bytes (counted in the
/// log), never the loss or the return.
const QUEUE: usize = 256;

/// Hands `news` to the loop: bytes are dropped (and counted) when it is
/// behind, a loss or a return waits for room.
fn deliver(to: &Waking, news: DeviceNews, dropped: &mut u64) -> ControlFlow<()> {
    let flow = send(&to.tx, news, dropped);
    // A full socket is a wake-up already pending.
    let _ = (&to.wake).write(&[1]);
    flow
}

fn send(tx: &SyncSender<DeviceNews>, news: DeviceNews, dropped: &mut u64) -> ControlFlow<()> {
    match tx.try_send(news) {
        Ok(()) => ControlFlow::Continue(()),
        Err(TrySendError::Full(DeviceNews::Bytes { .. })) => {
            *dropped += 1;
            tracing::warn!(
                dropped = *dropped,
                "the loop is behind: device bytes dropped"
            );
            ControlFlow::Continue(())
        }
        Err(TrySendError::Full(news)) => match tx.send(news) {
            Ok(()) => ControlFlow::Continue(()),
            Err(_) => ControlFlow::Break(()),
        },
        Err(TrySendError::Disconnected(_)) => ControlFlow::Break(()),
    }
}

/// The loop's side of the thread's wake-up: readable when news was sent.
pub struct Ready(UnixStream);

impl node::shell::Wake for Ready {
    fn fd(&self) -> std::os::fd::RawFd {
        self.0.as_raw_fd()
    }

    fn clear(&self) {
        let mut buf = [0u8; 64];
        while matches!((&self.0).read(&mut buf), Ok(n) if n > 0) {}
    }
}

/// Starts reading `device` (a joystick device or FIFO by its path, or an
/// evdev device), named `name` in the log; the loop takes the news from
/// the channel, woken by [`Ready`].
pub fn spawn<O>(mut device: O, name: String) -> std::io::Result<(Receiver<DeviceNews>, Ready)>
where
    O: teleop::device::Open + Send + 'static,
{
    let (tx, rx) = sync_channel(QUEUE);
    let (wake, ready) = UnixStream::pair()?;
    wake.set_nonblocking(true)?;
    ready.set_nonblocking(true)?;
    let tx = Waking { tx, wake };
    std::thread::Builder::new()
        .name("master-device".into())
        .spawn(move || {
            let mut dropped = 0u64;
            teleop::device::pump(&mut device, RETRY, std::thread::sleep, |link| match link {
                teleop::device::Link::Opened => {
                    tracing::info!(device = %name, "opened");
                    deliver(&tx, DeviceNews::Opened, &mut dropped)
                }
                teleop::device::Link::Bytes(b) => {
                    let read_ns = node::monotonic_ns();
                    for piece in b.chunks(CHUNK_BYTES) {
                        let mut bytes = [0u8; CHUNK_BYTES];
                        bytes[..piece.len()].copy_from_slice(piece);
                        let news = DeviceNews::Bytes {
                            bytes,
                            len: piece.len(),
                            read_ns,
                        };
                        deliver(&tx, news, &mut dropped)?;
                    }
                    ControlFlow::Continue(())
                }
                teleop::device::Link::Lost(e) => {
                    tracing::warn!(device = %name, "lost: {e}");
                    deliver(&tx, DeviceNews::Lost, &mut dropped)
                }
            });
        })?;
    Ok((rx, Ready(ready)))
}

/// The channel's sender, with the wake-up sent after each news.
struct Waking {
    tx: SyncSender<DeviceNews>,
    wake: UnixStream,
}
