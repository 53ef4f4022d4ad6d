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
//! another configuration and needs several reversals to re-converge after a
//! change: seconds.

use crate::calibration::{Calibration, DofCalibration};
use crate::feedforward::MAX_RATE_M_PER_S;
use crate::gains::AdaptiveGains;
use crate::lookup::LookupTable;
use crate::position_loop::PositionLoop;
use crate::{
    proximal_finite, AxisSetpoint, Command, Controller, Measurements, Reference, Scheme, Shape,
};
use models::{HysteresisInverse, HysteresisParams};

/// Cycles of regressor history kept to match delayed ADS samples.
const HISTORY: usize = 512;
/// Bound on the distal integral correction.
const TRACK_LIMIT_M: f64 = 2e-3;
/// Longest gap between ADS samples that still counts as continuous.
const MAX_ADS_GAP_S: f64 = 0.1;

#[derive(Debug, Clone, Copy, Default)]
struct Regressor {
    time_s: f64,
    chi_in_m: f64,
    zn: f64,
    chi_ref_m: f64,
}

/// The adaptive law and inverse for one DOF; the mixed scheme reuses it.
#[derive(Debug, Clone)]
pub struct AdaptiveDof {
    gains: AdaptiveGains,
    lookup: LookupTable,
    params: HysteresisParams,
    inverse: HysteresisInverse,
    position: PositionLoop,
    zn: f64,
    last_chi_in_m: f64,
    history: Box<[Regressor; HISTORY]>,
    head: usize,
    recorded: usize,
    track_m: f64,
    last_shape_s: Option<f64>,
    previous_target_m: f64,
    started: bool,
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
            lookup: cal.lookup.clone(),
            params: start,
            inverse: HysteresisInverse::new(start, 0.0),
            position: PositionLoop::new(gains.position, dt_s),
            zn: 0.0,
            last_chi_in_m: 0.0,
            history: Box::new([Regressor::default(); HISTORY]),
            head: 0,
            recorded: 0,
            track_m: 0.0,
            last_shape_s: None,
            previous_target_m: 0.0,
            started: false,
        }
    }

    pub fn params(&self) -> HysteresisParams {
        self.params
    }

    /// Replaces the parameters (a re-seed), keeping the inverse's place on
    /// its loop so the command does not jump more than the model does.
    pub fn reseed(&mut self, params: HysteresisParams) {
        if params.is_valid() {
            self.params = params;
            self.inverse.model_mut().reseed(params);
        }
    }

    fn unit_loop(&self) -> HysteresisParams {
        HysteresisParams {
            c: 1.0,
            alpha_per_m: self.params.alpha_per_m,
            beta: -self.params.alpha_per_m,
            offset_m: 0.0,
        }
    }

    /// One control cycle: the servo set-point for this DOF, through the
    /// inverse of (2)-(3) with the current parameters.
    pub fn step(&mut self, time_s: f64, chi_in_m: f64, chi_ref_m: f64, dt_s: f64) -> f64 {
        self.step_with(time_s, chi_in_m, chi_ref_m, dt_s, None::<fn(f64) -> f64>)
    }

    /// One control cycle with the input target given by `static_inverse`
    /// (distal displacement -> input) when present; the dynamic model still
    /// follows, so the adaptive law keeps learning.
    pub fn step_with(
        &mut self,
        time_s: f64,
        chi_in_m: f64,
        chi_ref_m: f64,
        dt_s: f64,
        static_inverse: Option<impl Fn(f64) -> f64>,
    ) -> f64 {
        if !self.started {
            self.inverse = HysteresisInverse::new(self.params, chi_in_m);
            self.last_chi_in_m = chi_in_m;
            self.previous_target_m = chi_in_m;
            self.started = true;
        }
        self.zn = self.unit_loop().advance_z(self.zn, chi_in_m - self.last_chi_in_m);
        self.last_chi_in_m = chi_in_m;
        self.history[self.head] = Regressor {
            time_s,
            chi_in_m,
            zn: self.zn,
            chi_ref_m,
        };
        self.head = (self.head + 1) % HISTORY;
        self.recorded = (self.recorded + 1).min(HISTORY);
        let desired = chi_ref_m + self.track_m;
        let dynamic = self.inverse.step(desired);
        let target = static_inverse.map_or(dynamic, |f| f(desired));
        let rate = ((target - self.previous_target_m) / dt_s).clamp(-MAX_RATE_M_PER_S, MAX_RATE_M_PER_S);
        self.previous_target_m = target;
        self.position.step(target, rate, chi_in_m, dt_s)
    }

    /// The regressor recorded closest before `time_s`.
    fn regressor_at(&self, time_s: f64) -> Option<Regressor> {
        (1..=self.recorded)
            .map(|back| self.history[(self.head + HISTORY - back) % HISTORY])
            .find(|r| r.time_s <= time_s + 1e-9)
    }

    /// Learns from one ADS sample of this DOF's bending angle.
    pub fn observe(&mut self, sample_time_s: f64, theta_rad: f64, adapt: bool) {
        let Some(reg) = self.regressor_at(sample_time_s) else {
            return;
        };
        if !theta_rad.is_finite() {
            return;
        }
        let dt_ads = self
            .last_shape_s
            .map_or(0.0, |t| (sample_time_s - t).clamp(0.0, MAX_ADS_GAP_S));
        self.last_shape_s = Some(sample_time_s);
        // Work in millimetres so the regressors are of order one.
        let y = self.lookup.chi_out_m(theta_rad) * 1e3;
        let u = reg.chi_in_m * 1e3;
        let (mut c, mut h, mut d) = (
            self.params.c,
            self.params.half_gap_m() * 1e3,
            self.params.offset_m * 1e3,
        );
        let g = &self.gains;
        self.track_m = (self.track_m + g.k_track_per_s * (reg.chi_ref_m - y * 1e-3) * dt_ads)
            .clamp(-TRACK_LIMIT_M, TRACK_LIMIT_M);
        if !adapt {
            return;
        }
        let error = y - (c * u + h * reg.zn + d);
        let norm = 1.0 + g.gamma_c * u * u + g.gamma_h * reg.zn * reg.zn + g.gamma_d;
        c = (c + g.gamma_c * u * error / norm).clamp(0.2, 2.0);
        let alpha_per_mm = self.params.alpha_per_m * 1e-3;
        h = (h + g.gamma_h * reg.zn * error / norm).clamp(1e-4, (0.5 * c / alpha_per_mm).min(3.0));
        d = (d + g.gamma_d * error / norm).clamp(-5.0, 5.0);
        let alpha = self.params.alpha_per_m;
        self.reseed(HysteresisParams {
            c,
            alpha_per_m: alpha,
            beta: -alpha * h * 1e-3,
            offset_m: d * 1e-3,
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

/// Runs one cycle of both DOFs' adaptive cores.
pub(crate) fn step_dofs(
    dofs: &mut [AdaptiveDof; 2],
    m: &Measurements,
    r: &Reference,
    dt_s: f64,
    shape: Option<&Shape>,
    adapt: bool,
) -> Command {
    let mut cmd = Command::default();
    for (d, dof) in dofs.iter_mut().enumerate() {
        if let Some(s) = shape {
            dof.observe(s.sample_time_s, s.theta_rad[d], adapt);
        }
        cmd.axes[d] = AxisSetpoint {
            position_m: dof.step(m.time_s, m.proximal[d].chi_in_m, r.chi_ref_m[d], dt_s),
            tension_ff_n: 0.0,
        };
    }
    cmd
}

impl Controller for Adaptive {
    fn scheme(&self) -> Scheme {
        Scheme::Adaptive
    }

    fn step(&mut self, m: &Measurements, r: &Reference, dt_s: f64) -> Command {
        if !proximal_finite(m) {
            return *self.last.get_or_insert(Command::default());
        }
        let cmd = step_dofs(&mut self.dofs, m, r, dt_s, m.shape.as_ref(), true);
        self.last = Some(cmd);
        cmd
    }
}
