//! The mixed scheme (the paper's contribution): the adaptive scheme plus the
//! discrete static model driven by the measured `Phi_L`.
//!
//! - When the configuration moves, the static capstan model re-seeds the
//!   continuous model's parameters at once (slope, gap, offset transferred
//!   from the configuration they were valid at to the measured one); the
//!   adaptive law then refines them. While the tube is still moving the
//!   regression is inconsistent, so adaptation pauses briefly.
//! - Beside the displacement signal it supplies the tension control signal
//!   `T_in_ctrl = T_out_req(chi_ref) * exp(zeta*mu*(Phi_L + P))`, smoothed by
//!   the load-disturbance filter `Fd` and fed forward to the servo.

use crate::adaptive::AdaptiveDof;
use crate::calibration::Calibration;
use crate::change::PhiMonitor;
use crate::filter::SecondOrderFilter;
use crate::gains::AdaptiveGains;
use crate::{proximal_finite, Command, Controller, Measurements, Reference, Scheme};
use models::Direction;

/// A move of the averaged `Phi_L` beyond this is a configuration change
/// (about seven standard deviations of the averaged ADS noise).
const CHANGE_THRESHOLD_DEG: f64 = 5.0;
/// Adaptation pauses for this long after the last detected move.
const ADAPT_HOLDOFF_S: f64 = 0.25;

pub struct Mixed {
    cal: Calibration,
    dofs: [AdaptiveDof; 2],
    monitor: PhiMonitor,
    /// The configuration the current parameters are valid at.
    params_phi_l_rad: f64,
    phi_l_rad: Option<f64>,
    last_move_s: f64,
    load_filters: [SecondOrderFilter; 2],
    direction: [Direction; 2],
    last: Option<Command>,
}

impl Mixed {
    pub fn new(cal: &Calibration, gains: AdaptiveGains, dt_s: f64) -> Self {
        Self {
            dofs: [0, 1]
                .map(|d| AdaptiveDof::new(&cal.dofs[d], cal.dofs[d].adaptive_start, gains, dt_s)),
            monitor: PhiMonitor::new(CHANGE_THRESHOLD_DEG.to_radians()),
            params_phi_l_rad: cal.adaptive_phi_l_rad,
            phi_l_rad: None,
            last_move_s: f64::NEG_INFINITY,
            load_filters: [SecondOrderFilter::new(gains.load_filter_s, dt_s); 2],
            cal: cal.clone(),
            direction: [Direction::Pull; 2],
            last: None,
        }
    }

    /// Re-seeds both DOFs from the static model when `Phi_L` has moved.
    fn track_configuration(&mut self, time_s: f64, phi_l_rad: f64) {
        let Some(moved) = self.monitor.update(phi_l_rad) else {
            return;
        };
        for (d, dof) in self.dofs.iter_mut().enumerate() {
            let seeded = self
                .cal
                .transfer(d, dof.params(), self.params_phi_l_rad, moved.to_rad);
            dof.reseed(seeded);
        }
        self.params_phi_l_rad = moved.to_rad;
        self.phi_l_rad = Some(moved.to_rad);
        if moved.from_rad.is_some() {
            self.last_move_s = time_s;
        }
    }

    /// The static model's tension signal for one DOF, above pre-tension.
    fn tension_signal_n(&self, dof: usize, r: &Reference) -> f64 {
        let Some(phi) = self.phi_l_rad else {
            return 0.0;
        };
        let cal = &self.cal.dofs[dof];
        let t_out = cal.lookup.t_out_for_chi_n(r.chi_ref_m[dof]);
        let dir = if r.chi_ref_rate_m_per_s[dof] >= 0.0 {
            Direction::Pull
        } else {
            Direction::Release
        };
        cal.capstan.required_input_tension(t_out, phi, dir) - cal.capstan.t0_n
    }
}

impl Controller for Mixed {
    fn scheme(&self) -> Scheme {
        Scheme::Mixed
    }

    fn step(&mut self, m: &Measurements, r: &Reference, dt_s: f64) -> Command {
        if !proximal_finite(m) {
            return *self.last.get_or_insert(Command::default());
        }
        if let Some(s) = &m.shape {
            self.track_configuration(m.time_s, s.phi_l_rad);
        }
        let adapt = m.time_s - self.last_move_s > ADAPT_HOLDOFF_S;
        let mut cmd = Command::default();
        for d in 0..2 {
            if let Some(s) = &m.shape {
                self.dofs[d].observe(s.sample_time_s, s.theta_rad[d], adapt);
            }
            let dir = if r.chi_ref_rate_m_per_s[d] > 0.0 {
                Direction::Pull
            } else if r.chi_ref_rate_m_per_s[d] < 0.0 {
                Direction::Release
            } else {
                self.direction[d]
            };
            self.direction[d] = dir;
            let cal = &self.cal.dofs[d];
            let phi = self.phi_l_rad;
            let inverse = phi.map(|phi| {
                move |y: f64| cal.capstan.sliding_input_m(y, cal.lookup.t_out_for_chi_n(y), phi, dir)
            });
            cmd.axes[d].position_m = self.dofs[d].step_with(m.time_s, m.proximal[d].chi_in_m, r.chi_ref_m[d], dt_s, inverse);
        }
        for d in 0..2 {
            let signal = self.tension_signal_n(d, r);
            let ff = self.load_filters[d].step(if signal.is_finite() { signal } else { 0.0 });
            cmd.axes[d].tension_ff_n = ff;
        }
        self.last = Some(cmd);
        cmd
    }
}
