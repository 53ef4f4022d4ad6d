//! Adaptive control (Do et al. type): the inverse of (2)-(3) with its
//! parameters adapted online from the distal estimate of the ADS.
//!
//! With `z = h*zn`, where the normalised loop state `zn` follows the measured
//! proximal input, the model output `c*chi_in + h*zn + d` is linear in
//! `(c, h, d)`. Each ADS sample (bending angle -> `chi_out` through the
//! calibration lookup table) updates them by a normalised gradient law on
//! the prediction error, matched to the regressor at the sample's own time
//! (the ADS is delayed). An integral on the distal tracking error removes
//! what the model cannot explain. It starts from parameters learnt at
//! another configuration and, after a change, must re-learn them from the
//! motion: the gap only shows at reversals.

use crate::calibration::{Calibration, DofCalibration};
use crate::distal::DistalTracker;
use crate::gains::AdaptiveGains;
use crate::position_loop::PositionLoop;
use crate::{inputs_finite, AxisSetpoint, Command, Controller, Measurements, Reference, Scheme};
use models::{HysteresisInverse, HysteresisParams};

/// Reference speed below which a sample carries no information on the
/// loop's slope and gap: at rest the gradient law only sees noise and the
/// distal integral's own correction, and it wound the tendon to the
/// stroke limit on the live rig.
const MIN_EXCITATION_M_PER_S: f64 = 0.5e-3;

/// What the adaptive law needs of one cycle.
#[derive(Debug, Clone, Copy, Default)]
struct Regressor {
    chi_in_m: f64,
    zn: f64,
    excited: bool,
}

/// The adaptive law and inverse for one DOF.
#[derive(Debug, Clone)]
struct AdaptiveDof {
    gains: AdaptiveGains,
    distal: DistalTracker<Regressor>,
    params: HysteresisParams,
    inverse: HysteresisInverse,
    position: PositionLoop,
    zn: f64,
    last_chi_in_m: f64,
    started: bool,
    /// The inverse's place on its loop is known: from the reference's
    /// motion, or from an ADS sample taken at rest (see [`Self::place`]).
    placed: bool,
}

impl AdaptiveDof {
    pub fn new(
        cal: &DofCalibration,
        start: HysteresisParams,
        gains: AdaptiveGains,
        dt_s: f64,
    ) -> Self {
        Self {
            gains,
            distal: DistalTracker::new(cal.lookup.clone(), gains.k_track_per_s),
            params: start,
            inverse: HysteresisInverse::new(start, 0.0),
            position: PositionLoop::new(gains.position, dt_s),
            zn: 0.0,
            last_chi_in_m: 0.0,
            started: false,
            placed: false,
        }
    }

    /// Replaces the parameters, keeping the inverse's place on its loop.
    fn reseed(&mut self, params: HysteresisParams) {
        if params.is_valid() {
            self.params = params;
            self.inverse.model_mut().reseed(params);
        }
    }

    /// One control cycle: the servo set-point for this DOF.
    fn step(&mut self, time_s: f64, chi_in_m: f64, r: (f64, f64), dt_s: f64) -> f64 {
        let (chi_ref_m, rate_m_per_s) = r;
        if !self.started {
            self.inverse = HysteresisInverse::new(self.params, chi_in_m);
            self.last_chi_in_m = chi_in_m;
            self.started = true;
        }
        self.zn = self
            .params
            .unit_loop()
            .advance_z(self.zn, chi_in_m - self.last_chi_in_m);
        self.last_chi_in_m = chi_in_m;
        let excited = rate_m_per_s.abs() > MIN_EXCITATION_M_PER_S;
        self.placed |= excited;
        self.distal.record(
            time_s,
            chi_ref_m,
            Regressor {
                chi_in_m,
                zn: self.zn,
                excited,
            },
        );
        let before = self.inverse.model().chi_in_m();
        // Until placed, hold: the inverse would start from mid-loop.
        let target = if self.placed {
            self.inverse.step(chi_ref_m + self.distal.track_m())
        } else {
            before
        };
        self.position
            .step(target, (target - before) / dt_s, chi_in_m, dt_s)
    }

