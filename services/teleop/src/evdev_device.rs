//! An evdev gamepad (`/dev/input/eventN`, `--evdev`), read through the
//! `evdev` crate and handed on as the `js_event` bytes joydev would make of
//! the same device (`teleop::evdev::Layout`): the device thread, the
//! decoder and the mapping stay the joystick interface's.

use std::io::{self, Read};
use std::path::PathBuf;
use std::time::Instant;
use teleop::evdev::{AbsRange, Layout, EV_ABS, EV_KEY};
use teleop::JsEvent;

/// An evdev device by its path.
pub struct EvdevPath(pub PathBuf);

/// An open evdev device, read as joydev's bytes.
pub struct EvdevReader {
    device: evdev::Device,
    layout: Layout,
    /// Bytes made but not yet read.
    pending: Vec<u8>,
    opened: Instant,
}

impl teleop::device::Open for EvdevPath {
    type Reader = EvdevReader;

    /// Opens the device and, as joydev does on open, reports each axis and
    /// button as it stands, flagged INIT.
    fn open(&mut self) -> io::Result<EvdevReader> {
        let device = evdev::Device::open(&self.0)?;
        let abs = device.get_abs_state()?;
        let axes: Vec<(u16, AbsRange)> = device
            .supported_absolute_axes()
            .map(|set| {
                set.iter()
                    .filter_map(|a| {
                        let info = abs.get(usize::from(a.0))?;
                        Some((
                            a.0,
                            AbsRange {
                                min: info.minimum,
                                max: info.maximum,
                            },
                        ))
                    })
                    .collect()
            })
            .unwrap_or_default();
        let keys: Vec<u16> = device
            .supported_keys()
            .map(|set| set.iter().map(|k| k.0).collect())
            .unwrap_or_default();
        let layout = Layout::new(axes.clone(), keys.iter().copied());
        let held = device.get_key_state()?;
        let opening = axes
            .iter()
            .filter_map(|(code, _)| {
                let value = abs.get(usize::from(*code))?.value;
                layout.to_js(EV_ABS, *code, value, 0)
            })
            .chain(keys.iter().filter_map(|&k| {
                let down = held.contains(evdev::KeyCode(k));
                layout.to_js(EV_KEY, k, i32::from(down), 0)
            }));
        let pending = opening
            .flat_map(|e| JsEvent { init: true, ..e }.to_bytes())
            .collect();
        Ok(EvdevReader {
            device,
            layout,
            pending,
            opened: Instant::now(),
        })
    }
}

impl Read for EvdevReader {
    /// Blocks until the device reports what joydev would pass on; a device
    /// unplugged fails here (ENODEV), which the link reports as a loss.
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        while self.pending.is_empty() {
            let time_ms = self.opened.elapsed().as_millis() as u32;
            for e in self.device.fetch_events()? {
                if let Some(js) = self
                    .layout
                    .to_js(e.event_type().0, e.code(), e.value(), time_ms)
                {
                    self.pending.extend(js.to_bytes());
                }
            }
        }
        let n = buf.len().min(self.pending.len());
        buf[..n].copy_from_slice(&self.pending[..n]);
        self.pending.drain(..n);
        Ok(n)
    }
}
