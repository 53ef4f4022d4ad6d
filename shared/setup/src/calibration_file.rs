//! The calibration file: what `capstan calibrate` writes and the controller
//! loads. It says which endoscope type and tool it was made for, and on
//! which bench, so a controller never runs on another endoscope's numbers.

use crate::{EndoscopeKind, Tool};
use crate::{Scenario, SetupError};
use ads::calibration::SHIPPED_SIM_TOML;
use control::Calibration;
use control::FieldError;
use serde::{Deserialize, Serialize};

/// Where the protocol ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BenchKind {
    /// The in-process plant with the ADS measurement model.
    Offline,
    /// The rig through its processes: the board's serial link and the
    /// `ads` service (on `rig-sim` or the hardware).
    Live,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MadeFor {
    pub endoscope: EndoscopeKind,
    pub tool: Tool,
    pub bench: BenchKind,
    pub seed: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    pub made_for: MadeFor,
    /// The modules' own calibration, what the `ads` service loads.
    pub ads: ads::ModuleCalibration,
    pub calibration: Calibration,
}

impl CalibrationFile {
    pub fn from_toml(text: &str) -> Result<Self, SetupError> {
        let f: CalibrationFile = toml::from_str(text)
            .map_err(|e| FieldError::Parse(e.to_string()).within("calibration"))?;
        f.ads.validate()?;
        f.calibration
            .validate()
            .map_err(|e| e.field_in("calibration").within("calibration"))?;
        Ok(f)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a calibration file always serialises")
    }

    pub fn load(path: &std::path::Path) -> Result<Self, SetupError> {
        let text = crate::read_file("calibration file", path)?;
        Self::from_toml(&text).map_err(|e| e.in_file(path))
    }

    /// The simulated modules' calibration (from the shipped file): what
    /// offline runs sensing through the emulated modules correct them by,
    /// as the live `ads` does.
    pub fn shipped_modules() -> ads::ModuleCalibration {
        static MODULES: std::sync::OnceLock<ads::ModuleCalibration> = std::sync::OnceLock::new();
        *MODULES.get_or_init(|| {
            ads::ModuleCalibration::from_calibration_toml(SHIPPED_SIM_TOML)
                .expect("data/calibration-sim.toml is checked by the tests")
        })
    }

    /// The simulated rig's calibration shipped in `data/`.
    pub fn shipped_sim() -> Result<Self, SetupError> {
        Self::from_toml(SHIPPED_SIM_TOML).map_err(|e| e.in_file("data/calibration-sim.toml"))
    }

    /// The file at `path` (default: the shipped simulated rig's), checked
    /// against `scenario`: what a live controller runs on.
    pub fn load_checked(
        path: Option<&std::path::Path>,
        scenario: &Scenario,
    ) -> Result<Self, SetupError> {
        let file = match path {
            Some(p) => Self::load(p)?,
            None => Self::shipped_sim()?,
        };
        file.check_fits(scenario)?;
        Ok(file)
    }

    /// Whether this calibration is the one `scenario` needs: the same
    /// endoscope type and tool, identified at the configurations the
    /// scenario's schemes expect.
    pub fn check_fits(&self, scenario: &Scenario) -> Result<(), SetupError> {
        let m = &self.made_for;
        if (m.endoscope, m.tool) != (scenario.endoscope, scenario.tool) {
            return Err(SetupError::MadeForOther {
                made_for: (m.endoscope, m.tool),
                scenario: (scenario.endoscope, scenario.tool),
            });
        }
        let c = &self.calibration;
        let wanted = &scenario.calibration;
        for (name, have_rad, want_deg) in [
            (
                "feedforward",
                c.feedforward_phi_l_rad,
                wanted.feedforward_phi_l_deg,
            ),
            ("adaptive", c.adaptive_phi_l_rad, wanted.adaptive_phi_l_deg),
        ] {
            if (have_rad.to_degrees() - want_deg).abs() > 1e-6 {
                return Err(SetupError::IdentifiedElsewhere {
                    scheme: name,
                    have_deg: have_rad.to_degrees(),
                    want_deg,
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_file_loads_and_fits_the_paper_scenario() {
        let f = CalibrationFile::shipped_sim().unwrap();
        assert_eq!(f.made_for.bench, BenchKind::Live);
        f.check_fits(&Scenario::paper()).unwrap();
        let mut other = Scenario::paper();
        other.tool = Tool::Snare;
        let err = f.check_fits(&other).unwrap_err().to_string();
        assert!(err.contains("Snare"), "{err}");
        other = Scenario::paper();
        other.calibration.feedforward_phi_l_deg = 90.0;
        let err = f.check_fits(&other).unwrap_err().to_string();
        assert!(err.contains("feedforward"), "{err}");
    }

    #[test]
    fn round_trips() {
        let f = CalibrationFile::shipped_sim().unwrap();
        assert_eq!(CalibrationFile::from_toml(&f.to_toml()).unwrap(), f);
    }
}
