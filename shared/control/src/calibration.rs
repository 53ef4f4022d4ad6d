//! What the calibration protocol hands the schemes: per DOF the lookup
//! table, the hysteresis parameters identified offline, and the static
//! capstan model. Produced by identification on the rig, never typed in.

use crate::lookup::LookupTable;
use models::{CapstanModel, HysteresisParams};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    pub dofs: [DofCalibration; 2],
    pub feedforward_phi_l_rad: f64,
    pub adaptive_phi_l_rad: f64,
}
