//! Adaptive control (Do et al. type, the example law of MODELS section 2,
//! scheme 3): the TSS seen as `chi_out = c*chi_in + d`, its hysteresis a
//! bounded disturbance. A sliding variable `s = e + lambda*int(e)` on the
//! delayed ADS error drives the proximal velocity `u = phi*v`,
//! `v = chi_ref_dot - lambda*e - k*s - D*tanh(s/eps)`, through the
//! estimated inverse gain `phi = 1/c`; `phi` and the robust term's bound `D`
//! adapt online (`phi' = -gamma_phi*s*v`, `D' = gamma_d*s*tanh(s/eps)`).
//! `phi` starts from the slope identified at 180 deg, `D` from zero, so the
//! law must learn the backlash from the error at the start and again after
//! each change. What keeps it sound on a 12 Hz, delayed ADS over hours:
//! leakage, adaptation only in motion and beyond the noise, and a slow,
//! stopping approach at rest (below).

use crate::calibration::{Calibration, DofCalibration};
use crate::distal::{DistalTracker, ADS_NOISE_M};
use crate::gains::AdaptiveGains;
use crate::position_loop::PositionLoop;
use crate::{AxisSetpoint, Command, Controller, Handover, Measurements, Reference, Scheme};

/// Bounds of the adapted inverse gain.
const PHI_RANGE: (f64, f64) = (0.3, 3.0);
/// Bound of the adapted disturbance bound: a backstop, since the lag hold
/// below already scales the loop down as `D/eps` grows.
const MAX_D_MM_PER_S: f64 = 5.0;
/// Leakage of both estimates toward where they started (`sigma`
/// modification). The law reads the backlash as a low slope and a growing
/// disturbance, so without a leak `phi` and `D` only climb until the loop
/// goes unstable (`long_run.rs`).
const LEAK_PER_S: f64 = 0.1;
/// The ADS's noise band. Both adaptation laws grow on noise alone
/// (`s*tanh(s/eps)` and, at rest, `-s*v` are never negative), so over a
/// long hold `D` and `phi` would climb to their bounds and the tip chatter:
/// they adapt only while the reference moves, on a sliding variable beyond
/// this band; at rest the tendon stops once the tip is inside it.
const NOISE_BAND_MM: f64 = ADS_NOISE_M * 1e3;
/// Reference speed below which a sample says nothing of the slope or the
/// backlash.
const MIN_EXCITATION_M_PER_S: f64 = 0.5e-3;
/// A reference this long below [`MIN_EXCITATION_M_PER_S`] is at rest, not
/// passing through a reversal.
const STILL_FOR_S: f64 = 0.25;
/// At rest the law crosses the dead zone no faster than this: faster, the
/// ADS's delay lets the tendon run on past the reference, and the tip hunts
/// back and forth across the gap (`at_rest.rs`).
const REST_SPEED_MM_PER_S: f64 = 1.0;
/// How far the integrated velocity command may run ahead of the measured
/// tendon: a servo held back (by the guard's slew or stroke limit, or a
/// stalled motor) must not wind the target up behind its back.
const MAX_LEAD_M: f64 = 3e-3;

/// Largest phase lag the error loop may take from the ADS's lag at its
/// crossover (a phase margin of 44 deg): gains tuned behind a short ADS lag
/// must stay stable behind a longer one.
const MAX_LOOP_PHASE_RAD: f64 = 0.8;
/// Weight of each new sample in the lag estimate.
const LAG_SMOOTHING: f64 = 0.1;

/// What the adaptive law needs of one cycle, matched to a delayed sample.
#[derive(Debug, Clone, Copy, Default)]
struct Regressor {
    v_mm_per_s: f64,
    excited: bool,
}

/// The adaptive law for one DOF.
#[derive(Debug, Clone)]
struct AdaptiveDof {
    gains: AdaptiveGains,
    distal: DistalTracker<Regressor>,
    position: PositionLoop,
    /// The estimate of `1/c`, and where it started (the offline fit).
    phi: f64,
    phi_start: f64,
    d_mm_per_s: f64,
    /// The latest distal error `chi_out - chi_ref`, held between samples.
    e_mm: f64,
    /// How long the reference has been still.
    still_s: f64,
    /// The ADS's lag as the loop sees it: delivery delay plus half the
    /// sample interval (the hold), smoothed.
    lag_s: Option<f64>,
    target_m: Option<f64>,
}

