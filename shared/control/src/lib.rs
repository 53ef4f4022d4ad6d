//! The four control schemes of the paper behind one [`Controller`] trait.
//!
//! Each scheme is a pure step function of (measurements, reference, dt). A
//! controller sees only what the real system measures: the motor board's
//! proximal readings and the angle-detecting system's shape samples
//! ([`Measurements`]). This crate does not depend on the plant, so no scheme
//! can reach the simulator's ground truth.

pub mod adaptive;
pub mod calibration;
pub mod change;
pub mod distal;
pub mod feedback;
pub mod feedforward;
pub mod field_error;
pub mod filter;
pub mod gains;
pub mod handover;
pub mod lookup;
pub mod mixed;
pub mod position_loop;
pub mod reference;
pub mod shape_rate;

use serde::{Deserialize, Serialize};
use std::fmt;

pub use calibration::{Calibration, DofCalibration};
pub use field_error::{check_range, FieldError};
pub use gains::{AdaptiveGains, Gains, LoopGains, MixedGains};
pub use handover::{Handover, Travel};

/// Number of bending DOFs driven at once.
pub const DOFS: usize = 2;

/// The motor board's reading of one axis, in SI units.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Proximal {
    pub chi_in_m: f64,
    pub t_in_n: f64,
}

/// One sample of the angle-detecting system.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Shape {
    /// When the IMUs were sampled (same clock as [`Measurements::time_s`]).
    pub sample_time_s: f64,
    pub theta_rad: [f64; DOFS],
    pub phi_l_rad: f64,
}

/// The change detector's view of the tube (`config/state`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Configuration {
    pub phi_l_rad: f64,
    /// A change is under way: `phi_l_rad` is the newest measurement, at
    /// the ADS's full rate.
    pub changing: bool,
}

/// Everything a controller may know at one cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurements {
    pub time_s: f64,
    pub proximal: [Proximal; DOFS],
    /// A shape sample that arrived since the last cycle.
    pub shape: Option<Shape>,
    /// A change-detector sample that arrived since the last cycle.
    pub configuration: Option<Configuration>,
}

/// The desired distal displacement per DOF and its rate.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Reference {
    pub chi_ref_m: [f64; DOFS],
    pub chi_ref_rate_m_per_s: [f64; DOFS],
}

/// What one axis of the motor board is told: the one set-point type from
/// here to the wire.
pub use board::AxisSetpoint;

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Command {
    pub axes: [AxisSetpoint; DOFS],
}

impl Command {
    pub fn is_finite(&self) -> bool {
        self.axes.iter().all(AxisSetpoint::is_finite)
    }
}

/// The four schemes compared in the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Scheme {
    Feedback,
    Feedforward,
    Adaptive,
    Mixed,
}

impl Scheme {
    pub const ALL: [Scheme; 4] = [
        Scheme::Feedback,
        Scheme::Feedforward,
        Scheme::Adaptive,
        Scheme::Mixed,
    ];

    /// Its place in [`Scheme::ALL`]: the code `controller/switch` and
    /// `controller/status` carry (`Scheme::ALL[code]` reads it back).
    pub fn code(self) -> u8 {
        self as u8
    }

    /// Adaptive and mixed learn from the angle-detecting system's samples.
    pub fn needs_shape(self) -> bool {
        matches!(self, Self::Adaptive | Self::Mixed)
    }

    pub fn name(self) -> &'static str {
        match self {
            Scheme::Feedback => "feedback",
            Scheme::Feedforward => "feedforward",
            Scheme::Adaptive => "adaptive",
            Scheme::Mixed => "mixed",
        }
    }
}

impl fmt::Display for Scheme {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Scheme {
    type Err = UnknownScheme;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Scheme::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| UnknownScheme(s.into()))
    }
}

/// A scheme name that is none of the four.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown scheme {0:?}: expected feedback, feedforward, adaptive or mixed")]
pub struct UnknownScheme(pub String);

/// A control scheme: one step per control cycle.
pub trait Controller: Send {
    fn scheme(&self) -> Scheme;

    /// Computes the board command for this cycle. Behind [`build`], a
    /// cycle with non-finite inputs never reaches the scheme.
    fn step(&mut self, m: &Measurements, r: &Reference, dt_s: f64) -> Command;