    /// A scheme that starts or takes over at rest does not know on which
    /// branch the tendon lies (feedback left the tip 0.65 mm above a still
    /// reference, and the inverse, started mid-loop, pulled): it holds the
    /// tendon until the first ADS sample, and if that shows the tip off the
    /// reference, puts the loop's state where the tip is.
    fn place(&mut self, chi_out_m: f64) {
        let model = self.inverse.model_mut();
        model.place_at_output(chi_out_m);
        let half_gap_m = self.params.half_gap_m();
        if half_gap_m > 1e-12 {
            self.zn = model.z() / half_gap_m;
        }
    }

    /// Learns from one ADS sample of this DOF's bending angle.
    fn observe(&mut self, sample_time_s: f64, theta_rad: f64) {
        // Both the distal integral and the parameters learn only while the
        // reference moves. At rest the tendon sits in the backlash gap, whose
        // distal error no small correction removes: integrating it wound the
        // integral up, and the first motion after a hold overshot (P1 of the
        // experiment grew from 0.056 to 0.19 mm^2 as the hold before it grew
        // from 1 to 8 s).
        let Some(obs) = self.distal.observe(sample_time_s, theta_rad, |r| r.excited) else {
            return;
        };
        if !self.placed && !obs.regressor.excited {
            // A tip at the reference leaves the model's own place standing.
            if obs.slide_toward_reference().is_some() {
                self.place(obs.chi_out_m);
            }
            self.placed = true;
        }
        if !obs.regressor.excited {
            return;
        }
        // Millimetres keep the regressors of order one.
        let (y, u, zn) = (
            obs.chi_out_m * 1e3,
            obs.regressor.chi_in_m * 1e3,
            obs.regressor.zn,
        );
        let p = self.params;
        let (c, h, d) = (p.c, p.half_gap_m() * 1e3, p.offset_m * 1e3);
        let g = &self.gains;
        let error = y - (c * u + h * zn + d);
        let norm = 1.0 + g.gamma_c * u * u + g.gamma_h * zn * zn + g.gamma_d;
        let c = (c + g.gamma_c * u * error / norm).clamp(0.2, 2.0);
        let full_dead_zone_mm = p.max_half_gap_m(c) * 1e3;
        let h = (h + g.gamma_h * zn * error / norm).clamp(1e-4, full_dead_zone_mm.min(3.0));
        let d = (d + g.gamma_d * error / norm).clamp(-5.0, 5.0);
        self.reseed(HysteresisParams {
            c,
            beta: -p.alpha_per_m * h * 1e-3,
            offset_m: d * 1e-3,
            ..p
        });
    }
}

pub struct Adaptive {
    dofs: [AdaptiveDof; 2],
    last: Option<Command>,
}

impl Adaptive {
    pub fn new(cal: &Calibration, gains: AdaptiveGains, dt_s: f64) -> Self {
        Self {
            dofs: [0, 1]
                .map(|d| AdaptiveDof::new(&cal.dofs[d], cal.dofs[d].adaptive_start, gains, dt_s)),
            last: None,
        }
    }
}

impl Controller for Adaptive {
    fn scheme(&self) -> Scheme {
        Scheme::Adaptive
    }

    fn step(&mut self, m: &Measurements, r: &Reference, dt_s: f64) -> Command {
        if !inputs_finite(m, r) {
            return *self.last.get_or_insert(Command::default());
        }
        let mut cmd = Command::default();
        for (d, dof) in self.dofs.iter_mut().enumerate() {
            if let Some(s) = &m.shape {
                dof.observe(s.sample_time_s, s.theta_rad[d]);
                dof.position.model_updated();
            }
            cmd.axes[d] = AxisSetpoint {
                position_m: dof.step(
                    m.time_s,
                    m.proximal[d].chi_in_m,
                    (r.chi_ref_m[d], r.chi_ref_rate_m_per_s[d]),
                    dt_s,
                ),
                tension_ff_n: dof.position.inherited_tension_n(dt_s),
            };
        }
        self.last = Some(cmd);
        cmd
    }

    fn take_over(&mut self, last: &Command) {
        for (dof, a) in self.dofs.iter_mut().zip(&last.axes) {
            dof.position.take_over(a);
        }
        self.last = Some(*last);
    }
}
