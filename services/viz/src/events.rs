//! What happened, for the log panel: a configuration change beginning and
//! settling, the guard holding and releasing, the link going down, the
//! controller switching scheme or instance, teleoperation changing state.
//! Pure: each sample goes in, a line comes out when something changed.

use msgs::{ConfigState, ControllerStatus, MotorState, TeleopState};

/// How much a line matters (Foxglove's log levels).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Warning,
}

/// One line of the log: when (the sample's CLOCK_MONOTONIC ns), how much
/// it matters, who says it, what.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub time_ns: u64,
    pub level: Level,
    pub source: &'static str,
    pub message: String,
}

/// The last state of each thing watched.
#[derive(Debug, Clone, Default)]
pub struct Watch {
    settled: Option<bool>,
    io_flags: Option<u8>,
    active: Option<(u64, u8)>,
    teleop: Option<u8>,
}

impl Watch {
    pub fn config(&mut self, c: &ConfigState) -> Option<Event> {
        let settled = c.settled == 1;
        let was = self.settled.replace(settled);
        let event = |message| Event {
            time_ns: c.header.sample_time_ns,
            level: Level::Info,
            source: "change-detector",
            message,
        };
        let phi_l_deg = c.phi_l_rad.to_degrees();
        match (was, settled) {
            (Some(true), false) => Some(event(format!(
                "configuration change began at Phi_L {phi_l_deg:.1} deg"
            ))),
            (Some(false), true) => Some(event(format!(
                "configuration settled at Phi_L {phi_l_deg:.1} deg (changed by {:.1} deg)",
                c.magnitude_rad.to_degrees()
            ))),
            _ => None,
        }
    }

    pub fn guard(&mut self, m: &MotorState) -> Vec<Event> {
        let was = self.io_flags.replace(m.io_flags).unwrap_or(0);
        let flags = [
            (
                MotorState::HOLDING,
                "holds the tendons",
                "released the hold",
            ),
            (
                MotorState::LINK_DOWN,
                "lost the board's link",
                "has the board's link again",
            ),
            (
                MotorState::REJECTING,
                "refuses the lease holder's commands",
                "accepts commands again",
            ),
        ];
        flags
            .into_iter()
            .filter(|(bit, ..)| (was ^ m.io_flags) & bit != 0)
            .map(|(bit, set, cleared)| {
                let now_set = m.io_flags & bit != 0;
                Event {
                    time_ns: m.header.sample_time_ns,
                    level: if now_set { Level::Warning } else { Level::Info },
                    source: "motor-io",
                    message: format!("motor-io {}", if now_set { set } else { cleared }),
                }
            })
            .collect()
    }

    /// Only the active instance's status says what commands the motors.
    pub fn controller(&mut self, s: &ControllerStatus) -> Option<Event> {
        if s.active != 1 {
            return None;
        }
        let now = (s.instance_id, s.scheme);
        let was = self.active.replace(now)?;
        (was != now).then(|| {
            let scheme = control::Scheme::ALL
                .get(usize::from(s.scheme))
                .map_or_else(|| format!("scheme {}", s.scheme), |k| k.to_string());
            Event {
                time_ns: s.header.sample_time_ns,
                level: Level::Info,
                source: "controller",
                message: format!(
                    "instance {} commands with {scheme}",
                    s.instance_name.as_str()
                ),
            }
        })
    }

    pub fn teleop(&mut self, t: &TeleopState) -> Option<Event> {
        let was = self.teleop.replace(t.state);
        (was.is_some() && was != Some(t.state)).then(|| Event {
            time_ns: t.header.sample_time_ns,
            level: if t.state == 3 {
                Level::Warning
            } else {
                Level::Info
            },
            source: "teleop",
            message: format!("teleop {}", remote::operator::teleop_state_name(t.state)),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_configuration_change_is_told_at_its_onset_and_when_it_settles() {
        let mut w = Watch::default();
        let state = |settled| ConfigState {
            settled,
            phi_l_rad: 1.0,
            ..Default::default()
        };
        assert_eq!(w.config(&state(1)), None);
        assert!(w.config(&state(0)).unwrap().message.contains("began"));
        assert_eq!(w.config(&state(0)), None);
        assert!(w.config(&state(1)).unwrap().message.contains("settled"));
    }

    #[test]
    fn the_guard_s_hold_is_a_warning_and_its_release_news() {
        let mut w = Watch::default();
        let state = |io_flags| MotorState {
            io_flags,
            ..Default::default()
        };
        assert!(w.guard(&state(0)).is_empty());
        let hold = w.guard(&state(MotorState::HOLDING));
        assert_eq!(hold.len(), 1);
        assert_eq!(hold[0].level, Level::Warning);
        assert_eq!(w.guard(&state(0))[0].message, "motor-io released the hold");
    }

    #[test]
    fn a_switch_and_a_teleop_change_are_told_once() {
        let mut w = Watch::default();
        let status = |scheme, active| ControllerStatus {
            instance_id: 7,
            scheme,
            active,
            ..Default::default()
        };
        assert_eq!(w.controller(&status(0, 1)), None);
        assert_eq!(w.controller(&status(3, 0)), None);
        assert!(w
            .controller(&status(3, 1))
            .unwrap()
            .message
            .ends_with("with mixed"));
        let teleop = |state| TeleopState {
            state,
            ..Default::default()
        };
        assert_eq!(w.teleop(&teleop(0)), None);
        assert_eq!(w.teleop(&teleop(1)).unwrap().message, "teleop ENABLED");
    }
}
