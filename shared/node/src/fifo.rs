//! The writing end of a FIFO that stands in for a device. Opened without
//! blocking (a FIFO opened for writing with no reader would block), once
//! its reader has it open.

use std::fs::File;
use std::os::fd::AsRawFd;
use std::os::unix::fs::OpenOptionsExt;
use std::path::Path;
use std::time::{Duration, Instant};

/// Opens `fifo` for writing, retrying for up to `within` while nobody
/// reads it; `blocking` then sets its writes to block, as a device's do.
pub fn open_writer(fifo: &Path, within: Duration, blocking: bool) -> std::io::Result<File> {
    let deadline = Instant::now() + within;
    loop {
        match std::fs::OpenOptions::new()
            .write(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(fifo)
        {
            Ok(f) if blocking => return set_blocking(f),
            Ok(f) => return Ok(f),
            // ENXIO: nobody reads it yet.
            Err(e) if e.raw_os_error() == Some(libc::ENXIO) && Instant::now() < deadline => {
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(e) => return Err(e),
        }
    }
}

fn set_blocking(f: File) -> std::io::Result<File> {
    let fd = f.as_raw_fd();
    // SAFETY: `fd` is open for the calls' duration; F_GETFL and F_SETFL
    // only read and set its status flags.
    let ok = unsafe {
        let flags = libc::fcntl(fd, libc::F_GETFL);
        flags >= 0 && libc::fcntl(fd, libc::F_SETFL, flags & !libc::O_NONBLOCK) == 0
    };
    if !ok {
        return Err(std::io::Error::last_os_error());
    }
    Ok(f)
}
