//! Keyboard teleoperation in a terminal (`capstan teleop --keys`), for a
//! developer with no device: key bytes from a raw-mode terminal become the
//! `js_event`s a device of the teleop process's mapping would send (the
//! arrows its axes, space its deadman, `c` its clutch, `m` its mode), so
//! the keyboard runs through the same master and motion as a stick.
//!
//! A terminal reports presses, never releases, and repeats only the last
//! key held. So an arrow deflects its axis until [`ARROW_HOLD_S`] after its
//! last repeat, and the deadman cannot be held beside an arrow: space
//! engages it and space again (or any key that is not mapped) releases it.
//! A deadman engaged with no key for [`DEADMAN_IDLE_S`] releases itself,
//! so a developer who walks away leaves the tip held.

use crate::{JsEvent, JsKind, Mapping};

/// An arrow deflects its axis this long after its last press or repeat:
/// longer than a terminal's repeat interval (about 33 ms), shorter than its
/// first repeat's delay (about 500 ms), so a tap is a nudge.
pub const ARROW_HOLD_S: f64 = 0.15;
/// An engaged deadman with no key at all for this long releases.
pub const DEADMAN_IDLE_S: f64 = 10.0;
/// The deflection an arrow gives before the mapping's scale.
const FULL: i16 = 32767;

/// What a key does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Key {
    Arrow {
        axis: u8,
        sign: i16,
    },
    Deadman,
    Clutch,
    Mode,
    /// Anything else: releases the deadman.
    Other,
}

#[derive(Debug)]
pub struct Keyboard {
    /// The device the keys stand in for: its axes (x, y) with their
    /// inversion, and its deadman, clutch and mode buttons.
    axes: [(u8, bool); 2],
    buttons: Buttons,
    escape: Vec<u8>,
    deadman: bool,
    clutch: bool,
    /// Per axis: the sign held, until when.
    arrows: [Option<(i16, f64)>; 2],
    last_key_s: f64,
}

#[derive(Debug, Clone, Copy)]
struct Buttons {
    deadman: u8,
    clutch: u8,
    mode: Option<u8>,
}

impl Default for Keyboard {
    /// As [`Mapping::keyboard`]'s device.
    fn default() -> Self {
        Self::new(&Mapping::keyboard())
    }
}

impl Keyboard {
    /// Keys that send what a device read through `mapping` sends.
    pub fn new(mapping: &Mapping) -> Self {
        Self {
            axes: [mapping.x, mapping.y].map(|a| (a.axis, a.invert)),
            buttons: Buttons {
                deadman: mapping.deadman_button,
                clutch: mapping.clutch_button,
                mode: mapping.mode_button,
            },
            escape: vec![],
            deadman: false,
            clutch: false,
            arrows: [None; 2],
            last_key_s: 0.0,
        }
    }

    /// What a device reports on open: the axes centred, the buttons up.
    pub fn opening(&self) -> Vec<JsEvent> {
        let b = self.buttons;
        let axes = self.axes.map(|(number, _)| axis_event(0.0, number, 0));
        let buttons = [Some(b.deadman), Some(b.clutch), b.mode]
            .into_iter()
            .flatten()
            .map(|n| button_event(0.0, n, false));
        axes.into_iter()
            .chain(buttons)
            .map(|e| JsEvent { init: true, ..e })
            .collect()
    }

    /// The event of `dof`'s axis at `value` (before the device's inversion).
    fn axis(&self, now_s: f64, dof: u8, value: i16) -> JsEvent {
        let (number, invert) = self.axes[usize::from(dof)];
        axis_event(now_s, number, if invert { -value } else { value })
    }

    /// Takes the bytes the terminal sent at `now_s`; calls `event` with the
    /// events they make (in the keyboard mapping's numbers).
    pub fn push(&mut self, bytes: &[u8], now_s: f64, mut event: impl FnMut(JsEvent)) {
        for &b in bytes {
            let Some(key) = self.key(b) else { continue };
            self.last_key_s = now_s;
            match key {
                Key::Arrow { axis, sign } => {
                    // Each repeat is an event, as a held stick's noise is,
                    // so a held key never reads as stale input.
                    self.arrows[usize::from(axis)] = Some((sign, now_s + ARROW_HOLD_S));
                    event(self.axis(now_s, axis, sign * FULL));
                }
                Key::Deadman => {
                    self.deadman = !self.deadman;
                    event(button_event(now_s, self.buttons.deadman, self.deadman));
                }
                Key::Clutch => {
                    self.clutch = !self.clutch;
                    event(button_event(now_s, self.buttons.clutch, self.clutch));
                }
                Key::Mode => {
                    if let Some(mode) = self.buttons.mode {
                        event(button_event(now_s, mode, true));
                        event(button_event(now_s, mode, false));
                    }
                }
                Key::Other => self.release_deadman(now_s, &mut event),
            }
        }
    }

    /// Lets time pass to `now_s`: arrows not repeated recentre, an idle
    /// deadman releases.
    pub fn tick(&mut self, now_s: f64, mut event: impl FnMut(JsEvent)) {
        for axis in 0..2u8 {
            if let Some((_, until_s)) = self.arrows[usize::from(axis)] {
                if now_s >= until_s {
                    self.arrows[usize::from(axis)] = None;
                    event(self.axis(now_s, axis, 0));
                }
            }
        }
        if self.deadman && now_s - self.last_key_s >= DEADMAN_IDLE_S {
            self.release_deadman(now_s, &mut event);
        }
    }

