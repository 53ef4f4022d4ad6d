//! The configuration of the insertion tube over time: `Phi_L(t)`, changed
//! quickly (by hand, in the paper) a few times during a run.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConfigChange {
    /// Onset of the change.
    pub at_s: f64,
    pub to_phi_l_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConfigSchedule {
    pub initial_phi_l_deg: f64,
    pub changes: Vec<ConfigChange>,
    /// How long one change takes (smooth, raised-cosine).
    pub transition_s: f64,
}

impl ConfigSchedule {
    pub fn constant(phi_l_deg: f64) -> Self {
        Self {
            initial_phi_l_deg: phi_l_deg,
            changes: vec![],
            transition_s: 0.3,
        }
    }

    /// From `initial_phi_l_deg`, changes `(at_s, to_phi_l_deg)` each taking
    /// `transition_s`.
    pub fn stepping(initial_phi_l_deg: f64, changes: &[(f64, f64)], transition_s: f64) -> Self {
        Self {
            initial_phi_l_deg,
            changes: changes
                .iter()
                .map(|&(at_s, to_phi_l_deg)| ConfigChange { at_s, to_phi_l_deg })
                .collect(),
            transition_s,
        }
    }

    /// The same schedule with every change `by_s` later.
    pub fn delayed(mut self, by_s: f64) -> Self {
        for c in &mut self.changes {
            c.at_s += by_s;
        }
        self
    }

    /// `base` run again `delay_s` later, after the tube returns from
    /// `from_phi_l_deg` (where the last run left it) to the initial
    /// configuration, a change that begins at `now_s`.
    pub fn rerun(base: &Self, from_phi_l_deg: f64, now_s: f64, delay_s: f64) -> Self {
        let back = ConfigChange {
            at_s: now_s,
            to_phi_l_deg: base.initial_phi_l_deg,
        };
        Self {
            initial_phi_l_deg: from_phi_l_deg,
            changes: std::iter::once(back)
                .chain(base.clone().delayed(delay_s).changes)
                .collect(),
            transition_s: base.transition_s,
        }
    }

    /// Accumulated bend angle of the insertion tube at `t_s`.
    pub fn phi_l_rad(&self, t_s: f64) -> f64 {
        let mut from = self.initial_phi_l_deg;
        for c in &self.changes {
            if t_s < c.at_s {
                break;
            }
            let x = ((t_s - c.at_s) / self.transition_s.max(1e-6)).min(1.0);
            let blend = 0.5 - 0.5 * (std::f64::consts::PI * x).cos();
            if x < 1.0 {
                return (from + (c.to_phi_l_deg - from) * blend).to_radians();
            }
            from = c.to_phi_l_deg;
        }
        from.to_radians()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changes_smoothly_between_levels() {
        let s = ConfigSchedule {
            initial_phi_l_deg: 160.0,
            changes: vec![
                ConfigChange {
                    at_s: 10.0,
                    to_phi_l_deg: 90.0,
                },
                ConfigChange {
                    at_s: 20.0,
                    to_phi_l_deg: 45.0,
                },
            ],
            transition_s: 0.4,
        };
        let deg = |t: f64| s.phi_l_rad(t).to_degrees();
        assert!((deg(5.0) - 160.0).abs() < 1e-9);
        assert!((deg(10.2) - 125.0).abs() < 1e-9, "half way");
        assert!((deg(15.0) - 90.0).abs() < 1e-9);
        assert!((deg(30.0) - 45.0).abs() < 1e-9);
    }

    #[test]
    fn a_rerun_returns_the_tube_then_repeats_the_schedule_later() {
        let base = ConfigSchedule::stepping(160.0, &[(10.0, 90.0)], 0.4);
        let s = ConfigSchedule::rerun(&base, 180.0, 50.0, 53.0);
        let deg = |t: f64| s.phi_l_rad(t).to_degrees();
        assert!(
            (deg(49.9) - 180.0).abs() < 1e-9,
            "where the last run left it"
        );
        assert!((deg(50.2) - 170.0).abs() < 1e-9, "half way back");
        assert!((deg(55.0) - 160.0).abs() < 1e-9, "back at the start");
        assert!(
            (deg(63.2) - 125.0).abs() < 1e-9,
            "the first change, 53 s late"
        );
        assert!((deg(70.0) - 90.0).abs() < 1e-9);
    }
}
