//! A teleoperated session scored: the tip against the reference the
//! system published (the operator's, through `reference`), each hold and
//! how still the tip kept through it, the operating states in turn, and
//! each operator input's way to the wire. The operator experiment and
//! `capstan report` collect the same topics and score them here.

use crate::run::Trace;
use teleop::holds::{HeldStretch, Holds};
use teleop::{Hold, OperatingState};

/// What a session's topics said, as they arrived.
#[derive(Debug, Default, Clone)]
pub struct SessionLog {
    truth: Vec<msgs::Truth>,
    references: Vec<(u64, [f64; 2])>,
    /// `teleop/state`: sent, state, hold, leading.
    teleop: Vec<(u64, u8, u8, bool)>,
    /// Per operator input: its arrival and the time to the first frame
    /// written that followed it, ns.
    wire: Vec<(u64, u32)>,
}

/// One operating state and when it began, s from the session's time 0.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StateChange {
    pub at_s: f64,
    pub state: &'static str,
}

/// One hold, as the JSON reports it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct HoldScore {
    pub kind: &'static str,
    pub at_s: f64,
    pub until_s: f64,
    pub drift_mm: f64,
}

impl From<HeldStretch> for HoldScore {
    fn from(h: HeldStretch) -> Self {
        Self {
            kind: h.kind.name(),
            at_s: h.at_s,
            until_s: h.until_s,
            drift_mm: h.drift_mm,
        }
    }
}

/// A session scored over `[0, duration_s)` of its time.
#[derive(Debug, Clone)]
pub struct Session {
    /// The tip against the published reference, at each truth sample.
    pub trace: Trace,
    pub holds: Vec<HoldScore>,
    pub states: Vec<StateChange>,
    /// Each input's arrival to its first frame on the wire, ns.
    pub input_to_wire_ns: Vec<u64>,
    /// `teleop/state` codes that name no state or hold: counted, not read.
    pub unknown_codes: usize,
}

impl SessionLog {
    pub fn truth(&mut self, t: &msgs::Truth) {
        self.truth.push(*t);
    }

    pub fn reference(&mut self, r: &msgs::Reference) {
        self.references.push((r.header.sample_time_ns, r.chi_ref_m));
    }

    pub fn teleop(&mut self, s: &msgs::TeleopState) {
        self.teleop
            .push((s.header.sample_time_ns, s.state, s.hold, s.leading == 1));
    }

    /// A `motor/state`: the input it last timed, once per input.
    pub fn motor(&mut self, s: &msgs::MotorState) {
        let new = s.input_ns != 0 && self.wire.last().is_none_or(|w| w.0 != s.input_ns);
        if new {
            self.wire.push((s.input_ns, s.input_to_wire_ns));
        }
    }

    /// The stretches teleop led the system's reference, as CLOCK_MONOTONIC
    /// ns from its first `teleop/state` saying so to its last.
    pub fn leading_spans(&mut self) -> Vec<(u64, u64)> {
        self.sort();
        let mut spans: Vec<(u64, u64)> = vec![];
        let mut open: Option<(u64, u64)> = None;
        for &(t, _, _, leading) in &self.teleop {
            match (leading, open.as_mut()) {
                (true, Some(span)) => span.1 = t,
                (true, None) => open = Some((t, t)),
                (false, Some(_)) => spans.extend(open.take()),
                (false, None) => {}
            }
        }
        spans.extend(open);
        spans
    }

    fn sort(&mut self) {
        self.truth.sort_by_key(|t| t.header.sample_time_ns);
        self.references.sort_by_key(|r| r.0);
        self.teleop.sort_by_key(|s| s.0);
    }

