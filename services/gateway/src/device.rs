//! The teleop process's master device, written by the gateway: the FIFO
//! it reads, opened when a console's input plugs in and closed when the
//! console falls silent (the reader sees EOF: an unplugged stick).
//! Writes never block the gateway; a device that cannot take an event is
//! closed, so the next snapshot plugs it in again with the whole state.

use remote::MasterOutput;
use std::fs::File;
use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

pub struct Device {
    path: PathBuf,
    file: Option<File>,
}

/// What became of an output.
#[derive(Debug, PartialEq, Eq)]
pub enum Applied {
    Written,
    Plugged,
    Unplugged,
    Nothing,
}

impl Device {
    pub fn new(path: PathBuf) -> Self {
        Self { path, file: None }
    }

    pub fn apply(&mut self, out: MasterOutput) -> std::io::Result<Applied> {
        match out {
            MasterOutput::Nothing => Ok(Applied::Nothing),
            MasterOutput::Unplug => {
                self.file = None;
                Ok(Applied::Unplugged)
            }
            MasterOutput::Plug(events) => {
                self.file = Some(node::fifo::open_writer(&self.path, Duration::ZERO, false)?);
                self.write(&events)?;
                Ok(Applied::Plugged)
            }
            MasterOutput::Events(events) => {
                self.write(&events)?;
                Ok(Applied::Written)
            }
        }
    }

    fn write(&mut self, events: &[teleop::js_event::JsEvent]) -> std::io::Result<()> {
        let Some(file) = self.file.as_mut() else {
            return Ok(());
        };
        let bytes: Vec<u8> = events.iter().flat_map(|e| e.to_bytes()).collect();
        // Under PIPE_BUF: written whole or not at all.
        let written = file.write_all(&bytes);
        if written.is_err() {
            self.file = None;
        }
        written
    }

    pub fn path(&self) -> &std::path::Path {
        &self.path
    }
}
