//! Backlash-like hysteresis of a TSS (the paper's eqs. (2)-(3), after Do et
//! al.'s modified Dahl model):
//!
//! ```text
//! dz/dt   = beta * dchi_in/dt - alpha * |dchi_in/dt| * z        (2)
//! chi_out = c * chi_in + z + chi_offset                         (3)
//! ```
//!
//! The model is rate independent, so it is advanced per input increment with
//! the exact solution of (2) over a monotone increment, which is stable for
//! any step size. With `beta < 0` the output lags the input (backlash); the
//! half-gap between the branches is `-beta / alpha`.
//!
//! One generalisation, because (2) reaches its branch exponentially while a
//! capstan dead zone ends in a sharp corner (fitted to the truth plant, (2)
//! leaves 0.12 mm RMS unconstrained, 0.28 mm with a physical slope; the
//! straight transition 0.03 mm): with `w = |z_branch - z| / half_gap`,
//! `dw/d|chi_in| = -alpha * w^p`. The transition exponent `p = 1` is (2)
//! itself; `p = 0` is the classical backlash (play) operator, whose `z`
//! crosses the gap at a constant rate and stops at the branch. Every `p` in
//! `[0, 1]` has a closed-form solution over a monotone increment.

use serde::{Deserialize, Serialize};

/// Parameters of (2)-(3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HysteresisParams {
    /// Mean slope `dchi_out/dchi_in` of the branches.
    pub c: f64,
    /// Rate at which `z` reaches its branch, per metre of input travel.
    pub alpha_per_m: f64,
    /// Coupling of input rate into `z`; `beta <= 0` for backlash, and at
    /// least `-c / 2^p` so the tendon never moves backwards after a reversal.
    pub beta: f64,
    pub offset_m: f64,
    /// Shape of the transition to the branch: 1 is the exponential of (2),
    /// 0 a straight line ending in a sharp corner (files without it mean 1).
    #[serde(default = "exponential_transition")]
    pub transition_exponent: f64,
}

fn exponential_transition() -> f64 {
    1.0
}

/// Exponents this close to 1 use the exponential itself: the closed form
/// below loses precision as `1 - p` vanishes.
const EXPONENTIAL_FROM: f64 = 1.0 - 1e-6;

impl HysteresisParams {
    /// Builds parameters from the branch geometry: mean slope, half-gap, the
    /// fraction of the slope lost right after a reversal (1 is a full dead
    /// zone) and the transition exponent.
    pub fn from_shape(
        c: f64,
        half_gap_m: f64,
        dead_fraction: f64,
        transition_exponent: f64,
        offset_m: f64,
    ) -> Self {
        let p = transition_exponent.clamp(0.0, 1.0);
        let alpha_per_m = if half_gap_m > 1e-12 {
            c * dead_fraction.clamp(0.0, 1.0) / (half_gap_m * 2f64.powf(p))
        } else {
            1e6
        };
        Self {
            c,
            alpha_per_m,
            beta: -alpha_per_m * half_gap_m.max(0.0),
            offset_m,
            transition_exponent: p,
        }
    }

    /// The normalised loop of the same shape: unit slope and unit half-gap,
    /// no offset. Its `z` is the regressor that makes the output linear in
    /// `(c, half_gap, offset)`.
    pub fn unit_loop(&self) -> Self {
        Self {
            c: 1.0,
            alpha_per_m: self.alpha_per_m,
            beta: -self.alpha_per_m,
            offset_m: 0.0,
            transition_exponent: self.transition_exponent,
        }
    }

    /// Half the vertical gap between the pull and release branches.
    pub fn half_gap_m(&self) -> f64 {
        -self.beta / self.alpha_per_m
    }

    /// The widest half-gap this shape allows at slope `c`: a full dead zone.
    pub fn max_half_gap_m(&self, c: f64) -> f64 {
        c / (self.alpha_per_m * 2f64.powf(self.transition_exponent))
    }

    /// Fraction of the mean slope lost right after a reversal.
    pub fn dead_fraction(&self) -> f64 {
        self.half_gap_m() / self.max_half_gap_m(self.c)
    }

