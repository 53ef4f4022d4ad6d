//! The mixed scheme (the paper's contribution): the discrete static model,
//! driven by the measured `Phi_L`, combined with a continuous dynamic
//! friction model and an adaptive law.
//!
//! - Displacement signal `chi_in_ctrl`: the static capstan model inverted on
//!   the branch the tendon slides along (pull or release, from the
//!   reference's direction): `chi_in = chi_out + (L/EA)*(T_out*g - T0)`,
//!   with `T_out` from the calibration lookup table and the mean tension
//!   factor `g` from `mu*(Phi_L + P(L))`. It needs only `Phi_L`, so the moment
//!   the configuration changes the command follows; at a reversal it jumps
//!   across the dead zone instead of creeping through it.
//! - Tension signal `T_in_ctrl = T_out_req + F`: the simplified Dahl model
//!   with its Coulomb level from the capstan model supplies the sheath
//!   friction `F`, continuous through reversals; filtered by `Fd`, it is
//!   fed forward to the servo as the expected load.
//! - Adaptive refinement: an integral on the distal error (from the ADS) and
//!   a normalised gradient law on the static model's own compliance scale and
//!   offset, learnt only in full sliding and paused while the tube moves.
//! - While the change detector reports a change under way
//!   ([`crate::Configuration`]), `Phi_L` is its newest sample, at the ADS's
//!   full rate, rather than the mean of the last shape samples.

use crate::calibration::{Calibration, DofCalibration};
use crate::change::PhiMonitor;
use crate::distal::DistalTracker;
use crate::filter::SecondOrderFilter;
use crate::gains::MixedGains;
use crate::position_loop::PositionLoop;
use crate::{AxisSetpoint, Command, Controller, Handover, Measurements, Reference, Scheme};
use models::{CapstanModel, Dahl, Direction};

/// A move of the averaged `Phi_L` beyond this is a configuration change
/// (about seven standard deviations of the averaged ADS noise).
const CHANGE_THRESHOLD_DEG: f64 = 5.0;
/// Adaptation pauses for this long after the last detected move.
const ADAPT_HOLDOFF_S: f64 = 0.25;
/// After a reversal the tendon is in the dead zone, not sliding, for about
/// the servo's traversal time; samples from then are not learnt from.
const SLIDING_AFTER_S: f64 = 0.25;
/// Reference speed below which the tendon is taken as not sliding.
const MIN_SLIDING_SPEED_M_PER_S: f64 = 0.5e-3;

/// The branch the tendon slides along, for the static inverse.
///
/// A scheme that starts or takes over with the reference at rest cannot know
/// which side of the dead zone the tendon lies on: the replaced scheme may
/// have left the tip a backlash above a still reference (live, feedback
/// left it 0.65 mm up, and mixed, inverting the pull branch, held it there
/// until the reference moved). So it holds the tendon until the first ADS
/// sample, and slides toward the reference while one shows the tip off it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Branch {
    /// No ADS sample yet and a still reference: hold.
    Unseen,
    /// The tip sat at the still reference: pull is as good as release.
    Assumed,
    Known(Direction),
}

impl Branch {
    fn direction(self) -> Direction {
        match self {
            Self::Unseen | Self::Assumed => Direction::Pull,
            Self::Known(d) => d,
        }
    }

    /// From the reference's motion, if it moves.
    fn of_motion(self, rate_m_per_s: f64) -> Self {
        match rate_m_per_s.partial_cmp(&0.0) {
            Some(std::cmp::Ordering::Greater) => Self::Known(Direction::Pull),
            Some(std::cmp::Ordering::Less) => Self::Known(Direction::Release),
            _ => self,
        }
    }

