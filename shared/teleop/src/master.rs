//! The master device as the last events left it: the stick's deflection
//! per DOF and the deadman, clutch and mode buttons.

use crate::{JsEvent, JsKind, Mapping, DOFS};

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Master {
    /// Per DOF, in [-1, 1] after the mapping.
    pub deflection: [f64; DOFS],
    pub deadman: bool,
    pub clutch: bool,
    /// Presses of the mode button not yet taken by the motion.
    pub mode_presses: u32,
    /// When the last event arrived, s on the caller's clock; `None` before
    /// the first.
    pub last_event_s: Option<f64>,
}

impl Master {
    /// Takes one event that arrived at `now_s`.
    pub fn apply(&mut self, event: JsEvent, mapping: &Mapping, now_s: f64) {
        self.last_event_s = Some(now_s);
        match event.kind {
            JsKind::Axis => {
                if let Some((dof, d)) = mapping.deflection(event.number, event.value) {
                    self.deflection[dof] = d;
                }
            }
            JsKind::Button => {
                let down = event.value == 1;
                if event.number == mapping.deadman_button {
                    self.deadman = down;
                } else if event.number == mapping.clutch_button {
                    self.clutch = down;
                } else if Some(event.number) == mapping.mode_button && down && !event.init {
                    self.mode_presses += 1;
                }
            }
        }
    }

    /// Whether the stick is off centre (past the deadband).
    pub fn deflected(&self) -> bool {
        self.deflection.iter().any(|d| *d != 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(kind: JsKind, number: u8, value: i16) -> JsEvent {
        JsEvent::change(kind, number, value, 0)
    }

    #[test]
    fn events_set_the_stick_and_the_buttons() {
        let m = Mapping::generic_gamepad();
        let mut master = Master::default();
        master.apply(event(JsKind::Axis, 1, -32767), &m, 0.5);
        master.apply(event(JsKind::Button, 4, 1), &m, 0.6);
        master.apply(event(JsKind::Button, 0, 1), &m, 0.7);
        master.apply(event(JsKind::Button, 0, 0), &m, 0.8);
        assert_eq!(master.deflection, [0.0, 1.0]);
        assert!(master.deadman && !master.clutch && master.deflected());
        assert_eq!(master.mode_presses, 1);
        assert_eq!(master.last_event_s, Some(0.8));
    }
}