    /// The physically meaningful set: positive slope and rate, a tendon that
    /// never moves backwards after a reversal, finite values.
    pub fn is_valid(&self) -> bool {
        [
            self.c,
            self.alpha_per_m,
            self.beta,
            self.offset_m,
            self.transition_exponent,
        ]
        .iter()
        .all(|v| v.is_finite())
            && self.c > 0.0
            && self.alpha_per_m > 0.0
            && self.beta <= 0.0
            && (0.0..=1.0).contains(&self.transition_exponent)
            && self.half_gap_m() <= self.max_half_gap_m(self.c) * (1.0 + 1e-9)
    }

    /// Steady branch value of `z` for an input moving in direction `sign`.
    fn z_branch(&self, sign: f64) -> f64 {
        self.beta / self.alpha_per_m * sign
    }

    /// `z` after an input increment `d_m` from `z` (exact solution of the
    /// transition law over a monotone increment).
    pub fn advance_z(&self, z: f64, d_m: f64) -> f64 {
        if d_m == 0.0 {
            return z;
        }
        let z_ss = self.z_branch(d_m.signum());
        let travel = self.alpha_per_m * d_m.abs();
        let half_gap_m = self.half_gap_m();
        if self.transition_exponent >= EXPONENTIAL_FROM || half_gap_m <= 0.0 {
            return z_ss + (z - z_ss) * (-travel).exp();
        }
        // d(w^q)/d|chi_in| = -q*alpha with q = 1 - p: w^q falls linearly.
        let q = 1.0 - self.transition_exponent;
        let w0 = (z - z_ss).abs() / half_gap_m;
        let w = (w0.powf(q) - q * travel).max(0.0).powf(q.recip());
        z_ss + (z - z_ss).signum() * w * half_gap_m
    }

    pub fn output_m(&self, chi_in_m: f64, z: f64) -> f64 {
        self.c * chi_in_m + z + self.offset_m
    }
}

/// The forward model (2)-(3) with its state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hysteresis {
    pub params: HysteresisParams,
    chi_in_m: f64,
    z: f64,
}

impl Hysteresis {
    /// Starts at `chi_in_m` with `z` at rest (centre of the loop).
    pub fn new(params: HysteresisParams, chi_in_m: f64) -> Self {
        Self {
            params,
            chi_in_m,
            z: 0.0,
        }
    }

    /// Starts at `chi_in_m` having come `travel_m` (signed) since the input
    /// last turned, from the opposite branch: the state a known input path
    /// leaves. No travel is the centre, as [`Hysteresis::new`].
    pub fn after_travel(params: HysteresisParams, chi_in_m: f64, travel_m: f64) -> Self {
        let z = if travel_m == 0.0 || !travel_m.is_finite() {
            0.0
        } else {
            params.advance_z(params.z_branch(-travel_m.signum()), travel_m)
        };
        Self {
            params,
            chi_in_m,
            z,
        }
    }

    pub fn z(&self) -> f64 {
        self.z
    }

    pub fn chi_in_m(&self) -> f64 {
        self.chi_in_m
    }

    pub fn output_m(&self) -> f64 {
        self.params.output_m(self.chi_in_m, self.z)
    }

    /// Moves the input to `chi_in_m` and returns the new output.
    pub fn step(&mut self, chi_in_m: f64) -> f64 {
        self.z = self.params.advance_z(self.z, chi_in_m - self.chi_in_m);
        self.chi_in_m = chi_in_m;
        self.output_m()
    }

    /// Swaps the parameters, keeping the output continuous: `z` keeps its
    /// normalised position on the loop and the offset absorbs the rest.
    pub fn reseed(&mut self, params: HysteresisParams) {
        let old_gap = self.params.half_gap_m();
        let frac = if old_gap > 1e-12 {
            self.z / old_gap
        } else {
            0.0
        };
        self.params = params;
        self.z = frac.clamp(-1.0, 1.0) * params.half_gap_m();
    }
}

/// The inverse holds the input while the model's output is this close to
/// the reference: far above rounding, far below anything a sensor sees.
const AT_REFERENCE_M: f64 = 1e-12;

