//! The modules' own calibration: each magnetometer's hard-iron offset (the
//! field of the board's own magnetised parts, which turns with the module)
//! and the constant turn the proximal module's residual heading error adds
//! to `Phi_L`. The horizontal earth field is about 20 uT, so an offset of
//! 0.35 uT left in the horizontal plane already turns a heading by a degree.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// The calibration file `capstan calibrate --live` made on the simulated
/// rig, shipped with Capstan: what `ads` and the controller load unless told
/// otherwise, and what offline runs correct the emulated modules by.
pub const SHIPPED_SIM_TOML: &str = include_str!("../../../data/calibration-sim.toml");

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModuleCalibration {
    /// Per module (tip, base, proximal), in its accelerometer's axes, uT:
    /// subtracted from every field reading.
    pub hard_iron_ut: [[f64; 3]; 3],
    /// What the ADS's `Phi_L` reads above the true one on the calibration
    /// bench: subtracted from every `Phi_L`.
    pub phi_l_offset_rad: f64,
}

/// The `[ads]` table of a calibration file; the file's other tables are
/// the controller's.
#[derive(Deserialize)]
struct AdsTable {
    ads: ModuleCalibration,
}

impl ModuleCalibration {
    /// The `[ads]` table of a calibration file (what `capstan calibrate`
    /// writes); the error names the field that is wrong.
    pub fn from_calibration_toml(text: &str) -> Result<Self, CalibrationError> {
        let t: AdsTable =
            toml::from_str(text).map_err(|e| CalibrationError::Parse(e.to_string()))?;
        t.ads.validate()?;
        Ok(t.ads)
    }

    pub fn validate(&self) -> Result<(), CalibrationError> {
        for (module, offset) in self.hard_iron_ut.iter().enumerate() {
            if let Some(&value_ut) = offset.iter().find(|v| !(v.is_finite() && v.abs() <= 500.0)) {
                return Err(CalibrationError::HardIron { module, value_ut });
            }
        }
        let phi = self.phi_l_offset_rad;
        if !(phi.is_finite() && phi.abs() <= std::f64::consts::PI) {
            return Err(CalibrationError::PhiLOffset(phi));
        }
        Ok(())
    }

    pub fn hard_iron(&self, module: usize) -> Vector3<f64> {
        Vector3::from(self.hard_iron_ut[module])
    }
}

/// What is wrong with the `[ads]` table of a calibration file, by field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    #[error("calibration: {0}")]
    Parse(String),
    #[error("calibration: ads.hard_iron_ut[{module}]: {value_ut} is outside [-500, 500] uT")]
    HardIron { module: usize, value_ut: f64 },
    #[error("calibration: ads.phi_l_offset_rad: {0} is outside [-pi, pi]")]
    PhiLOffset(f64),
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FitError {
    #[error("hard-iron fit: {0} field readings, at least 20 needed")]
    TooFew(usize),
    #[error("hard-iron fit: the readings do not fix a sphere")]
    Degenerate,
    #[error("Phi_L offset: no ADS sample at a known configuration")]
    NoConfigurations,
}

/// How a module's readings spread: the principal spreads (ascending,
/// uT^2) and directions of their covariance, and their mean.
struct Spread {
    variances: [f64; 3],
    axes: [Vector3<f64>; 3],
}

fn spread(fields_ut: &[Vector3<f64>]) -> Spread {
    let n = fields_ut.len().max(1) as f64;
    let mean = fields_ut.iter().sum::<Vector3<f64>>() / n;
    let cov = fields_ut
        .iter()
        .map(|m| (m - mean) * (m - mean).transpose())
        .sum::<Matrix3<f64>>()
        / n;
    let eigen = cov.symmetric_eigen();
    let mut order = [0, 1, 2];
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    Spread {
        variances: order.map(|i| eigen.eigenvalues[i]),
        axes: order.map(|i| eigen.eigenvectors.column(i).into_owned()),
    }
}

/// A module turned through at least a plane: its second principal spread
/// above 5 uT. Noise and the motors' field alone spread a resting module's
/// readings by about a microtesla, along a line.
const TURNED_SPREAD_UT: f64 = 5.0;
/// Below this spread the readings lie in a plane: the module turned about
/// one axis only.
const PLANAR_SPREAD_UT: f64 = 2.0;

/// The hard-iron offset of a module from its raw readings: the centre of
/// the sphere they lie on when it turned freely, or of the circle when it
/// turned about one axis only (the offset along that axis cannot be seen,
/// and moves no heading: it is left at zero). `None` when it did not turn.
pub fn fit_hard_iron(fields_ut: &[Vector3<f64>]) -> Result<Option<Vector3<f64>>, FitError> {
    if fields_ut.len() < 20 {
        return Err(FitError::TooFew(fields_ut.len()));
    }
    let s = spread(fields_ut);
    if s.variances[1] < TURNED_SPREAD_UT.powi(2) {
        return Ok(None);
    }
    let centre = if s.variances[0] < PLANAR_SPREAD_UT.powi(2) {
        let (u, v) = (s.axes[1], s.axes[2]);
        let p: Vec<[f64; 2]> = fields_ut.iter().map(|m| [m.dot(&u), m.dot(&v)]).collect();
        let c = centre(&p).ok_or(FitError::Degenerate)?;
        u * c[0] + v * c[1]
    } else {
        let p: Vec<[f64; 3]> = fields_ut.iter().map(|m| [m.x, m.y, m.z]).collect();
        Vector3::from(centre(&p).ok_or(FitError::Degenerate)?)
    };
    Ok(centre.iter().all(|v| v.is_finite()).then_some(centre))
}