    /// The session from CLOCK_MONOTONIC `epoch_ns` to `duration_s` after.
    pub fn score(&mut self, epoch_ns: u64, duration_s: f64) -> Session {
        let time_s = |ns: u64| node_time_s(epoch_ns, ns);
        let within = |ns: u64| (0.0..duration_s).contains(&time_s(ns));
        self.sort();
        let mut trace = Trace::default();
        let mut holds = Holds::default();
        let mut states = StateTrack::default();
        let mut teleop = self.teleop.iter().peekable();
        for t in self
            .truth
            .iter()
            .filter(|t| within(t.header.sample_time_ns))
        {
            let at_ns = t.header.sample_time_ns;
            let Some(chi_ref_m) = reference_at(&self.references, at_ns) else {
                continue;
            };
            while let Some(&(sent_ns, state, hold, _)) = teleop.next_if(|s| s.0 <= at_ns) {
                states.take(time_s(sent_ns).max(0.0), state, hold);
            }
            let now_s = time_s(at_ns);
            holds.observe(now_s, states.hold, t.chi_out_m.map(|x| x * 1e3));
            trace.push(now_s, chi_ref_m, t.chi_out_m, t.chi_in_m, t.phi_l_rad);
        }
        let input_to_wire_ns = self
            .wire
            .iter()
            .filter(|w| within(w.0))
            .map(|w| u64::from(w.1))
            .collect();
        Session {
            trace,
            holds: holds.finish().into_iter().map(HoldScore::from).collect(),
            states: states.changes,
            input_to_wire_ns,
            unknown_codes: states.unknown_codes,
        }
    }
}

/// The operating state and hold as `teleop/state` samples arrive.
#[derive(Debug, Default)]
struct StateTrack {
    hold: Option<Hold>,
    changes: Vec<StateChange>,
    unknown_codes: usize,
}

impl StateTrack {
    /// A sample sent at `at_s` (those before time 0 count from it).
    fn take(&mut self, at_s: f64, state: u8, hold: u8) {
        let (Some(state), Ok(hold)) = (OperatingState::from_code(state), Hold::from_code(hold))
        else {
            self.unknown_codes += 1;
            return;
        };
        self.hold = hold;
        match self.changes.last_mut() {
            Some(last) if last.state == state.crtk() => {}
            // Changes before time 0 leave only the state it began in.
            Some(last) if last.at_s == at_s => last.state = state.crtk(),
            _ => self.changes.push(StateChange {
                at_s,
                state: state.crtk(),
            }),
        }
    }
}

/// Scenario time of `at_ns` on a run starting at `epoch_ns`, s.
fn node_time_s(epoch_ns: u64, at_ns: u64) -> f64 {
    (i128::from(at_ns) - i128::from(epoch_ns)) as f64 * 1e-9
}

