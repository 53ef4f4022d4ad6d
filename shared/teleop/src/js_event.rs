//! The Linux joystick interface's event (`struct js_event`, linux/joystick.h):
//! eight bytes, little-endian on every platform Capstan runs on. A reader
//! only needs `read()`, so a FIFO or a pseudo-terminal stands in for
//! `/dev/input/jsN` in tests.

/// `JS_EVENT_BUTTON`.
const BUTTON: u8 = 0x01;
/// `JS_EVENT_AXIS`.
const AXIS: u8 = 0x02;
/// `JS_EVENT_INIT`: the state the driver reports on open, not a change.
const INIT: u8 = 0x80;
/// `sizeof(struct js_event)`.
pub const EVENT_BYTES: usize = 8;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JsKind {
    Button,
    Axis,
}

/// One event: a button's 0/1 or an axis's position in -32767..=32767.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JsEvent {
    /// The driver's timestamp, ms (it wraps after 49 days).
    pub time_ms: u32,
    pub value: i16,
    pub kind: JsKind,
    /// The initial state, sent once per axis and button on open.
    pub init: bool,
    pub number: u8,
}

impl JsEvent {
    /// A change of `number` to `value`, as a device sends it (not the
    /// state it reports on open).
    pub fn change(kind: JsKind, number: u8, value: i16, time_ms: u32) -> Self {
        Self {
            time_ms,
            value,
            kind,
            init: false,
            number,
        }
    }

    /// The eight bytes the kernel writes.
    pub fn to_bytes(self) -> [u8; EVENT_BYTES] {
        let kind = match self.kind {
            JsKind::Button => BUTTON,
            JsKind::Axis => AXIS,
        } | if self.init { INIT } else { 0 };
        let t = self.time_ms.to_le_bytes();
        let v = self.value.to_le_bytes();
        [t[0], t[1], t[2], t[3], v[0], v[1], kind, self.number]
    }

    /// The event in `bytes`, or `None` if they are not one: a type byte
    /// other than button or axis (with or without INIT), or a button whose
    /// value is not 0 or 1.
    pub fn from_bytes(bytes: [u8; EVENT_BYTES]) -> Option<Self> {
        let kind = match bytes[6] & !INIT {
            BUTTON => JsKind::Button,
            AXIS => JsKind::Axis,
            _ => return None,
        };
        let value = i16::from_le_bytes([bytes[4], bytes[5]]);
        if kind == JsKind::Button && !(0..=1).contains(&value) {
            return None;
        }
        Some(Self {
            time_ms: u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]),
            value,
            kind,
            init: bytes[6] & INIT != 0,
            number: bytes[7],
        })
    }
}

/// Events out of a byte stream that may hold other bytes: a window that
/// is not an event drops its first byte, counted, and the decoder looks
/// again one byte on, so a stream resynchronises after garbage.
#[derive(Debug, Default)]
pub struct JsDecoder {
    pending: [u8; EVENT_BYTES],
    len: usize,
    /// Bytes skipped because they began no event.
    pub skipped_bytes: u64,
}

impl JsDecoder {
    /// Feeds `bytes`; calls `event` for each event completed.
    pub fn push(&mut self, bytes: &[u8], mut event: impl FnMut(JsEvent)) {
        for &b in bytes {
            self.pending[self.len] = b;
            self.len += 1;
            if self.len < EVENT_BYTES {
                continue;
            }
            match JsEvent::from_bytes(self.pending) {
                Some(e) => {
                    event(e);
                    self.len = 0;
                }
                None => {
                    self.pending.copy_within(1.., 0);
                    self.len -= 1;
                    self.skipped_bytes += 1;
                }
            }
        }
    }

    /// Bytes held back as the start of an event not yet complete.
    pub fn pending_bytes(&self) -> usize {
        self.len
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis(number: u8, value: i16) -> JsEvent {
        JsEvent {
            time_ms: 1234,
            value,
            kind: JsKind::Axis,
            init: false,
            number,
        }
    }

    #[test]
    fn bytes_are_the_kernels_layout() {
        let e = axis(1, -32767);
        assert_eq!(e.to_bytes(), [0xd2, 0x04, 0, 0, 0x01, 0x80, 0x02, 1]);
        assert_eq!(JsEvent::from_bytes(e.to_bytes()), Some(e));
        let init = JsEvent {
            kind: JsKind::Button,
            init: true,
            value: 1,
            ..e
        };
        assert_eq!(init.to_bytes()[6], 0x81);
        assert_eq!(JsEvent::from_bytes(init.to_bytes()), Some(init));
    }

    #[test]
    fn events_split_across_reads_are_whole() {
        let mut d = JsDecoder::default();
        let mut got = vec![];
        let bytes: Vec<u8> = [axis(0, 100), axis(1, -5)]
            .iter()
            .flat_map(|e| e.to_bytes())
            .collect();
        for chunk in bytes.chunks(3) {
            d.push(chunk, |e| got.push(e));
        }
        assert_eq!(got, [axis(0, 100), axis(1, -5)]);
        assert_eq!(d.skipped_bytes, 0);
    }

    #[test]
    fn garbage_is_counted_and_skipped_and_the_stream_resynchronises() {
        let mut d = JsDecoder::default();
        let mut got = vec![];
        let mut bytes = vec![0xff, 0x07, 0x33];
        bytes.extend(axis(0, 7).to_bytes());
        bytes.extend(axis(1, 9).to_bytes());
        d.push(&bytes, |e| got.push(e));
        assert_eq!(got, [axis(0, 7), axis(1, 9)]);
        assert_eq!(d.skipped_bytes, 3);
        // Any stream at all: never a panic, every byte an event's, counted
        // or pending.
        let mut d = JsDecoder::default();
        let noise: Vec<u8> = (0..10_000u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect();
        let mut events = 0;
        d.push(&noise, |_| events += 1);
        assert_eq!(
            events * EVENT_BYTES + d.skipped_bytes as usize + d.pending_bytes(),
            noise.len()
        );
    }

    #[test]
    fn a_button_is_0_or_1() {
        let mut bytes = axis(2, 5).to_bytes();
        bytes[6] = BUTTON;
        assert_eq!(JsEvent::from_bytes(bytes), None);
        bytes[4] = 1;
        assert!(JsEvent::from_bytes(bytes).is_some());
    }
}
