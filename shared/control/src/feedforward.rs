//! Feedforward: the inverse of the hysteresis model (2)-(3) with parameters
//! identified offline at one configuration (160 deg), plus the motor
//! position loop. Accurate there; over- or under-compensates elsewhere.

use crate::calibration::Calibration;
use crate::gains::LoopGains;
use crate::position_loop::PositionLoop;
use crate::{AxisSetpoint, Command, Controller, Handover, Measurements, Reference, Scheme};
use models::{Hysteresis, HysteresisInverse};

pub struct Feedforward {
    params: [models::HysteresisParams; 2],
    inverse: Option<[HysteresisInverse; 2]>,
    loops: [PositionLoop; 2],
    previous_m: [f64; 2],
    /// Each tendon's travel since its last reversal when this scheme took
    /// over: the branch its inverse starts on (a replaced scheme that
    /// brought the tip down left the tendon on the release branch).
    inherited_travel_m: [f64; 2],
}

impl Feedforward {
    pub fn new(cal: &Calibration, gains: LoopGains) -> Self {
        Self {
            params: [cal.dofs[0].feedforward, cal.dofs[1].feedforward],
            inverse: None,
            loops: PositionLoop::per_axis(gains, cal),
            previous_m: [0.0; 2],
            inherited_travel_m: [0.0; 2],
        }
    }
}

impl Controller for Feedforward {
    fn scheme(&self) -> Scheme {
        Scheme::Feedforward
    }

    fn step(&mut self, m: &Measurements, r: &Reference, dt_s: f64) -> Command {
        if self.inverse.is_none() {
            self.previous_m = m.proximal.map(|p| p.chi_in_m);
        }
        let (params, travel_m) = (self.params, self.inherited_travel_m);
        let inverse = self.inverse.get_or_insert_with(|| {
            [0, 1].map(|d| {
                let chi_in_m = m.proximal[d].chi_in_m;
                HysteresisInverse::new(Hysteresis::after_travel(params[d], chi_in_m, travel_m[d]))
            })
        });
        let mut cmd = Command::default();
        for (d, axis) in cmd.axes.iter_mut().enumerate() {
            let target = inverse[d].step(r.chi_ref_m[d]);
            let rate = (target - self.previous_m[d]) / dt_s;
            self.previous_m[d] = target;
            *axis = AxisSetpoint {
                position_m: self.loops[d].step(target, rate, m.proximal[d].chi_in_m, dt_s),
                tension_ff_n: self.loops[d].inherited_tension_n(dt_s),
            };
        }
        cmd
    }

    fn take_over(&mut self, from: &Handover) {
        for (l, a) in self.loops.iter_mut().zip(&from.command.axes) {
            l.take_over(a);
        }
        self.inherited_travel_m = from.travel.map(|t| t.since_reversal_m());
    }
}