impl AdaptiveDof {
    fn new(cal: &DofCalibration, gains: AdaptiveGains) -> Self {
        let phi_start = (1.0 / cal.adaptive_start.c).clamp(PHI_RANGE.0, PHI_RANGE.1);
        Self {
            gains,
            // The tracker's integral is `-lambda * int(e)`.
            distal: DistalTracker::new(cal.lookup.clone(), gains.lambda_per_s),
            position: PositionLoop::new(gains.position, cal.servo.lag_decay_s()),
            phi: phi_start,
            phi_start,
            d_mm_per_s: 0.0,
            e_mm: 0.0,
            still_s: 0.0,
            lag_s: None,
            target_m: None,
        }
    }

    /// `s = e + lambda * int(e)`.
    fn sliding_mm(&self) -> f64 {
        self.e_mm - self.distal.track_m() * 1e3
    }

    fn step(&mut self, time_s: f64, chi_in_m: f64, r: (f64, f64), dt_s: f64) -> f64 {
        let (chi_ref_m, rate_m_per_s) = r;
        let excited = rate_m_per_s.abs() > MIN_EXCITATION_M_PER_S;
        self.still_s = if excited { 0.0 } else { self.still_s + dt_s };
        let v_mm_per_s = self.velocity_mm_per_s(rate_m_per_s * 1e3);
        self.distal.record(
            time_s,
            chi_ref_m,
            Regressor {
                v_mm_per_s,
                excited,
            },
        );
        let u_m_per_s = self.phi * v_mm_per_s * 1e-3;
        let target = self.target_m.unwrap_or(chi_in_m) + u_m_per_s * dt_s;
        let target = target.clamp(chi_in_m - MAX_LEAD_M, chi_in_m + MAX_LEAD_M);
        self.target_m = Some(target);
        self.position.step(target, u_m_per_s, chi_in_m, dt_s)
    }

    /// What keeps the error loop stable behind the ADS's lag `tau`: the
    /// loop's slope at `s = 0`, `k + lambda + D/eps`, times `tau` is its
    /// phase lag at crossover, held to [`MAX_LOOP_PHASE_RAD`].
    fn feedback_scale(&self) -> f64 {
        let g = &self.gains;
        let slope_per_s = g.k_per_s + g.lambda_per_s + self.d_mm_per_s / g.eps_mm;
        match self.lag_s {
            Some(lag_s) if slope_per_s * lag_s > MAX_LOOP_PHASE_RAD => {
                MAX_LOOP_PHASE_RAD / (slope_per_s * lag_s)
            }
            _ => 1.0,
        }
    }

    /// The law's `v`; at rest, slowed, and zero once the tip is in the band.
    fn velocity_mm_per_s(&self, rate_mm_per_s: f64) -> f64 {
        let g = &self.gains;
        let s = self.sliding_mm();
        let feedback =
            -g.lambda_per_s * self.e_mm - g.k_per_s * s - self.d_mm_per_s * (s / g.eps_mm).tanh();
        let v = rate_mm_per_s + self.feedback_scale() * feedback;
        if self.still_s < STILL_FOR_S {
            v
        } else if self.e_mm.abs() <= NOISE_BAND_MM {
            0.0
        } else {
            v.clamp(-REST_SPEED_MM_PER_S, REST_SPEED_MM_PER_S)
        }
    }

    /// Learns from one ADS sample of this DOF's bending angle.
    fn observe(&mut self, now_s: f64, sample_time_s: f64, theta_rad: f64) {
        // The integral too learns only in motion: at rest it would wind up
        // on the error left inside the noise band.
        let Some(obs) = self.distal.observe(sample_time_s, theta_rad, |r| r.excited) else {
            return;
        };
        self.e_mm = (obs.chi_out_m - obs.chi_ref_m) * 1e3;
        if obs.interval_s > 0.0 {
            let lag_s = (now_s - sample_time_s).max(0.0) + 0.5 * obs.interval_s;
            self.lag_s = Some(
                self.lag_s
                    .map_or(lag_s, |l| l + LAG_SMOOTHING * (lag_s - l)),
            );
        }
        let s = self.sliding_mm();
        if !obs.regressor.excited || s.abs() <= NOISE_BAND_MM {
            return;
        }
        let (g, dt) = (&self.gains, obs.interval_s);
        let v = obs.regressor.v_mm_per_s;
        let phi_rate = g.gamma_phi * s * v + LEAK_PER_S * (self.phi - self.phi_start);
        self.phi = (self.phi - phi_rate * dt).clamp(PHI_RANGE.0, PHI_RANGE.1);
        let d_rate = g.gamma_d * s * (s / g.eps_mm).tanh() - LEAK_PER_S * self.d_mm_per_s;
        self.d_mm_per_s = (self.d_mm_per_s + d_rate * dt).clamp(0.0, MAX_D_MM_PER_S);
    }
}

pub struct Adaptive {
    dofs: [AdaptiveDof; 2],
}

