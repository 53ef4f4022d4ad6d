//! The simulated master device: an operator trace replayed as the bytes a
//! joystick's driver sends, each event at its time, to whatever stands in
//! for the device (a FIFO or a PTY the teleop process reads).

use crate::{JsEvent, Mapping, OperatorTrace};
use std::io::Write;
use std::time::{Duration, Instant};

/// A trace's events, sent in order.
#[derive(Debug, Clone)]
pub struct Replay {
    /// From the trace's start, s; the opening (INIT) events first.
    events: Vec<(f64, JsEvent)>,
    next: usize,
}

impl Replay {
    pub fn new(trace: &OperatorTrace, mapping: &Mapping) -> Self {
        let events = trace.events(mapping);
        let next = events.iter().take_while(|e| e.1.init).count();
        Self { events, next }
    }

    /// The trace's length, s.
    pub fn duration_s(&self) -> f64 {
        self.events.last().map_or(0.0, |e| e.0)
    }

    /// Back to the trace's start.
    pub fn rewind(&mut self) {
        self.next = self.events.iter().take_while(|e| e.1.init).count();
    }

    /// What a device opened at `t_s` reports first, as the kernel does:
    /// each axis and button as the trace has it then, flagged INIT.
    pub fn opening_at(&self, t_s: f64) -> Vec<u8> {
        let mut last: Vec<JsEvent> = vec![];
        for (_, e) in self.events.iter().take_while(|e| e.0 <= t_s || e.1.init) {
            match last
                .iter_mut()
                .find(|l| (l.kind, l.number) == (e.kind, e.number))
            {
                Some(l) => *l = *e,
                None => last.push(*e),
            }
        }
        last.iter()
            .flat_map(|e| JsEvent { init: true, ..*e }.to_bytes())
            .collect()
    }

    /// The events due by `t_s` not yet sent, appended to `out`.
    pub fn due(&mut self, t_s: f64, out: &mut Vec<u8>) {
        while let Some((_, e)) = self.events.get(self.next).filter(|e| e.0 <= t_s) {
            out.extend(e.to_bytes());
            self.next += 1;
        }
    }

    /// Skips the events due by `t_s` unsent: the device was unplugged.
    pub fn skip_to(&mut self, t_s: f64) {
        while self.events.get(self.next).is_some_and(|e| e.0 <= t_s) {
            self.next += 1;
        }
    }

    /// When the next event is due, s; `None` at the end.
    pub fn next_at_s(&self) -> Option<f64> {
        self.events.get(self.next).map(|e| e.0)
    }
}

/// Writes `replay`'s events from where it stands until `until_s`, each
/// at `start` plus its time, and returns the bytes written. A write error
/// (the reader went away) ends it.
pub fn play(
    device: &mut impl Write,
    replay: &mut Replay,
    start: Instant,
    until_s: f64,
) -> std::io::Result<usize> {
    play_with(device, replay, start, until_s, || {})
}

/// [`play`], calling `written` after each write (a service's watchdog).
pub fn play_with(
    device: &mut impl Write,
    replay: &mut Replay,
    start: Instant,
    until_s: f64,
    mut written: impl FnMut(),
) -> std::io::Result<usize> {
    let (mut bytes, mut total) = (Vec::new(), 0);
    while let Some(at_s) = replay.next_at_s().filter(|&t| t < until_s) {
        let due = start + Duration::from_secs_f64(at_s.max(0.0));
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
        bytes.clear();
        replay.due(at_s, &mut bytes);
        device.write_all(&bytes)?;
        total += bytes.len();
        written();
    }
    Ok(total)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{JsDecoder, Master};

    const TRACE: &str =
        "time_s,x,y,deadman,clutch\n0.0,0,0,0,0\n0.02,0.5,0,1,0\n0.04,0.5,0.2,1,1\n0.06,0,0,0,0\n";

    fn replay() -> Replay {
        Replay::new(
            &OperatorTrace::parse(TRACE).unwrap(),
            &Mapping::generic_gamepad(),
        )
    }

    fn master_after(bytes: &[u8]) -> Master {
        let (mut master, mut decoder) = (Master::default(), JsDecoder::default());
        decoder.push(bytes, |e| master.apply(e, &Mapping::generic_gamepad(), 0.0));
        assert_eq!(decoder.skipped_bytes, 0);
        master
    }

    #[test]
    fn a_replay_sends_each_event_once_at_its_time_and_rewinds() {
        let mut r = replay();
        let mut out = vec![];
        r.due(0.01, &mut out);
        assert!(out.is_empty(), "the first row is the opening's");
        r.due(0.03, &mut out);
        let m = master_after(&out);
        assert!(m.deadman && m.deflection[0] > 0.4);
        r.due(0.03, &mut out);
        assert_eq!(out.len(), 3 * 8, "two axes and the deadman, once");
        assert_eq!(r.next_at_s(), Some(0.04));
        r.rewind();
        assert_eq!(r.next_at_s(), Some(0.02));
        assert_eq!(r.duration_s(), 0.06);
    }

    #[test]
    fn a_device_opened_mid_trace_reports_the_state_then_as_init_events() {
        let r = replay();
        let bytes = r.opening_at(0.045);
        let m = master_after(&bytes);
        assert!(m.deadman && m.clutch && m.deflection[1] != 0.0, "{m:?}");
        assert!(bytes.chunks(8).all(|e| e[6] & 0x80 != 0), "all INIT");
        assert_eq!(bytes.len(), 4 * 8, "two axes, two buttons");
        let mut r = r;
        r.skip_to(0.045);
        assert_eq!(r.next_at_s(), Some(0.06));
    }

    #[test]
    fn play_writes_the_events_on_time() {
        let mut r = replay();
        let start = Instant::now();
        let mut out = vec![];
        let n = play(&mut out, &mut r, start, 1.0).unwrap();
        assert!(start.elapsed() >= Duration::from_millis(60));
        assert_eq!(n, out.len());
        assert!(!master_after(&out).deadman, "the trace's last row");
        assert_eq!(r.next_at_s(), None);
    }
}
