//! The console's joystick rebuilt on the SBC. Snapshots in, the events a
//! joystick would have sent out, for the teleop process to read as its
//! device. Each fresh snapshot re-sends the axes, as a real stick's
//! jitter does, so that teleop's own rule (a deflected stick that goes
//! quiet pauses) sees the console's silence too; buttons go out only when
//! they change, since a press is an edge. Stale snapshots are dropped; a
//! console silent for longer than
//! the silence limit is an unplugged device (teleop's FAULT: the tip
//! holds), and its return is a device plugged in (DISABLED until an
//! explicit enable), exactly the rules of a local stick.

use crate::freshness::{Freshness, Stale};
use crate::message::InputSnapshot;
use teleop::js_event::{JsEvent, JsKind};

/// What the device should do after a snapshot or a tick.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MasterOutput {
    /// Nothing to send.
    Nothing,
    /// Open the device and report this state (INIT events), as a stick
    /// does when plugged in.
    Plug(Vec<JsEvent>),
    /// The axes as they stand, and the buttons that changed.
    Events(Vec<JsEvent>),
    /// Close the device: the console is gone.
    Unplug,
}

/// Why a snapshot was not applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Dropped {
    #[error(transparent)]
    Stale(#[from] Stale),
    #[error("snapshot {seq} after {last}: out of order")]
    OutOfOrder { seq: u64, last: u64 },
}

#[derive(Debug, Clone)]
pub struct RemoteMaster {
    freshness: Freshness,
    silence_ns: u64,
    axes: Vec<i16>,
    buttons: Vec<u8>,
    /// The newest snapshot applied and when (this side's clock, ns):
    /// `None` while unplugged.
    last: Option<(u64, u64)>,
}

impl RemoteMaster {
    pub fn new(freshness: Freshness, silence_ns: u64) -> Self {
        Self {
            freshness,
            silence_ns,
            axes: vec![],
            buttons: vec![],
            last: None,
        }
    }

    pub fn plugged(&self) -> bool {
        self.last.is_some()
    }

    /// Applies `s` if it is fresh and newer than the last. `now_unix_ns`
    /// is this side's wall clock, `now_ms` the device's event clock.
    pub fn on_snapshot(
        &mut self,
        s: &InputSnapshot,
        now_unix_ns: u64,
        now_ms: u32,
    ) -> Result<MasterOutput, Dropped> {
        self.freshness.check(s.sent_unix_ns, now_unix_ns)?;
        match self.last {
            Some((last, _)) if s.seq <= last => Err(Dropped::OutOfOrder { seq: s.seq, last }),
            Some(_) => {
                let events = self.changes(s, now_ms);
                self.last = Some((s.seq, now_unix_ns));
                Ok(if events.is_empty() {
                    MasterOutput::Nothing
                } else {
                    MasterOutput::Events(events)
                })
            }
            None => {
                self.axes = s.axes.clone();
                self.buttons = s.buttons.clone();
                self.last = Some((s.seq, now_unix_ns));
                Ok(MasterOutput::Plug(self.opening(now_ms)))
            }
        }
    }

    /// The device lost what was sent (it could not be opened or written):
    /// the next fresh snapshot plugs it in again with the whole state.
    pub fn forget(&mut self) {
        self.last = None;
    }

    /// Unplugs a console that has been silent (or only stale) too long.
    pub fn tick(&mut self, now_unix_ns: u64) -> MasterOutput {
        match self.last {
            Some((_, at)) if now_unix_ns.saturating_sub(at) > self.silence_ns => {
                self.last = None;
                MasterOutput::Unplug
            }
            _ => MasterOutput::Nothing,
        }
    }

    fn opening(&self, now_ms: u32) -> Vec<JsEvent> {
        let axes = self
            .axes
            .iter()
            .enumerate()
            .map(|(n, &v)| (JsKind::Axis, n, v));
        let buttons = self
            .buttons
            .iter()
            .enumerate()
            .map(|(n, &v)| (JsKind::Button, n, i16::from(v)));
        axes.chain(buttons)
            .map(|(kind, n, value)| event(kind, n, value, true, now_ms))
            .collect()
    }

    fn changes(&mut self, s: &InputSnapshot, now_ms: u32) -> Vec<JsEvent> {
        let mut out: Vec<JsEvent> = s
            .axes
            .iter()
            .enumerate()
            .map(|(n, &v)| event(JsKind::Axis, n, v, false, now_ms))
            .collect();
        self.axes = s.axes.clone();
        let mut buttons: Vec<i16> = self.buttons.iter().map(|&b| i16::from(b)).collect();
        let wanted: Vec<i16> = s.buttons.iter().map(|&b| i16::from(b)).collect();
        diff(&mut buttons, &wanted, |n, v| {
            out.push(event(JsKind::Button, n, v, false, now_ms));
        });
        self.buttons = s.buttons.clone();
        out
    }
}