/// The centre of the circle (`D` = 2) or sphere (3) through `points`:
/// least squares on `|p|^2 = 2 b.p + c`, linear in `b` and `c`.
fn centre<const D: usize>(points: &[[f64; D]]) -> Option<[f64; D]> {
    let n = D + 1;
    let mut normal = nalgebra::DMatrix::<f64>::zeros(n, n);
    let mut rhs = nalgebra::DVector::<f64>::zeros(n);
    for p in points {
        let mut row = nalgebra::DVector::<f64>::repeat(n, 1.0);
        for a in 0..D {
            row[a] = 2.0 * p[a];
        }
        normal += &row * row.transpose();
        rhs += &row * p.iter().map(|x| x * x).sum::<f64>();
    }
    let x = normal.lu().solve(&rhs)?;
    Some(std::array::from_fn(|a| x[a]))
}

/// Calibrating the modules from what they read on the bench: first the
/// raw fields while each module turns through many orientations (the
/// hard iron), then, with those corrected, the ADS's `Phi_L` at known
/// configurations (the offset). The proximal module does not turn on the
/// bench, so its offset stays in the `Phi_L` offset, which is where its
/// heading error lands.
#[derive(Debug, Clone, Default)]
pub struct ModuleCalibrator {
    fields_ut: [Vec<Vector3<f64>>; 3],
    phi_l_errors_rad: Vec<f64>,
}

impl ModuleCalibrator {
    /// One module's raw field reading (before any correction).
    pub fn add_field(&mut self, module: usize, field_ut: Vector3<f64>) {
        if let Some(v) = self.fields_ut.get_mut(module) {
            if field_ut.iter().all(|x| x.is_finite()) {
                v.push(field_ut);
            }
        }
    }

    /// The hard-iron offsets the fields so far give, `phi_l_offset_rad` 0.
    /// A module that did not turn (the proximal one on the bench) keeps a
    /// zero offset.
    pub fn hard_iron(&self) -> Result<ModuleCalibration, FitError> {
        let mut c = ModuleCalibration::default();
        for (m, fields) in self.fields_ut.iter().enumerate() {
            if let Some(b) = fit_hard_iron(fields)? {
                c.hard_iron_ut[m] = b.into();
            }
        }
        Ok(c)
    }

    /// The ADS's `Phi_L` (hard iron corrected) at a known configuration.
    pub fn add_phi_l(&mut self, measured_rad: f64, known_rad: f64) {
        let e = measured_rad - known_rad;
        if e.is_finite() {
            self.phi_l_errors_rad.push(e);
        }
    }

    /// The hard iron with the `Phi_L` offset: the median of the errors
    /// (a sample taken while the fusion was still settling cannot pull it).
    pub fn finish(&self) -> Result<ModuleCalibration, FitError> {
        let mut c = self.hard_iron()?;
        let mut e = self.phi_l_errors_rad.clone();
        if e.is_empty() {
            return Err(FitError::NoConfigurations);
        }
        e.sort_by(f64::total_cmp);
        c.phi_l_offset_rad = e[e.len() / 2];
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    const EARTH_UT: [f64; 3] = [20.0, 0.0, -45.0];

    fn readings(
        offset: Vector3<f64>,
        orientations: impl Iterator<Item = UnitQuaternion<f64>>,
    ) -> Vec<Vector3<f64>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 0.4).unwrap();
        orientations
            .map(|q| {
                q.inverse() * Vector3::from(EARTH_UT)
                    + offset
                    + Vector3::from_fn(|_, _| noise.sample(&mut rng))
            })
            .collect()
    }

    #[test]
    fn a_tumbling_module_gives_its_whole_offset() {
        let offset = Vector3::new(12.0, -7.0, 5.0);
        let tumble = (0..600).map(|k| {
            let t = f64::from(k) * 0.01;
            UnitQuaternion::from_euler_angles(1.3 * t.sin(), 0.9 * (0.7 * t).cos(), 1.1 * t)
        });
        let b = fit_hard_iron(&readings(offset, tumble)).unwrap().unwrap();
        assert!((b - offset).norm() < 0.2, "{b} vs {offset}");
    }

    #[test]
    fn a_module_turning_about_the_vertical_gives_its_horizontal_offset() {
        let offset = Vector3::new(-9.0, 11.0, -4.0);
        // Headings over half a circle, as the bench's configurations give.
        let yaw = (0..400)
            .map(|k| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), f64::from(k) * 0.008));
        let b = fit_hard_iron(&readings(offset, yaw)).unwrap().unwrap();
        assert!((b.xy() - offset.xy()).norm() < 0.3, "{b} vs {offset}");
        assert!(
            b.z.abs() < 0.1,
            "the offset along the axis it turned about is unseen: {b}"
        );
    }

    #[test]
    fn too_few_readings_are_refused_and_a_resting_module_has_no_fit() {
        let one = vec![Vector3::new(1.0, 2.0, 3.0); 5];
        assert_eq!(fit_hard_iron(&one), Err(FitError::TooFew(5)));
        let resting = readings(
            Vector3::new(6.0, 8.0, -10.0),
            std::iter::repeat_n(UnitQuaternion::identity(), 200),
        );
        assert_eq!(fit_hard_iron(&resting), Ok(None));
    }

    #[test]
    fn the_ads_table_is_read_and_checked() {
        let text = "[made_for]\nx = 1\n[ads]\nhard_iron_ut = [[1.0, 2.0, 3.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]\nphi_l_offset_rad = 0.01\n";
        let c = ModuleCalibration::from_calibration_toml(text).unwrap();
        assert_eq!(c.hard_iron(0), Vector3::new(1.0, 2.0, 3.0));
        let bad = text.replace("0.01", "9.0");
        let err = ModuleCalibration::from_calibration_toml(&bad)
            .unwrap_err()
            .to_string();
        assert!(err.contains("ads.phi_l_offset_rad"), "{err}");
    }
}