/// The published reference at `at_ns`, between the samples either side
/// (the controller reads it so, at each cycle's own time); none before the
/// first or after the last sample.
fn reference_at(references: &[(u64, [f64; 2])], at_ns: u64) -> Option<[f64; 2]> {
    let k = references.partition_point(|r| r.0 <= at_ns);
    let (a, b) = (references.get(k.checked_sub(1)?)?, references.get(k));
    match b {
        Some(b) => {
            let w = (at_ns - a.0) as f64 / (b.0 - a.0) as f64;
            Some([0, 1].map(|d| a.1[d] + w * (b.1[d] - a.1[d])))
        }
        None => (a.0 == at_ns).then_some(a.1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const EPOCH: u64 = 1_000 * MS;

    fn truth(at_ns: u64, x_m: f64) -> msgs::Truth {
        msgs::Truth {
            header: msgs::Header {
                seq: at_ns / MS,
                sample_time_ns: at_ns,
            },
            chi_out_m: [x_m, 0.0],
            ..Default::default()
        }
    }

    fn reference(at_ns: u64, x_m: f64) -> msgs::Reference {
        msgs::Reference {
            header: msgs::Header {
                seq: at_ns / MS,
                sample_time_ns: at_ns,
            },
            chi_ref_m: [x_m, 0.0],
            ..Default::default()
        }
    }

    fn teleop(at_ns: u64, state: OperatingState, hold: Option<Hold>) -> msgs::TeleopState {
        msgs::TeleopState {
            header: msgs::Header {
                seq: 0,
                sample_time_ns: at_ns,
            },
            state: state.code(),
            hold: Hold::code(hold),
            ..Default::default()
        }
    }

    #[test]
    fn the_tip_is_scored_against_the_published_reference_and_each_hold_by_its_drift() {
        let mut log = SessionLog::default();
        // The reference rises 1 mm/s for 1 s, then holds; the tip follows
        // 0.1 mm behind, then creeps 0.05 mm on in the hold.
        for k in 0..2000u64 {
            let t_s = k as f64 * 1e-3;
            let r_m = 1e-3 * t_s.min(1.0);
            log.reference(&reference(EPOCH + k * MS, r_m));
            let lag = if t_s < 1.0 {
                1e-4
            } else {
                1e-4 - 5e-5 * (t_s - 1.0).min(1.0)
            };
            log.truth(&truth(EPOCH + k * MS + MS / 2, r_m - lag));
        }
        log.teleop(&teleop(EPOCH, OperatingState::Enabled, None));
        log.teleop(&teleop(
            EPOCH + 1000 * MS,
            OperatingState::Enabled,
            Some(Hold::Deadman),
        ));
        log.teleop(&teleop(
            EPOCH + 1500 * MS,
            OperatingState::Fault,
            Some(Hold::Fault),
        ));
        let s = log.score(EPOCH, 1.9);
        assert_eq!(s.trace.time_s.len(), 1900, "every truth sample inside");
        // Half a sample after each reference sample: between it and the next.
        let err_mm = (s.trace.chi_ref_m[10][0] - s.trace.chi_out_m[10][0]) * 1e3;
        assert!((err_mm - 0.1 - 0.0005).abs() < 1e-9, "{err_mm}");
        let kinds: Vec<_> = s.holds.iter().map(|h| h.kind).collect();
        assert_eq!(kinds, ["deadman", "fault"]);
        assert!((s.holds[0].drift_mm - 0.025).abs() < 2e-3, "{:?}", s.holds);
        assert!((s.holds[0].at_s - 1.0005).abs() < 1e-9);
        let states: Vec<_> = s.states.iter().map(|c| c.state).collect();
        assert_eq!(states, ["ENABLED", "FAULT"]);
        assert_eq!(s.unknown_codes, 0);
    }

    #[test]
    fn the_stretches_teleop_led_are_found() {
        let mut log = SessionLog::default();
        for (k, leading) in [0, 1, 1, 1, 0, 0, 1, 1].into_iter().enumerate() {
            let mut s = teleop(EPOCH + k as u64 * MS, OperatingState::Enabled, None);
            s.leading = leading;
            log.teleop(&s);
        }
        let spans = log.leading_spans();
        assert_eq!(
            spans,
            [
                (EPOCH + MS, EPOCH + 3 * MS),
                (EPOCH + 6 * MS, EPOCH + 7 * MS)
            ]
        );
    }

    #[test]
    fn each_input_is_timed_once_and_a_bad_code_is_counted() {
        let mut log = SessionLog::default();
        for (k, (input_ns, ns)) in [
            (0, 0),
            (EPOCH + MS, 900_000),
            (EPOCH + MS, 900_000),
            (EPOCH + 5 * MS, 1_200_000),
        ]
        .into_iter()
        .enumerate()
        {
            log.motor(&msgs::MotorState {
                header: msgs::Header {
                    seq: k as u64,
                    sample_time_ns: EPOCH + k as u64 * MS,
                },
                input_ns,
                input_to_wire_ns: ns,
                ..Default::default()
            });
        }
        let mut bad = teleop(EPOCH, OperatingState::Enabled, None);
        bad.hold = 9;
        log.teleop(&bad);
        log.reference(&reference(EPOCH, 0.0));
        log.reference(&reference(EPOCH + 2 * MS, 0.0));
        log.truth(&truth(EPOCH + MS, 0.0));
        let s = log.score(EPOCH, 1.0);
        assert_eq!(s.input_to_wire_ns, [900_000, 1_200_000]);
        assert_eq!((s.unknown_codes, s.states.len()), (1, 0));
    }
}