/// Causal inverse of (2)-(3): the input that makes the model output equal the
/// reference, solved exactly per step (the output is monotone in the
/// increment because `c + 2*beta >= 0`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HysteresisInverse {
    model: Hysteresis,
}

impl HysteresisInverse {
    /// Inverts `model` from its present state.
    pub fn new(model: Hysteresis) -> Self {
        Self { model }
    }

    pub fn model(&self) -> &Hysteresis {
        &self.model
    }

    /// Input displacement that drives the modelled output to `chi_ref_m`.
    pub fn step(&mut self, chi_ref_m: f64) -> f64 {
        let p = self.model.params;
        let (chi0, z0) = (self.model.chi_in_m, self.model.z);
        let residual = |d: f64| p.output_m(chi0 + d, p.advance_z(z0, d)) - chi_ref_m;
        let r0 = residual(0.0);
        // Inside a full dead zone the output is flat over the whole gap: a
        // rounding error's sign would send the input across it and back on
        // alternate cycles (2.3 mm of chatter on a resting reference).
        if r0.abs() <= AT_REFERENCE_M || !r0.is_finite() {
            return chi0;
        }
        let dir = -r0.signum();
        // Bracket: the mean slope c bounds how far the input must travel
        // beyond the loop's full gap.
        let mut span = (r0.abs() + 2.0 * p.half_gap_m().abs()) / p.c + 1e-9;
        while residual(dir * span).signum() == r0.signum() && span < 1.0 {
            span *= 2.0;
        }
        let (mut lo, mut hi) = (0.0_f64, span);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if residual(dir * mid).signum() == r0.signum() {
                lo = mid;
            } else {
                hi = mid;
            }
            if hi - lo < 1e-12 {
                break;
            }
        }
        let d = dir * hi;
        self.model.step(chi0 + d);
        chi0 + d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> HysteresisParams {
        HysteresisParams::from_shape(0.8, 0.6e-3, 0.9, 1.0, 0.1e-3)
    }

    /// A full dead zone with a straight transition: the backlash operator.
    fn sharp() -> HysteresisParams {
        HysteresisParams::from_shape(0.8, 0.6e-3, 1.0, 0.0, 0.1e-3)
    }

    fn shapes() -> [HysteresisParams; 3] {
        [
            params(),
            sharp(),
            HysteresisParams::from_shape(0.8, 0.6e-3, 0.9, 0.4, 0.1e-3),
        ]
    }

    #[test]
    fn steady_branches_are_separated_by_the_gap() {
        for p in shapes() {
            let mut h = Hysteresis::new(p, 0.0);
            for i in 0..=1000 {
                h.step(i as f64 * 2e-5);
            }
            let up = h.output_m() - p.c * h.chi_in_m() - p.offset_m;
            for i in (0..=1000).rev() {
                h.step(i as f64 * 2e-5);
            }
            let down = h.output_m() - p.c * h.chi_in_m() - p.offset_m;
            assert!(
                (up + p.half_gap_m()).abs() < 1e-6,
                "{p:?}: pull branch below: {up}"
            );
            assert!(
                (down - p.half_gap_m()).abs() < 1e-6,
                "{p:?}: release branch above: {down}"
            );
        }
    }

    #[test]
    fn slope_after_reversal_is_c_plus_two_beta() {
        let p = params();
        let mut h = Hysteresis::new(p, 0.0);
        for i in 0..=2000 {
            h.step(i as f64 * 1e-5);
        }
        let y0 = h.output_m();
        let x0 = h.chi_in_m();
        let y1 = h.step(x0 - 1e-8);
        let slope = (y1 - y0) / -1e-8;
        assert!((slope - (p.c + 2.0 * p.beta)).abs() < 1e-3, "{slope}");
    }

    #[test]
    fn straight_transition_is_a_dead_zone_with_a_sharp_corner() {
        let p = sharp();
        let mut h = Hysteresis::new(p, 0.0);
        h.step(5e-3);
        let y0 = h.output_m();
        // The input must travel 2*half_gap/c back before the output moves.
        let dead_m = 2.0 * p.half_gap_m() / p.c;
        assert!((h.step(5e-3 - 0.999 * dead_m) - y0).abs() < 1e-12);
        let moved = h.step(5e-3 - dead_m - 1e-4) - y0;
        assert!((moved + p.c * 1e-4).abs() < 1e-9, "{moved}");
    }

