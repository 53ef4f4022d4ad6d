//! Conventional feedback: PID on the proximal position toward the
//! reference, assuming `chi_out = chi_in`. It cannot see the sheath's lost
//! motion, so it lags at every reversal and its error grows with `Phi_L`.

use crate::gains::LoopGains;
use crate::position_loop::PositionLoop;
use crate::{
    AxisSetpoint, Calibration, Command, Controller, Handover, Measurements, Reference, Scheme,
};

pub struct Feedback {
    loops: [PositionLoop; 2],
}

impl Feedback {
    /// Of the calibration it uses only the board servo's settling.
    pub fn new(cal: &Calibration, gains: LoopGains) -> Self {
        Self {
            loops: PositionLoop::per_axis(gains, cal),
        }
    }
}

impl Controller for Feedback {
    fn scheme(&self) -> Scheme {
        Scheme::Feedback
    }

    fn step(&mut self, m: &Measurements, r: &Reference, dt_s: f64) -> Command {
        let mut cmd = Command::default();
        for (d, axis) in cmd.axes.iter_mut().enumerate() {
            *axis = AxisSetpoint {
                position_m: self.loops[d].step(
                    r.chi_ref_m[d],
                    r.chi_ref_rate_m_per_s[d],
                    m.proximal[d].chi_in_m,
                    dt_s,
                ),
                tension_ff_n: self.loops[d].inherited_tension_n(dt_s),
            };
        }
        cmd
    }

    fn take_over(&mut self, from: &Handover) {
        for (l, a) in self.loops.iter_mut().zip(&from.command.axes) {
            l.take_over(a);
        }
    }
}