    /// Bumpless transfer: this scheme replaces another; its next command
    /// continues from the other's last. (Every scheme initialises its
    /// models from the measurements at its first step, and a model with
    /// hysteresis from the tendons' travel.)
    fn take_over(&mut self, from: &Handover);
}

/// Builds a scheme from its calibration and tuned gains, behind the hold
/// that every scheme shares.
pub fn build(scheme: Scheme, cal: &Calibration, gains: &Gains) -> Box<dyn Controller> {
    let scheme: Box<dyn Controller> = match scheme {
        Scheme::Feedback => Box::new(feedback::Feedback::new(cal, gains.feedback)),
        Scheme::Feedforward => Box::new(feedforward::Feedforward::new(cal, gains.feedforward)),
        Scheme::Adaptive => Box::new(adaptive::Adaptive::new(cal, gains.adaptive)),
        Scheme::Mixed => Box::new(mixed::Mixed::new(cal, gains.mixed)),
    };
    Box::new(Holding { scheme, last: None })
}

/// What every scheme is built from: what a scheme switched in at runtime
/// is built from too.
#[derive(Debug, Clone)]
pub struct Schemes {
    pub cal: Calibration,
    pub gains: Gains,
}

impl Schemes {
    pub fn build(&self, scheme: Scheme) -> Box<dyn Controller> {
        build(scheme, &self.cal, &self.gains)
    }
}

/// A non-finite input never makes a non-finite command, for every scheme
/// in one place: a cycle whose proximal readings or reference are not
/// finite, or whose command comes out non-finite, repeats the last good
/// command (before any, zero). A bad ADS sample is each scheme's to skip.
struct Holding {
    scheme: Box<dyn Controller>,
    last: Option<Command>,
}

impl Controller for Holding {
    fn scheme(&self) -> Scheme {
        self.scheme.scheme()
    }

    fn step(&mut self, m: &Measurements, r: &Reference, dt_s: f64) -> Command {
        if inputs_finite(m, r) {
            let cmd = self.scheme.step(m, r, dt_s);
            if cmd.is_finite() {
                self.last = Some(cmd);
            }
        }
        *self.last.get_or_insert(Command::default())
    }

    fn take_over(&mut self, from: &Handover) {
        self.scheme.take_over(from);
        self.last = Some(from.command);
    }
}

/// True when every proximal reading and the reference are finite: the
/// inputs a scheme cannot do without. (A bad ADS sample is merely skipped.)
fn inputs_finite(m: &Measurements, r: &Reference) -> bool {
    m.time_s.is_finite()
        && m.proximal
            .iter()
            .all(|p| p.chi_in_m.is_finite() && p.t_in_n.is_finite())
        && r.chi_ref_m
            .iter()
            .chain(&r.chi_ref_rate_m_per_s)
            .all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scheme_s_code_is_its_place_in_all() {
        for (k, s) in Scheme::ALL.into_iter().enumerate() {
            assert_eq!(usize::from(s.code()), k);
            assert_eq!(Scheme::ALL[usize::from(s.code())], s);
        }
    }

    /// Answers its first cycle well and every later one with NaN.
    struct FailsAfterOne {
        cycles: u32,
    }

    impl Controller for FailsAfterOne {
        fn scheme(&self) -> Scheme {
            Scheme::Feedback
        }

        fn step(&mut self, _: &Measurements, _: &Reference, _: f64) -> Command {
            self.cycles += 1;
            let mut cmd = Command::default();
            cmd.axes[0].position_m = if self.cycles == 1 { 2e-3 } else { f64::NAN };
            cmd
        }

        fn take_over(&mut self, _: &Handover) {}
    }

    #[test]
    fn a_non_finite_command_is_replaced_by_the_last_good_one() {
        let mut held = Holding {
            scheme: Box::new(FailsAfterOne { cycles: 0 }),
            last: None,
        };
        let (m, r) = (Measurements::default(), Reference::default());
        let good = held.step(&m, &r, 1e-3);
        assert_eq!(good.axes[0].position_m, 2e-3);
        for _ in 0..3 {
            assert_eq!(held.step(&m, &r, 1e-3), good);
        }
    }
}