/// Calls `changed` for each value of `new` that differs from `old` (a
/// value `old` lacks counts as changed), and makes `old` equal to `new`.
fn diff(old: &mut Vec<i16>, new: &[i16], mut changed: impl FnMut(usize, i16)) {
    for (n, &v) in new.iter().enumerate() {
        if old.get(n) != Some(&v) {
            changed(n, v);
        }
    }
    *old = new.to_vec();
}

fn event(kind: JsKind, number: usize, value: i16, init: bool, time_ms: u32) -> JsEvent {
    let number = u8::try_from(number).unwrap_or(u8::MAX);
    JsEvent {
        init,
        ..JsEvent::change(kind, number, value, time_ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn snap(seq: u64, sent_ms: u64, axes: &[i16], buttons: &[u8]) -> InputSnapshot {
        InputSnapshot {
            seq,
            sent_unix_ns: sent_ms * MS,
            axes: axes.to_vec(),
            buttons: buttons.to_vec(),
        }
    }

    fn master() -> RemoteMaster {
        RemoteMaster::new(Freshness::from_ms(150), 300 * MS)
    }

    #[test]
    fn the_first_fresh_snapshot_plugs_the_device_in_with_its_state() {
        let mut m = master();
        let out = m
            .on_snapshot(&snap(0, 1000, &[5, -5], &[1]), 1010 * MS, 7)
            .unwrap();
        let MasterOutput::Plug(events) = out else {
            panic!("{out:?}")
        };
        assert_eq!(events.len(), 3);
        assert!(events.iter().all(|e| e.init && e.time_ms == 7));
        assert_eq!((events[1].kind, events[1].value), (JsKind::Axis, -5));
        assert_eq!((events[2].kind, events[2].value), (JsKind::Button, 1));
        assert!(m.plugged());
    }

    #[test]
    fn axes_go_out_each_snapshot_buttons_when_they_change() {
        let mut m = master();
        m.on_snapshot(&snap(0, 1000, &[0, 0], &[0, 0]), 1000 * MS, 0)
            .unwrap();
        let out = m
            .on_snapshot(&snap(1, 1020, &[0, 0], &[0, 0]), 1020 * MS, 0)
            .unwrap();
        let MasterOutput::Events(e) = out else {
            panic!("{out:?}")
        };
        assert!(e.iter().all(|e| e.kind == JsKind::Axis), "{e:?}");
        let out = m
            .on_snapshot(&snap(2, 1040, &[0, 900], &[1, 0]), 1040 * MS, 40)
            .unwrap();
        let MasterOutput::Events(e) = out else {
            panic!("{out:?}")
        };
        let got: Vec<_> = e
            .iter()
            .map(|e| (e.kind, e.number, e.value, e.init))
            .collect();
        assert_eq!(
            got,
            [
                (JsKind::Axis, 0, 0, false),
                (JsKind::Axis, 1, 900, false),
                (JsKind::Button, 0, 1, false)
            ]
        );
    }

    #[test]
    fn a_stale_snapshot_is_never_applied() {
        let mut m = master();
        m.on_snapshot(&snap(0, 1000, &[0], &[0]), 1000 * MS, 0)
            .unwrap();
        // The deadman released, but it arrives 200 ms late.
        let late = m.on_snapshot(&snap(1, 1000, &[0], &[1]), 1200 * MS, 0);
        assert!(matches!(late, Err(Dropped::Stale(_))), "{late:?}");
        // The next fresh one carries the state, released or not.
        let out = m
            .on_snapshot(&snap(2, 1190, &[0], &[1]), 1200 * MS, 0)
            .unwrap();
        let MasterOutput::Events(e) = out else {
            panic!("{out:?}")
        };
        assert!(
            e.iter().any(|e| e.kind == JsKind::Button && e.value == 1),
            "{e:?}"
        );
    }

    #[test]
    fn out_of_order_snapshots_are_dropped() {
        let mut m = master();
        m.on_snapshot(&snap(5, 1000, &[0], &[]), 1000 * MS, 0)
            .unwrap();
        let e = m.on_snapshot(&snap(4, 1001, &[9], &[]), 1001 * MS, 0);
        assert_eq!(e, Err(Dropped::OutOfOrder { seq: 4, last: 5 }));
    }

    #[test]
    fn a_silent_console_unplugs_and_its_return_plugs_in_again() {
        let mut m = master();
        m.on_snapshot(&snap(0, 1000, &[100], &[1]), 1000 * MS, 0)
            .unwrap();
        assert_eq!(m.tick(1300 * MS), MasterOutput::Nothing);
        // Only stale input for a while is silence too.
        assert!(m
            .on_snapshot(&snap(1, 1000, &[0], &[0]), 1250 * MS, 0)
            .is_err());
        assert_eq!(m.tick(1301 * MS), MasterOutput::Unplug);
        assert!(!m.plugged());
        assert_eq!(m.tick(2000 * MS), MasterOutput::Nothing, "once");
        // A restarted console counts from 0 again.
        let out = m
            .on_snapshot(&snap(0, 5000, &[0], &[0]), 5000 * MS, 0)
            .unwrap();
        assert!(matches!(out, MasterOutput::Plug(_)), "{out:?}");
    }
}
