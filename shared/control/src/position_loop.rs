//! The motor position loop every scheme closes around the board's servo: a
//! PI correction on the filtered proximal position (the process-output
//! filter `Fp`), a set-point pass-through and a lead term that compensates
//! the servo's lag.

use crate::filter::SecondOrderFilter;
use crate::gains::LoopGains;
use crate::AxisSetpoint;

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
    /// Set-point to continue from at the next step (bumpless take-over).
    take_over_m: Option<f64>,
    /// What the replaced loop's command differed by, fading out.
    transfer: Fade,
    /// The replaced scheme's tension feed-forward, fading out.
    inherited_tension: Fade,
}

impl PositionLoop {
    pub fn new(gains: LoopGains, dt_s: f64) -> Self {
        Self {
            gains,
            fp: SecondOrderFilter::new(gains.output_filter_s, dt_s),
            integral_m: 0.0,
            started: false,
            take_over_m: None,
            transfer: Fade::default(),
            inherited_tension: Fade::default(),
        }
    }

    /// Makes the next set-point equal `last_setpoint_m` (the command of the
    /// loop this one replaces); the difference to this loop's own set-point
    /// then fades out over [`FADE_TAU_S`], so the servo sees no jump and the
    /// new scheme is in full control within a few tenths of a second.
    pub fn take_over(&mut self, last: &AxisSetpoint) {
        if last.position_m.is_finite() {
            self.take_over_m = Some(last.position_m);
        }
        self.inherited_tension.take_over(last.tension_ff_n);
    }

    /// The replaced scheme's tension feed-forward, fading out: what a scheme
    /// that feeds no tension of its own sends after a take-over.
    pub fn inherited_tension_n(&mut self, dt_s: f64) -> f64 {
        self.inherited_tension.step(dt_s)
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
        // The first target rate after a switch is an artefact of the switch.
        let rate = if self.take_over_m.is_some() {
            0.0
        } else {
            target_rate_m_per_s.clamp(-MAX_RATE_M_PER_S, MAX_RATE_M_PER_S)
        };
        let own = target_m + self.gains.lead_s * rate + self.gains.kp * error + self.integral_m;
        if let Some(last) = self.take_over_m.take() {
            self.transfer.take_over(last - own);
            return last;
        }
        own + self.transfer.step(dt_s)
    }
}

/// What a take-over inherits from the replaced scheme's command, fading
/// out: the position difference, and the tension feed-forward (for schemes
/// that feed none themselves).
#[derive(Debug, Clone, Copy, Default)]
struct Fade {
    value: f64,
}

/// Time constant of the fade: a few servo periods.
const FADE_TAU_S: f64 = 0.1;

impl Fade {
    fn take_over(&mut self, inherited: f64) {
        self.value = if inherited.is_finite() {
            inherited
        } else {
            0.0
        };
    }

    fn step(&mut self, dt_s: f64) -> f64 {
        self.value *= (-dt_s / FADE_TAU_S).exp();
        self.value
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains() -> LoopGains {
        LoopGains {
            kp: 0.5,
            ki_per_s: 5.0,
            lead_s: 0.05,
            output_filter_s: 0.005,
        }
    }

    #[test]
    fn take_over_continues_from_the_last_set_point() {
        let mut l = PositionLoop::new(gains(), 1e-3);
        for _ in 0..100 {
            l.step(4e-3, 0.0, 3.9e-3, 1e-3);
        }
        l.take_over(&AxisSetpoint {
            position_m: 4.7e-3,
            tension_ff_n: 0.0,
        });
        let first = l.step(4e-3, 0.05, 3.9e-3, 1e-3);
        assert!((first - 4.7e-3).abs() < 1e-12, "{first}");
        let second = l.step(4e-3, 0.0, 3.9e-3, 1e-3);
        assert!((second - first).abs() < 2e-5, "no jump after: {second}");
        let mut own = PositionLoop::new(gains(), 1e-3);
        for _ in 0..100 {
            own.step(4e-3, 0.0, 3.9e-3, 1e-3);
        }
        own.step(4e-3, 0.05, 3.9e-3, 1e-3);
        own.step(4e-3, 0.0, 3.9e-3, 1e-3);
        let (mut a, mut b) = (0.0, 0.0);
        for _ in 0..1000 {
            a = l.step(4e-3, 0.0, 3.9e-3, 1e-3);
            b = own.step(4e-3, 0.0, 3.9e-3, 1e-3);
        }
        assert!(
            (a - b).abs() < 1e-7,
            "the inherited difference fades out: {a} vs {b}"
        );
    }

    #[test]
    fn inherited_tension_fades_out() {
        let mut f = Fade::default();
        f.take_over(3.0);
        let first = f.step(1e-3);
        assert!((first - 3.0).abs() < 0.05);
        let later = (0..1000).map(|_| f.step(1e-3)).last().unwrap();
        assert!(later.abs() < 1e-3);
    }
}
