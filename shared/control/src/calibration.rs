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
    /// adaptive and mixed schemes' starting point.
    pub adaptive_start: HysteresisParams,
    /// The discrete static model (mu, P(L), EA, T0, bending stiffness).
    pub capstan: CapstanModel,
    /// How (2)-(3) follow the static model across configurations.
    pub static_map: StaticMap,
}

/// Affine maps from the static model's features at a configuration to the
/// parameters of (2)-(3) there, fitted over the calibration configurations:
/// `c = c0 + c1*x`, `h = h0 + h1*g`, `offset = d0 + d1*g`, where
/// `x = mu*(Phi_L + P(L))` is the friction exponent and `g` the static
/// model's half-gap. The static model carries the dependence on `Phi_L`;
/// the fit only corrects for what the lumped (2)-(3) cannot represent.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StaticMap {
    pub c: [f64; 2],
    pub half_gap: [f64; 2],
    pub offset: [f64; 2],
}

/// The static model's features at one configuration: friction exponent and
/// the half-gap of its full-sliding branches at mid-stroke.
pub fn static_features(m: &CapstanModel, phi_l_rad: f64, mid_stroke_m: f64) -> (f64, f64) {
    (
        m.mu * m.effective_angle_rad(phi_l_rad),
        static_shape(m, phi_l_rad, mid_stroke_m).half_gap_m,
    )
}

impl StaticMap {
    /// Parameter values the map predicts at features `(x, g)`.
    fn predict(&self, (x, g): (f64, f64)) -> (f64, f64, f64) {
        (
            self.c[0] + self.c[1] * x,
            self.half_gap[0] + self.half_gap[1] * g,
            self.offset[0] + self.offset[1] * g,
        )
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    pub dofs: [DofCalibration; 2],
    pub feedforward_phi_l_rad: f64,
    pub adaptive_phi_l_rad: f64,
    /// Mid-stroke input displacement at which the static model summarises
    /// the hysteresis loop.
    pub mid_stroke_m: f64,
}

impl Calibration {
    /// Hysteresis parameters the static model predicts at `phi_l_rad`,
    /// moved from `base` (valid at `base_phi_l_rad`): the static model
    /// supplies how slope, gap and offset change with the configuration; the
    /// identified (or adapted) parameters keep their own level.
    pub fn transfer(
        &self,
        dof: usize,
        base: HysteresisParams,
        base_phi_l_rad: f64,
        phi_l_rad: f64,
    ) -> HysteresisParams {
        let cal = &self.dofs[dof];
        let at = |phi| {
            cal.static_map
                .predict(static_features(&cal.capstan, phi, self.mid_stroke_m))
        };
        let (c0, h0, d0) = at(base_phi_l_rad);
        let (c1, h1, d1) = at(phi_l_rad);
        HysteresisParams::from_shape(
            (base.c + c1 - c0).max(0.05),
            base.half_gap_m() * h1.max(1e-6) / h0.max(1e-6),
            base.dead_fraction(),
            base.offset_m + d1 - d0,
        )
    }
}

/// Half-gap of the full-sliding branches at mid-stroke.
struct StaticShape {
    half_gap_m: f64,
}

fn static_shape(m: &CapstanModel, phi_l_rad: f64, mid_stroke_m: f64) -> StaticShape {
    let (pull, release) = m.branches(phi_l_rad).outputs_m(mid_stroke_m);
    StaticShape {
        half_gap_m: 0.5 * (release - pull),
    }
}