    #[test]
    fn exponent_near_one_is_the_exponential() {
        let exp = params();
        let mut near = exp;
        near.transition_exponent = 1.0 - 1e-5;
        let (mut a, mut b) = (Hysteresis::new(exp, 0.0), Hysteresis::new(near, 0.0));
        for k in 0..2000 {
            let u = 2e-3 * (k as f64 * 0.01).sin();
            assert!((a.step(u) - b.step(u)).abs() < 1e-8, "at sample {k}");
        }
    }

    #[test]
    fn advance_is_step_size_independent() {
        for p in shapes() {
            let mut coarse = Hysteresis::new(p, 0.0);
            let mut fine = Hysteresis::new(p, 0.0);
            coarse.step(3e-3);
            for i in 1..=3000 {
                fine.step(i as f64 * 1e-6);
            }
            let gap = (coarse.output_m() - fine.output_m()).abs();
            assert!(gap < 1e-12, "{p:?}: {gap}");
        }
    }

    #[test]
    fn inverse_cancels_the_model() {
        for p in shapes() {
            let mut inv = HysteresisInverse::new(Hysteresis::new(p, 0.0));
            let mut plant = Hysteresis::new(p, 0.0);
            let mut worst = 0.0_f64;
            for k in 0..20_000 {
                let t = k as f64 * 1e-3;
                let r = 3e-3 + 2e-3 * (0.7 * t).sin() + 0.5e-3 * (2.3 * t).sin();
                let u = inv.step(r);
                let y = plant.step(u);
                worst = worst.max((y - r).abs());
            }
            assert!(worst < 1e-9, "{p:?}: inverse leaves {worst} m");
        }
    }

    #[test]
    fn inverse_holds_still_inside_a_full_dead_zone() {
        let p = sharp();
        let mut inv = HysteresisInverse::new(Hysteresis::new(p, 0.0));
        for k in 0..=400 {
            inv.step(k as f64 * 1e-5);
        }
        // Resting on a reference reached, the input stays where it is
        // whatever the rounding of the output.
        let r = inv.model().output_m();
        let held = inv.step(r);
        for k in 0..1000 {
            let u = inv.step(r + (k % 3) as f64 * 1e-19);
            assert_eq!(u, held, "cycle {k}");
        }
    }

    #[test]
    fn after_travel_is_the_state_the_path_leaves() {
        for p in shapes() {
            // Far up (onto the pull branch), then 0.3 mm down.
            let mut driven = Hysteresis::new(p, 0.0);
            driven.step(1.0);
            driven.step(1.0 - 0.3e-3);
            let started = Hysteresis::after_travel(p, 1.0 - 0.3e-3, -0.3e-3);
            assert!((started.z() - driven.z()).abs() < 1e-12, "{p:?}");
            assert!((started.output_m() - driven.output_m()).abs() < 1e-12);
        }
        assert_eq!(Hysteresis::after_travel(params(), 1e-3, 0.0).z(), 0.0);
    }

    #[test]
    fn reseed_keeps_the_loop_position() {
        let mut h = Hysteresis::new(params(), 0.0);
        h.step(5e-3);
        let frac = h.z() / h.params.half_gap_m();
        let mut p2 = params();
        p2.alpha_per_m *= 0.5;
        h.reseed(p2);
        assert!((h.z() / h.params.half_gap_m() - frac).abs() < 1e-12);
    }

    #[test]
    fn validity() {
        for p in shapes() {
            assert!(p.is_valid(), "{p:?}");
        }
        let mut p = params();
        p.beta = -0.6 * p.c;
        assert!(!p.is_valid(), "tendon would move backwards after reversal");
        p = sharp();
        p.beta *= 1.01;
        assert!(!p.is_valid(), "a straight transition allows no wider gap");
        p = params();
        p.transition_exponent = 1.5;
        assert!(!p.is_valid());
        p = params();
        p.c = f64::NAN;
        assert!(!p.is_valid());
    }
}