    fn release_deadman(&mut self, now_s: f64, event: &mut impl FnMut(JsEvent)) {
        if self.deadman {
            self.deadman = false;
            event(button_event(now_s, self.buttons.deadman, false));
        }
    }

    /// The key a byte completes, if any: arrows arrive as `ESC [ A..D`.
    fn key(&mut self, b: u8) -> Option<Key> {
        if !self.escape.is_empty() || b == 0x1b {
            self.escape.push(b);
            return match self.escape.as_slice() {
                [0x1b] | [0x1b, b'['] | [0x1b, b'O'] => None,
                [0x1b, b'[' | b'O', last] => {
                    let key = match last {
                        b'A' => Key::Arrow { axis: 1, sign: 1 },
                        b'B' => Key::Arrow { axis: 1, sign: -1 },
                        b'C' => Key::Arrow { axis: 0, sign: 1 },
                        b'D' => Key::Arrow { axis: 0, sign: -1 },
                        _ => Key::Other,
                    };
                    self.escape.clear();
                    Some(key)
                }
                _ => {
                    self.escape.clear();
                    Some(Key::Other)
                }
            };
        }
        Some(match b {
            b' ' => Key::Deadman,
            b'c' | b'C' => Key::Clutch,
            b'm' | b'M' => Key::Mode,
            _ => Key::Other,
        })
    }
}

fn axis_event(now_s: f64, number: u8, value: i16) -> JsEvent {
    JsEvent {
        time_ms: (now_s * 1e3) as u32,
        value,
        kind: JsKind::Axis,
        init: false,
        number,
    }
}

fn button_event(now_s: f64, number: u8, down: bool) -> JsEvent {
    JsEvent {
        kind: JsKind::Button,
        ..axis_event(now_s, number, i16::from(down))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Mapping, Master};

    fn mapping() -> Mapping {
        Mapping::keyboard()
    }

    fn master_after(steps: &[(&[u8], f64)], until_s: f64) -> Master {
        let (mut k, mut m, map) = (Keyboard::default(), Master::default(), mapping());
        for (bytes, t) in steps {
            k.push(bytes, *t, |e| m.apply(e, &map, *t));
        }
        k.tick(until_s, |e| m.apply(e, &map, until_s));
        m
    }

    #[test]
    fn the_keys_send_what_a_gamepad_sends_for_its_mapping() {
        let pad = Mapping::generic_gamepad();
        let (mut k, mut m) = (Keyboard::new(&pad), Master::default());
        let mut events = vec![];
        k.push(b" \x1b[A", 0.0, |e| events.push(e));
        for e in k.opening().into_iter().chain(events) {
            m.apply(e, &pad, 0.0);
        }
        assert!(m.deadman, "its deadman button");
        assert_eq!(m.deflection[1], 1.0, "up, through the pad's inverted y");
        let init = k.opening();
        assert!(init.iter().all(|e| e.init && e.value == 0));
        assert_eq!(init.len(), 2 + 3, "two axes, three buttons");
    }

    #[test]
    fn an_arrow_deflects_while_repeated_and_recentres_after() {
        let held = master_after(&[(b" ", 0.0), (b"\x1b[C", 0.1), (b"\x1b[C", 0.13)], 0.2);
        assert!(held.deadman);
        assert_eq!(held.deflection, [0.5, 0.0]);
        let released = master_after(&[(b" ", 0.0), (b"\x1b[C", 0.1)], 0.3);
        assert_eq!(released.deflection, [0.0, 0.0]);
        let up = master_after(&[(b"\x1b[A", 0.0)], 0.01);
        assert_eq!(up.deflection, [0.0, 0.5]);
    }

    #[test]
    fn space_engages_and_releases_the_deadman_and_other_keys_release_it() {
        assert!(!master_after(&[(b" ", 0.0), (b" ", 0.5)], 0.6).deadman);
        assert!(!master_after(&[(b" ", 0.0), (b"q", 0.5)], 0.6).deadman);
        assert!(!master_after(&[(b" ", 0.0)], DEADMAN_IDLE_S + 0.1).deadman);
        let clutched = master_after(&[(b" c", 0.0)], 0.1);
        assert!(clutched.deadman && clutched.clutch);
    }

    #[test]
    fn a_held_arrow_never_reads_as_stale() {
        let (mut k, mut m, map) = (Keyboard::default(), Master::default(), mapping());
        for i in 0..30 {
            let t = i as f64 * 0.033;
            k.push(b"\x1b[B", t, |e| m.apply(e, &map, t));
            k.tick(t, |e| m.apply(e, &map, t));
            assert_eq!(m.last_event_s, Some(t));
        }
        assert_eq!(m.deflection, [0.0, -0.5]);
    }

    #[test]
    fn escape_sequences_split_across_reads_are_whole() {
        let m = master_after(&[(b"\x1b", 0.0), (b"[", 0.001), (b"D", 0.002)], 0.01);
        assert_eq!(m.deflection, [-0.5, 0.0]);
    }
}
