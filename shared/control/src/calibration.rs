//! What the calibration protocol hands the schemes: per DOF the lookup
//! table, the hysteresis parameters identified offline, and the static
//! capstan model. Produced by identification on the rig, never typed in.

use crate::lookup::LookupTable;
use crate::{check_range, FieldError};
use models::servo::{self, ServoModel};
use models::{CapstanModel, HysteresisParams};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DofCalibration {
    pub lookup: LookupTable,
    /// (2)-(3) identified at [`Calibration::feedforward_phi_l_rad`].
    pub feedforward: HysteresisParams,
    /// (2)-(3) identified at [`Calibration::adaptive_phi_l_rad`], the
    /// adaptive scheme's starting point. (The mixed scheme starts from the
    /// static model at that configuration, until `Phi_L` is measured.)
    pub adaptive_start: HysteresisParams,
    /// The discrete static model (mu, P(L), EA, T0, bending stiffness).
    pub capstan: CapstanModel,
    /// The board's position servo, fitted to steps of its set-point: its
    /// settling time is how long the position loop lets it traverse before
    /// a shortfall counts as the load's.
    pub servo: ServoModel,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    pub dofs: [DofCalibration; 2],
    pub feedforward_phi_l_rad: f64,
    pub adaptive_phi_l_rad: f64,
}

impl Calibration {
    /// Reads a calibration file (what `capstan calibrate` writes). The
    /// error names the file's field that is wrong.
    pub fn from_toml(text: &str) -> Result<Self, FieldError> {
        let c: Calibration = toml::from_str(text)
            .map_err(|e| FieldError::Parse(e.to_string()).within("calibration"))?;
        c.validate().map_err(|e| e.within("calibration"))?;
        Ok(c)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a calibration always serialises")
    }

    /// Every number finite and physical, every table well formed. The
    /// error names the field by its path in this table (`dofs[1].servo.damping`).
    pub fn validate(&self) -> Result<(), FieldError> {
        let angle = |name: &str, v: f64| check_range(name, v, 0.0..=20.0);
        angle("feedforward_phi_l_rad", self.feedforward_phi_l_rad)?;
        angle("adaptive_phi_l_rad", self.adaptive_phi_l_rad)?;
        for (d, dof) in self.dofs.iter().enumerate() {
            dof.validate()
                .map_err(|e| e.field_in(&format!("dofs[{d}]")))?;
        }
        Ok(())
    }
}

impl DofCalibration {
    fn validate(&self) -> Result<(), FieldError> {
        let l = &self.lookup;
        LookupTable::new(l.theta_rad.clone(), l.chi_out_m.clone(), l.t_out_n.clone()).map_err(
            |e| {
                let field = e.field().map_or("lookup".into(), |f| format!("lookup.{f}"));
                FieldError::invalid(field, e.to_string())
            },
        )?;
        let s = &self.servo;
        check_range("servo.natural_hz", s.natural_hz, servo::NATURAL_HZ_RANGE)?;
        check_range("servo.damping", s.damping, servo::DAMPING_RANGE)?;
        check_range("servo.delay_s", s.delay_s, servo::DELAY_S_RANGE)?;
        let m = &self.capstan;
        check_range("capstan.mu", m.mu, 0.0..=2.0)?;
        check_range("capstan.length_m", m.length_m, 0.01..=5.0)?;
        check_range("capstan.ea_n", m.ea_n, 0.0..=1e7)?;
        check_range("capstan.t0_n", m.t0_n, -100.0..=100.0)?;
        check_range("capstan.k_distal_n_per_m", m.k_distal_n_per_m, 0.0..=1e6)?;
        check_range("capstan.penalty.p1_rad", m.penalty.p1_rad, -20.0..=20.0)?;
        check_range("capstan.penalty.p0_rad", m.penalty.p0_rad, -20.0..=20.0)?;
        for (name, h) in [
            ("feedforward", &self.feedforward),
            ("adaptive_start", &self.adaptive_start),
        ] {
            check_range(&format!("{name}.c"), h.c, 0.0..=10.0)?;
            check_range(&format!("{name}.alpha_per_m"), h.alpha_per_m, 0.0..=1e9)?;
            // A positive beta turns the loop inside out: the tendon would
            // move back after each reversal.
            check_range(&format!("{name}.beta"), h.beta, -10.0..=0.0)?;
            check_range(&format!("{name}.offset_m"), h.offset_m, -0.1..=0.1)?;
            let exponent = h.transition_exponent;
            check_range(&format!("{name}.transition_exponent"), exponent, 0.0..=1.0)?;
            for (field, v) in [("c", h.c), ("alpha_per_m", h.alpha_per_m)] {
                if v == 0.0 {
                    return Err(FieldError::invalid(
                        format!("{name}.{field}"),
                        "0: expected above 0",
                    ));
                }
            }
            if !h.is_valid() {
                return Err(FieldError::invalid(
                    name,
                    format!(
                        "beta {} with alpha_per_m {}, c {} and transition_exponent {} is a gap wider than a full dead zone",
                        h.beta, h.alpha_per_m, h.c, h.transition_exponent
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// A small calibration for unit tests: a linear lookup table of 4 mm over
/// 1 rad and one loop of half-gap 0.5 mm for both DOFs.
#[cfg(test)]
pub(crate) fn test_calibration() -> Calibration {
    use models::LengthPenalty;
    let h = HysteresisParams::from_shape(0.9, 0.5e-3, 0.8, 0.0, 0.0);
    let dof = DofCalibration {
        lookup: LookupTable::new(vec![0.0, 1.0], vec![0.0, 4e-3], vec![0.5, 2.0]).unwrap(),
        feedforward: h,
        adaptive_start: h,
        capstan: CapstanModel {
            mu: 0.2,
            penalty: LengthPenalty {
                p1_rad: 0.3,
                p0_rad: 0.4,
            },
            length_m: 1.0,
            ea_n: 3000.0,
            t0_n: 1.0,
            k_distal_n_per_m: 400.0,
        },
        servo: ServoModel {
            natural_hz: 15.0,
            damping: 0.8,
            delay_s: 0.0,
        },
    };
    Calibration {
        dofs: [dof.clone(), dof],
        feedforward_phi_l_rad: 2.8,
        adaptive_phi_l_rad: 3.1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_through_its_file() {
        let c = test_calibration();
        assert_eq!(Calibration::from_toml(&c.to_toml()).unwrap(), c);
    }

    #[test]
    fn a_wrong_file_names_the_field() {
        let mut c = test_calibration();
        c.dofs[1].capstan.mu = f64::NAN;
        let err = Calibration::from_toml(&c.to_toml())
            .unwrap_err()
            .to_string();
        assert!(err.contains("dofs[1].capstan.mu"), "{err}");
        let mut c = test_calibration();
        c.dofs[0].lookup.theta_rad = vec![1.0, 0.5];
        let err = Calibration::from_toml(&c.to_toml())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("dofs[0].lookup") && err.contains("increase"),
            "{err}"
        );
        let err = Calibration::from_toml(&format!("bogus = 1\n{}", test_calibration().to_toml()))
            .unwrap_err()
            .to_string();
        assert!(err.contains("bogus"), "{err}");
    }
}
