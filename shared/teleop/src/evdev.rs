//! evdev gamepads (`/dev/input/eventN`) in the joystick interface's terms:
//! an `EV_ABS` or `EV_KEY` event of the input subsystem becomes the
//! `js_event` the kernel's joydev would make of it on the same device, so
//! one mapping file serves both interfaces. The `teleop` process reads the
//! device through the `evdev` crate and hands each event here.

use crate::{JsEvent, JsKind};

/// `EV_KEY` (linux/input-event-codes.h).
pub const EV_KEY: u16 = 0x01;
/// `EV_ABS`.
pub const EV_ABS: u16 = 0x03;
/// `BTN_MISC`: joydev's buttons start here.
const BTN_MISC: u16 = 0x100;
/// `BTN_JOYSTICK`: joydev numbers these and above first.
const BTN_JOYSTICK: u16 = 0x120;
/// `ABS_MISC`: the last axis joydev reports.
const ABS_MAX_JOYDEV: u16 = 0x28;

/// An absolute axis's range, from the device (`EVIOCGABS`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AbsRange {
    pub min: i32,
    pub max: i32,
}

/// What a device has, numbered as joydev numbers it: its axes in code
/// order; its buttons from `BTN_JOYSTICK` up, then `BTN_MISC` up to it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    axes: Vec<(u16, AbsRange)>,
    buttons: Vec<u16>,
}

impl Layout {
    /// From the device's absolute axes (with their ranges) and key codes.
    pub fn new(mut axes: Vec<(u16, AbsRange)>, keys: impl IntoIterator<Item = u16>) -> Self {
        axes.retain(|(code, r)| *code <= ABS_MAX_JOYDEV && r.max > r.min);
        axes.sort_by_key(|a| a.0);
        let mut buttons: Vec<u16> = keys.into_iter().filter(|&k| k >= BTN_MISC).collect();
        buttons.sort_by_key(|&k| (k < BTN_JOYSTICK, k));
        buttons.dedup();
        Self { axes, buttons }
    }

    /// The `js_event` for an evdev event of `kind` and `code` with `value`
    /// at `time_ms`; `None` for what joydev does not report (sync, misc,
    /// keyboard keys, codes the device did not declare).
    pub fn to_js(&self, kind: u16, code: u16, value: i32, time_ms: u32) -> Option<JsEvent> {
        let (kind, number, value) = match kind {
            // An autorepeat (2) is still held.
            EV_KEY => (
                JsKind::Button,
                self.buttons.iter().position(|&b| b == code)?,
                i16::from(value != 0),
            ),
            EV_ABS => {
                let number = self.axes.iter().position(|a| a.0 == code)?;
                let r = self.axes[number].1;
                // joydev's own scaling: the range onto -32767..=32767.
                let centre = 0.5 * (f64::from(r.min) + f64::from(r.max));
                let half = 0.5 * (f64::from(r.max) - f64::from(r.min));
                let scaled = ((f64::from(value) - centre) / half * 32767.0).round();
                (JsKind::Axis, number, scaled.clamp(-32767.0, 32767.0) as i16)
            }
            _ => return None,
        };
        Some(JsEvent {
            time_ms,
            value,
            kind,
            init: false,
            number: u8::try_from(number).ok()?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An Xbox-style pad as xpad declares it: two sticks and triggers, the
    /// hat, and A, B, X, Y, the shoulders, back, start, mode and thumbs.
    fn xpad() -> Layout {
        let stick = AbsRange {
            min: -32768,
            max: 32767,
        };
        let trigger = AbsRange { min: 0, max: 255 };
        let hat = AbsRange { min: -1, max: 1 };
        Layout::new(
            vec![
                (0x00, stick),
                (0x01, stick),
                (0x02, trigger),
                (0x03, stick),
                (0x04, stick),
                (0x05, trigger),
                (0x10, hat),
                (0x11, hat),
            ],
            [
                0x130, 0x131, 0x133, 0x134, 0x136, 0x137, 0x13a, 0x13b, 0x13c, 0x13d, 0x13e,
            ],
        )
    }

    #[test]
    fn buttons_and_axes_get_joydevs_numbers() {
        let pad = xpad();
        // The shoulders are buttons 4 and 5, as the gamepad mapping says.
        let lb = pad.to_js(EV_KEY, 0x136, 1, 5).unwrap();
        assert_eq!((lb.kind, lb.number, lb.value), (JsKind::Button, 4, 1));
        assert_eq!(pad.to_js(EV_KEY, 0x137, 1, 5).unwrap().number, 5);
        assert_eq!(pad.to_js(EV_KEY, 0x130, 1, 5).unwrap().number, 0);
        // The hat's x is axis 6.
        assert_eq!(pad.to_js(EV_ABS, 0x10, 1, 5).unwrap().number, 6);
        let m = crate::Mapping::generic_gamepad();
        assert_eq!(
            (m.deadman_button, m.clutch_button, m.mode_button),
            (4, 5, Some(0))
        );
    }

    #[test]
    fn axes_are_scaled_onto_the_joystick_range() {
        let pad = xpad();
        let x = |v| pad.to_js(EV_ABS, 0x00, v, 5).unwrap().value;
        assert_eq!((x(-32768), x(32767)), (-32767, 32767));
        assert!(x(0).abs() <= 1);
        let trigger = |v| pad.to_js(EV_ABS, 0x02, v, 5).unwrap().value;
        assert_eq!((trigger(0), trigger(255)), (-32767, 32767));
    }

    #[test]
    fn what_joydev_does_not_report_is_dropped() {
        let pad = xpad();
        assert_eq!(pad.to_js(EV_KEY, 0x132, 1, 5), None, "not declared");
        assert_eq!(pad.to_js(EV_KEY, 30, 1, 5), None, "a keyboard key");
        assert_eq!(pad.to_js(0x00, 0, 0, 5), None, "a sync");
        assert_eq!(pad.to_js(EV_ABS, 0x06, 3, 5), None, "an axis not declared");
        assert_eq!(
            pad.to_js(EV_KEY, 0x136, 2, 5).unwrap().value,
            1,
            "autorepeat"
        );
    }
}