impl Adaptive {
    pub fn new(cal: &Calibration, gains: AdaptiveGains) -> Self {
        Self {
            dofs: [0, 1].map(|d| AdaptiveDof::new(&cal.dofs[d], gains)),
        }
    }
}

impl Controller for Adaptive {
    fn scheme(&self) -> Scheme {
        Scheme::Adaptive
    }

    fn step(&mut self, m: &Measurements, r: &Reference, dt_s: f64) -> Command {
        let mut cmd = Command::default();
        for (d, dof) in self.dofs.iter_mut().enumerate() {
            if let Some(s) = &m.shape {
                dof.observe(m.time_s, s.sample_time_s, s.theta_rad[d]);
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
        cmd
    }

    fn take_over(&mut self, from: &Handover) {
        for (dof, a) in self.dofs.iter_mut().zip(&from.command.axes) {
            dof.position.take_over(a);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::test_calibration;
    use crate::gains::LoopGains;
    use crate::{Proximal, Shape};

    const DT_S: f64 = 1e-3;
    /// The ADS of the paper: 12 Hz, its samples 30 ms late.
    const ADS_PERIOD_S: f64 = 1.0 / 12.0;
    const ADS_DELAY_S: f64 = 0.03;
    /// `test_calibration`'s lookup table: 4 mm of tip travel per radian.
    const MM_PER_RAD: f64 = 4.0;

    fn gains() -> AdaptiveGains {
        AdaptiveGains {
            position: LoopGains {
                kp: 0.36,
                ki_per_s: 17.0,
                lead_s: 0.024,
                output_filter_s: 0.002,
            },
            lambda_per_s: 0.8,
            k_per_s: 10.0,
            eps_mm: 0.27,
            gamma_phi: 0.16,
            gamma_d: 0.36,
        }
    }

    /// A tendon of slope `c` with a play of `half_gap_m` behind an ideal
    /// servo, seen through a delayed 12 Hz ADS with uniform noise.
    struct ToyRig {
        c: f64,
        half_gap_m: f64,
        noise_m: f64,
        delay_s: f64,
        chi_in_m: f64,
        play_m: f64,
        pending: Vec<Shape>,
        next_sample_s: f64,
        seed: u64,
    }

    impl ToyRig {
        fn new(c: f64, half_gap_m: f64, noise_m: f64) -> Self {
            Self {
                c,
                half_gap_m,
                noise_m,
                delay_s: ADS_DELAY_S,
                chi_in_m: 0.0,
                play_m: 0.0,
                pending: Vec::new(),
                next_sample_s: 0.0,
                seed: 7,
            }
        }

        fn chi_out_m(&self) -> f64 {
            self.c * self.play_m
        }

        fn noise_m(&mut self) -> f64 {
            self.seed = self.seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            let unit = (self.seed >> 11) as f64 / (1u64 << 53) as f64;
            self.noise_m * (2.0 * unit - 1.0)
        }

        fn measure(&mut self, time_s: f64) -> Measurements {
            if time_s >= self.next_sample_s {
                let theta_rad = (self.chi_out_m() + self.noise_m()) * 1e3 / MM_PER_RAD;
                self.pending.push(Shape {
                    sample_time_s: time_s,
                    theta_rad: [theta_rad; 2],
                    phi_l_rad: 1.0,
                });
                self.next_sample_s += ADS_PERIOD_S;
            }
            let due = self
                .pending
                .iter()
                .position(|s| s.sample_time_s + self.delay_s <= time_s);
            Measurements {
                time_s,
                proximal: [Proximal {
                    chi_in_m: self.chi_in_m,
                    t_in_n: 0.0,
                }; 2],
                shape: due.map(|i| self.pending.remove(i)),
                configuration: None,
            }
        }

        fn actuate(&mut self, cmd: &Command) {
            self.chi_in_m = cmd.axes[0].position_m;
            self.play_m = self.play_m.clamp(
                self.chi_in_m - self.half_gap_m,
                self.chi_in_m + self.half_gap_m,
            );
        }
    }

    /// Runs the scheme on `rig` for `duration_s` after `from_s`; returns the
    /// tip's mean absolute error (mm).
    fn run(
        scheme: &mut Adaptive,
        rig: &mut ToyRig,
        from_s: f64,
        duration_s: f64,
        reference: impl Fn(f64) -> (f64, f64),
    ) -> f64 {
        let steps = (duration_s / DT_S).round() as usize;
        let mut error_mm = 0.0;
        for k in 0..steps {
            let t = from_s + k as f64 * DT_S;
            let (chi_ref_m, rate_m_per_s) = reference(t);
            let m = rig.measure(t);
            let r = Reference {
                chi_ref_m: [chi_ref_m; 2],
                chi_ref_rate_m_per_s: [rate_m_per_s; 2],
            };
            let cmd = scheme.step(&m, &r, DT_S);
            rig.actuate(&cmd);
            error_mm += (rig.chi_out_m() - chi_ref_m).abs() * 1e3;
        }
        error_mm / steps as f64
    }

    fn sine(t: f64) -> (f64, f64) {
        let w = 2.0 * std::f64::consts::PI * 0.2;
        (3e-3 + 2e-3 * (w * t).sin(), 2e-3 * w * (w * t).cos())
    }

    #[test]
    fn noise_at_rest_leaves_the_law_where_it_was() {
        let mut scheme = Adaptive::new(&test_calibration(), gains());
        let mut rig = ToyRig::new(0.9, 0.0, 0.05e-3);
        let rest = |_| (2e-3, 0.0);
        run(&mut scheme, &mut rig, 0.0, 10.0, rest);
        let (phi, d) = (scheme.dofs[0].phi, scheme.dofs[0].d_mm_per_s);
        // Ten minutes of a still reference and ADS noise alone.
        let error_mm = run(&mut scheme, &mut rig, 10.0, 600.0, rest);
        assert_eq!(scheme.dofs[0].phi, phi);
        assert_eq!(scheme.dofs[0].d_mm_per_s, d);
        assert!(error_mm < 0.05, "the tip held within {error_mm} mm");
    }

    #[test]
    fn learns_the_backlash_and_tracks_better_for_it() {
        let mut scheme = Adaptive::new(&test_calibration(), gains());
        let mut rig = ToyRig::new(0.9, 0.6e-3, 0.02e-3);
        let first_mm = run(&mut scheme, &mut rig, 0.0, 5.0, sine);
        run(&mut scheme, &mut rig, 5.0, 30.0, sine);
        let last_mm = run(&mut scheme, &mut rig, 35.0, 5.0, sine);
        assert!(scheme.dofs[0].d_mm_per_s > 0.2, "D grew to cover the play");
        assert!(
            last_mm < 0.6 * first_mm,
            "mean error {first_mm} mm in the first 5 s, {last_mm} mm after 35 s"
        );
    }

    #[test]
    fn adapts_the_inverse_gain_toward_the_tendon_slope() {
        let mut scheme = Adaptive::new(&test_calibration(), gains());
        let start_phi = scheme.dofs[0].phi;
        let mut rig = ToyRig::new(0.6, 0.0, 0.02e-3);
        run(&mut scheme, &mut rig, 0.0, 60.0, sine);
        let (before, after) = (start_phi - 1.0 / 0.6, scheme.dofs[0].phi - 1.0 / 0.6);
        assert!(
            after.abs() < 0.5 * before.abs(),
            "phi {start_phi} -> {}, the slope's inverse is {}",
            scheme.dofs[0].phi,
            1.0 / 0.6
        );
    }

    #[test]
    fn a_late_ads_slows_the_error_loop_instead_of_destabilising_it() {
        // Gains like the shipped ones, which are tuned on a faster path.
        let fast = AdaptiveGains {
            k_per_s: 13.0,
            ..gains()
        };
        let mut scheme = Adaptive::new(&test_calibration(), fast);
        let mut rig = ToyRig::new(0.9, 0.0, 0.02e-3);
        rig.delay_s = 0.1;
        run(&mut scheme, &mut rig, 0.0, 10.0, sine);
        let error_mm = run(&mut scheme, &mut rig, 10.0, 20.0, sine);
        assert!(scheme.dofs[0].feedback_scale() < 1.0);
        assert!(
            error_mm < 0.2,
            "mean error {error_mm} mm behind a 100 ms ADS"
        );
    }

    #[test]
    fn a_held_servo_does_not_wind_the_target_up() {
        let mut scheme = Adaptive::new(&test_calibration(), gains());
        // The tendon is stuck at 0 (a stalled motor) while the tip should
        // be at 4 mm: the set-point runs ahead by a bounded lead, then stops.
        let mut rig = ToyRig::new(0.9, 0.0, 0.0);
        let r = Reference {
            chi_ref_m: [4e-3; 2],
            chi_ref_rate_m_per_s: [0.0; 2],
        };
        let mut setpoint_m = |t: f64| scheme.step(&rig.measure(t), &r, DT_S).axes[0].position_m;
        let at_2_s = (0..2000)
            .map(|k| setpoint_m(k as f64 * DT_S))
            .last()
            .unwrap();
        let at_5_s = (2000..5000)
            .map(|k| setpoint_m(k as f64 * DT_S))
            .last()
            .unwrap();
        assert!(at_2_s < 10e-3, "set-point {at_2_s} m after 2 s");
        assert!(at_5_s <= at_2_s + 1e-9, "set-point {at_2_s} -> {at_5_s} m");
    }
}
