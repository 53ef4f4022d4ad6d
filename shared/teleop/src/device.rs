//! The master device's link: opened, read until it fails, reopened when it
//! returns. Generic over how it opens (a `/dev/input/jsN`, a FIFO, a
//! pseudo-terminal; a fake in tests), as a driver is over its bus.
//!
//! It runs on a thread of its own in the `teleop` process, since a device
//! read blocks until the operator moves; what it reads and every loss and
//! return go to the control loop through `sink`.

use std::io::Read;
use std::ops::ControlFlow;
use std::time::Duration;

/// How a device is opened.
pub trait Open {
    type Reader: Read;
    fn open(&mut self) -> std::io::Result<Self::Reader>;
}

/// A device by its path (`/dev/input/js0`, or a FIFO standing in for it).
impl Open for std::path::PathBuf {
    type Reader = std::fs::File;
    fn open(&mut self) -> std::io::Result<std::fs::File> {
        std::fs::File::open(&*self)
    }
}

/// What the link reports.
#[derive(Debug)]
pub enum Link<'a> {
    /// The device opened (at start, or back after a loss).
    Opened,
    Bytes(&'a [u8]),
    /// A read failed or the device ended (unplugged): the loop holds the
    /// tip. The first failure to reopen after a loss is reported with it.
    Lost(std::io::Error),
}

/// Opens, reads and reopens until `sink` breaks. A device that cannot be
/// opened is tried again every `retry` (slept through `sleep`); its first
/// failure is reported as a loss, the ones after are not (a device stays
/// unplugged for a while).
pub fn pump<O: Open>(
    device: &mut O,
    retry: Duration,
    mut sleep: impl FnMut(Duration),
    mut sink: impl FnMut(Link) -> ControlFlow<()>,
) {
    let mut buf = [0u8; 256];
    let mut reported_gone = false;
    loop {
        let mut reader = match device.open() {
            Ok(r) => r,
            Err(e) => {
                if !reported_gone {
                    reported_gone = true;
                    if sink(Link::Lost(e)).is_break() {
                        return;
                    }
                }
                sleep(retry);
                continue;
            }
        };
        if sink(Link::Opened).is_break() {
            return;
        }
        let lost = loop {
            match reader.read(&mut buf) {
                Ok(0) => {
                    break std::io::Error::new(
                        std::io::ErrorKind::UnexpectedEof,
                        "the device ended",
                    )
                }
                Ok(n) => {
                    if sink(Link::Bytes(&buf[..n])).is_break() {
                        return;
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => break e,
            }
        };
        reported_gone = true;
        if sink(Link::Lost(lost)).is_break() {
            return;
        }
        sleep(retry);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Error, ErrorKind};

    /// Opens as the list says, each `Ok` a reader of those bytes.
    struct Fake(Vec<Result<Vec<u8>, ErrorKind>>);

    impl Open for Fake {
        type Reader = std::io::Cursor<Vec<u8>>;
        fn open(&mut self) -> std::io::Result<Self::Reader> {
            match self.0.remove(0) {
                Ok(bytes) => Ok(std::io::Cursor::new(bytes)),
                Err(kind) => Err(Error::from(kind)),
            }
        }
    }

    #[test]
    fn a_device_unplugged_is_reported_once_and_reopened_when_it_returns() {
        let mut fake = Fake(vec![
            Ok(vec![1, 2, 3]),
            Err(ErrorKind::NotFound),
            Err(ErrorKind::NotFound),
            Ok(vec![4]),
        ]);
        let (mut said, mut sleeps) = (vec![], 0);
        pump(
            &mut fake,
            Duration::from_millis(200),
            |_| sleeps += 1,
            |link| {
                said.push(match link {
                    Link::Opened => "opened".to_string(),
                    Link::Bytes(b) => format!("{b:?}"),
                    Link::Lost(e) => format!("lost: {:?}", e.kind()),
                });
                match said.len() {
                    6 => ControlFlow::Break(()),
                    _ => ControlFlow::Continue(()),
                }
            },
        );
        assert_eq!(
            said,
            [
                "opened",
                "[1, 2, 3]",
                "lost: UnexpectedEof",
                "opened",
                "[4]",
                "lost: UnexpectedEof"
            ]
        );
        // After the first loss and after each failed reopen.
        assert_eq!(sleeps, 3);
    }

    #[test]
    fn a_device_absent_from_the_start_is_one_loss() {
        let mut fake = Fake(vec![
            Err(ErrorKind::NotFound),
            Err(ErrorKind::PermissionDenied),
            Ok(vec![]),
        ]);
        let mut said = vec![];
        pump(
            &mut fake,
            Duration::ZERO,
            |_| {},
            |link| {
                said.push(matches!(link, Link::Opened));
                match said.len() {
                    2 => ControlFlow::Break(()),
                    _ => ControlFlow::Continue(()),
                }
            },
        );
        assert_eq!(said, [false, true]);
    }
}