    /// From a sample of the tip, unless the reference's motion told: the
    /// tendon must slide toward the reference.
    fn of_evidence(self, toward_reference: Option<Direction>) -> Self {
        match (self, toward_reference) {
            (Self::Known(_), _) => self,
            (_, Some(dir)) => Self::Known(dir),
            (_, None) => Self::Assumed,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Regressor {
    chi_in_m: f64,
    dir: Direction,
    sliding: bool,
}

impl Default for Regressor {
    fn default() -> Self {
        Self {
            chi_in_m: 0.0,
            dir: Direction::Pull,
            sliding: false,
        }
    }
}

#[derive(Debug, Clone)]
struct MixedDof {
    gains: MixedGains,
    capstan: CapstanModel,
    distal: DistalTracker<Regressor>,
    /// Learnt scale of the static model's elongation (compliance).
    compliance_scale: f64,
    /// Learnt input offset, metres.
    offset_m: f64,
    dahl: Dahl,
    position: PositionLoop,
    load_filter: SecondOrderFilter,
    branch: Branch,
    last_reversal_s: f64,
    previous_target_m: Option<f64>,
}

impl MixedDof {
    fn new(cal: &DofCalibration, gains: MixedGains) -> Self {
        Self {
            gains,
            capstan: cal.capstan,
            distal: DistalTracker::new(cal.lookup.clone(), gains.k_track_per_s),
            compliance_scale: 1.0,
            offset_m: 0.0,
            dahl: Dahl::new(1.0, 1.0),
            position: PositionLoop::new(gains.position, cal.servo.lag_decay_s()),
            load_filter: SecondOrderFilter::new(gains.load_filter_s),
            branch: Branch::Unseen,
            last_reversal_s: f64::NEG_INFINITY,
            previous_target_m: None,
        }
    }

    /// Elongation the static model predicts at distal displacement `y_m`.
    fn elongation_m(&self, y_m: f64, phi_l_rad: f64, dir: Direction) -> f64 {
        let t_out = self.distal.lookup().t_out_for_chi_n(y_m);
        self.capstan.sliding_input_m(y_m, t_out, phi_l_rad, dir) - y_m
    }

    /// The static inverse with the learnt refinement.
    fn input_for_m(&self, y_m: f64, phi_l_rad: f64, dir: Direction) -> f64 {
        y_m + self.compliance_scale * self.elongation_m(y_m, phi_l_rad, dir) + self.offset_m
    }

    fn step(
        &mut self,
        time_s: f64,
        chi_in_m: f64,
        r_m: f64,
        rate_m_per_s: f64,
        phi_l_rad: f64,
        dt_s: f64,
    ) -> AxisSetpoint {
        let branch = self.branch.of_motion(rate_m_per_s);
        let dir = branch.direction();
        if dir != self.branch.direction() {
            self.last_reversal_s = time_s;
            // The inverse crosses the dead zone to the other branch.
            self.position.target_jumped();
        }
        self.branch = branch;
        let sliding = time_s - self.last_reversal_s > SLIDING_AFTER_S
            && rate_m_per_s.abs() > MIN_SLIDING_SPEED_M_PER_S;
        self.distal.record(
            time_s,
            r_m,
            Regressor {
                chi_in_m,
                dir,
                sliding,
            },
        );
        let y = r_m + self.distal.track_m();
        let before = self.previous_target_m.unwrap_or(chi_in_m);
        let target = if branch == Branch::Unseen {
            before
        } else {
            self.input_for_m(y, phi_l_rad, dir)
        };
        self.previous_target_m = Some(target);
        let load = self.tension_signal_n(y, target - before, phi_l_rad, dt_s);
        AxisSetpoint {
            position_m: self
                .position
                .step(target, (target - before) / dt_s, chi_in_m, dt_s),
            tension_ff_n: if load.is_finite() { load } else { 0.0 },
        }
    }

    /// `T_in_ctrl - T0`, filtered by `Fd`: the distal demand plus the Dahl
    /// friction, whose Coulomb level and transition stiffness come from the
    /// capstan model, advanced by the commanded input increment.
    fn tension_signal_n(
        &mut self,
        y_m: f64,
        input_increment_m: f64,
        phi_l_rad: f64,
        dt_s: f64,
    ) -> f64 {
        let t_out = self.distal.lookup().t_out_for_chi_n(y_m);
        let t_in_pull = self
            .capstan
            .required_input_tension(t_out, phi_l_rad, Direction::Pull);
        let fc = Dahl::coulomb_from_capstan(&self.capstan, t_in_pull, phi_l_rad);
        let width = self.capstan.backlash_width_m(t_out, phi_l_rad).max(1e-5);
        self.dahl.sigma0_n_per_m = 3.0 * fc / width;
        self.dahl.set_coulomb(fc);
        let friction = self.dahl.step(input_increment_m);
        self.load_filter
            .step(t_out + friction - self.capstan.t0_n, dt_s)
    }

    /// Learns from one ADS sample: the distal integral always, the static
    /// refinement only in full sliding and when `adapt`. False when the
    /// sample was no use (not finite, or older than what is kept): the
    /// model did not change.
    fn observe(&mut self, sample_time_s: f64, theta_rad: f64, phi_l_rad: f64, adapt: bool) -> bool {
        let Some(obs) = self.distal.observe(sample_time_s, theta_rad, |_| true) else {
            return false;
        };
        self.branch = self.branch.of_evidence(obs.slide_toward_reference());
        if !(adapt && obs.regressor.sliding) {
            return true;
        }
        let dir = obs.regressor.dir;
        // Residual in input space, in millimetres.
        let e = self.elongation_m(obs.chi_out_m, phi_l_rad, dir) * 1e3;
        let predicted = obs.chi_out_m * 1e3 + self.compliance_scale * e + self.offset_m * 1e3;
        let residual = obs.regressor.chi_in_m * 1e3 - predicted;
        let g = &self.gains;
        let norm = 1.0 + g.gamma_compliance * e * e + g.gamma_offset;
        self.compliance_scale =
            (self.compliance_scale + g.gamma_compliance * e * residual / norm).clamp(0.5, 2.0);
        self.offset_m =
            (self.offset_m + g.gamma_offset * residual / norm * 1e-3).clamp(-3e-3, 3e-3);
        true
    }
}

pub struct Mixed {
    dofs: [MixedDof; 2],
    monitor: PhiMonitor,
    /// Latest `Phi_L` estimate (mean of the last ADS samples); until the
    /// first one, the configuration of the offline learning.
    phi_l_rad: f64,
    window: [f64; 4],
    samples: usize,
    last_move_s: f64,
}

impl Mixed {
    pub fn new(cal: &Calibration, gains: MixedGains) -> Self {
        Self {
            dofs: [0, 1].map(|d| MixedDof::new(&cal.dofs[d], gains)),
            monitor: PhiMonitor::new(CHANGE_THRESHOLD_DEG.to_radians()),
            phi_l_rad: cal.adaptive_phi_l_rad,
            window: [0.0; 4],
            samples: 0,
            last_move_s: f64::NEG_INFINITY,
        }
    }

    /// Follows the measured configuration at once; reports changes.
    fn track_configuration(&mut self, time_s: f64, phi_l_rad: f64) {
        if !phi_l_rad.is_finite() {
            return;
        }
        self.window[self.samples % self.window.len()] = phi_l_rad;
        self.samples += 1;
        let n = self.samples.min(self.window.len());
        self.phi_l_rad = self.window[..n].iter().sum::<f64>() / n as f64;
        if let Some(moved) = self.monitor.update(phi_l_rad) {
            if moved.from_rad.is_some() {
                self.last_move_s = time_s;
            }
        }
    }
}

impl Controller for Mixed {
    fn scheme(&self) -> Scheme {
        Scheme::Mixed
    }

    fn step(&mut self, m: &Measurements, r: &Reference, dt_s: f64) -> Command {
        if let Some(s) = &m.shape {
            self.track_configuration(m.time_s, s.phi_l_rad);
        }
        if let Some(c) = m
            .configuration
            .filter(|c| c.changing && c.phi_l_rad.is_finite())
        {
            // The change detector saw a change begin: follow each of its
            // samples as it comes, and learn nothing until it settles.
            self.phi_l_rad = c.phi_l_rad;
            self.window = [c.phi_l_rad; 4];
            self.last_move_s = m.time_s;
        }
        let adapt = m.time_s - self.last_move_s > ADAPT_HOLDOFF_S;
        let mut cmd = Command::default();
        for (d, dof) in self.dofs.iter_mut().enumerate() {
            let used = m.shape.is_some_and(|s| {
                dof.observe(s.sample_time_s, s.theta_rad[d], self.phi_l_rad, adapt)
            });
            if used {
                dof.position.model_updated();
            }
            cmd.axes[d] = dof.step(
                m.time_s,
                m.proximal[d].chi_in_m,
                r.chi_ref_m[d],
                r.chi_ref_rate_m_per_s[d],
                self.phi_l_rad,
                dt_s,
            );
        }
        cmd
    }

    fn take_over(&mut self, from: &Handover) {
        for (dof, a) in self.dofs.iter_mut().zip(&from.command.axes) {
            dof.position.take_over(a);
            dof.load_filter.reset(a.tension_ff_n);
        }
    }
}
