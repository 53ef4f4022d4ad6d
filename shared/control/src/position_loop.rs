//! The motor position loop every scheme closes around the board's servo: a
//! PI correction on the filtered proximal position (the process-output
//! filter `Fp`), a set-point pass-through and a lead term that compensates
//! the servo's lag.

use crate::filter::SecondOrderFilter;
use crate::gains::LoopGains;

/// Bound on the integral correction: more than this is a fault, not lag.
const INTEGRAL_LIMIT_M: f64 = 3e-3;
/// Bound on the target rate fed to the lead term: a target that jumps (a
/// re-seeded model, a branch switch) must not kick the servo.
const MAX_RATE_M_PER_S: f64 = 0.1;

#[derive(Debug, Clone, Copy)]
pub struct PositionLoop {
    gains: LoopGains,
    fp: SecondOrderFilter,
    integral_m: f64,
    started: bool,
}

impl PositionLoop {
    pub fn new(gains: LoopGains, dt_s: f64) -> Self {
        Self {
            gains,
            fp: SecondOrderFilter::new(gains.output_filter_s, dt_s),
            integral_m: 0.0,
            started: false,
        }
    }

    /// Servo set-point that drives the proximal position toward `target_m`.
    pub fn step(
        &mut self,
        target_m: f64,
        target_rate_m_per_s: f64,
        chi_in_m: f64,
        dt_s: f64,
    ) -> f64 {
        if !self.started {
            self.fp.reset(chi_in_m);
            self.started = true;
        }
        let filtered = self.fp.step(chi_in_m);
        let error = target_m - filtered;
        self.integral_m = (self.integral_m + self.gains.ki_per_s * error * dt_s)
            .clamp(-INTEGRAL_LIMIT_M, INTEGRAL_LIMIT_M);
        let rate = target_rate_m_per_s.clamp(-MAX_RATE_M_PER_S, MAX_RATE_M_PER_S);
        target_m + self.gains.lead_s * rate + self.gains.kp * error + self.integral_m
    }
}
