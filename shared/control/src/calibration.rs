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
    /// scaled from `base` (valid at `base_phi_l_rad`): the static model
    /// supplies how slope, gap and offset change with the configuration, the
    /// identified (or adapted) parameters supply the level.
    pub fn transfer(
        &self,
        dof: usize,
        base: HysteresisParams,
        base_phi_l_rad: f64,
        phi_l_rad: f64,
    ) -> HysteresisParams {
        let m = &self.dofs[dof].capstan;
        let from = static_shape(m, base_phi_l_rad, self.mid_stroke_m);
        let to = static_shape(m, phi_l_rad, self.mid_stroke_m);
        let c = base.c * to.c / from.c;
        let half_gap = base.half_gap_m() * to.half_gap_m / from.half_gap_m.max(1e-9);
        HysteresisParams::from_shape(
            c,
            half_gap,
            base.dead_fraction(),
            base.offset_m + (to.offset_m - from.offset_m),
        )
    }
}

/// Mean slope, half-gap and offset of the full-sliding branches.
struct StaticShape {
    c: f64,
    half_gap_m: f64,
    offset_m: f64,
}

fn static_shape(m: &CapstanModel, phi_l_rad: f64, mid_stroke_m: f64) -> StaticShape {
    let b = m.branches(phi_l_rad);
    let (pull, release) = b.outputs_m(mid_stroke_m);
    let c = 0.5 * (1.0 / b.pull_slope + 1.0 / b.release_slope);
    let centre = 0.5 * (pull + release);
    StaticShape {
        c,
        half_gap_m: 0.5 * (release - pull),
        offset_m: centre - c * mid_stroke_m,
    }
}
