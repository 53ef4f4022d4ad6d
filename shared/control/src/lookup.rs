//! The calibration lookup table `theta -> (chi_out, T_out)` of one bending
//! DOF, recorded on the bench (the paper's Fig. 8).

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LookupTable {
    /// Strictly increasing bending angles.
    pub theta_rad: Vec<f64>,
    pub chi_out_m: Vec<f64>,
    pub t_out_n: Vec<f64>,
}

/// What is wrong with a table's columns; [`LookupError::field`] says where.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum LookupError {
    #[error("lookup table: columns differ in length (theta_rad {0}, chi_out_m {1}, t_out_n {2})")]
    Ragged(usize, usize, usize),
    #[error("lookup table: need at least 2 rows, got {0}")]
    TooShort(usize),
    #[error("lookup table: theta must increase strictly (row {0})")]
    NotIncreasing(usize),
    #[error("lookup table: {column}[{row}] is {value}, not a finite value")]
    NotFinite {
        column: &'static str,
        row: usize,
        value: f64,
    },
}

impl LookupError {
    /// The column or entry the error is about (`theta_rad[4]`); `None`
    /// for the table as a whole.
    pub fn field(&self) -> Option<String> {
        match self {
            Self::Ragged(..) => None,
            Self::TooShort(_) => Some("theta_rad".into()),
            Self::NotIncreasing(row) => Some(format!("theta_rad[{row}]")),
            Self::NotFinite { column, row, .. } => Some(format!("{column}[{row}]")),
        }
    }
}

impl LookupTable {
    pub fn new(
        theta_rad: Vec<f64>,
        chi_out_m: Vec<f64>,
        t_out_n: Vec<f64>,
    ) -> Result<Self, LookupError> {
        let columns = [
            ("theta_rad", &theta_rad),
            ("chi_out_m", &chi_out_m),
            ("t_out_n", &t_out_n),
        ];
        if theta_rad.len() != chi_out_m.len() || theta_rad.len() != t_out_n.len() {
            return Err(LookupError::Ragged(
                theta_rad.len(),
                chi_out_m.len(),
                t_out_n.len(),
            ));
        }
        if theta_rad.len() < 2 {
            return Err(LookupError::TooShort(theta_rad.len()));
        }
        for (column, values) in columns {
            if let Some((row, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(LookupError::NotFinite { column, row, value });
            }
        }
        if let Some(i) = theta_rad
            .windows(2)
            .position(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
        {
            return Err(LookupError::NotIncreasing(i + 1));
        }
        Ok(Self {
            theta_rad,
            chi_out_m,
            t_out_n,
        })
    }

    /// Distal displacement at a bending angle (linear, extrapolated at the ends).
    pub fn chi_out_m(&self, theta_rad: f64) -> f64 {
        interpolate(&self.theta_rad, &self.chi_out_m, theta_rad)
    }

    /// Distal tension at a bending angle.
    pub fn t_out_n(&self, theta_rad: f64) -> f64 {
        interpolate(&self.theta_rad, &self.t_out_n, theta_rad)
    }

    /// Distal tension needed to hold a distal displacement.
    pub fn t_out_for_chi_n(&self, chi_out_m: f64) -> f64 {
        interpolate_unsorted(&self.chi_out_m, &self.t_out_n, chi_out_m)
    }

    /// The bending angle that gives a distal displacement (the table read
    /// backwards): where a reference would put the tip.
    pub fn theta_for_chi_rad(&self, chi_out_m: f64) -> f64 {
        interpolate_unsorted(&self.chi_out_m, &self.theta_rad, chi_out_m)
    }
}

fn interpolate(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let i = xs.partition_point(|&v| v < x).clamp(1, xs.len() - 1);
    let (x0, x1, y0, y1) = (xs[i - 1], xs[i], ys[i - 1], ys[i]);
    y0 + (y1 - y0) * (x - x0) / (x1 - x0)
}

/// Interpolation in a column that is monotone but not guaranteed strict.
fn interpolate_unsorted(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let i = xs.partition_point(|&v| v < x).clamp(1, xs.len() - 1);
    let (x0, x1) = (xs[i - 1], xs[i]);
    if (x1 - x0).abs() < 1e-15 {
        return ys[i];
    }
    ys[i - 1] + (ys[i] - ys[i - 1]) * (x - x0) / (x1 - x0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_and_extrapolates() {
        let t = LookupTable::new(
            vec![0.0, 1.0, 2.0],
            vec![0.0, 3e-3, 7e-3],
            vec![2.0, 5.0, 9.0],
        )
        .unwrap();
        assert!((t.chi_out_m(0.5) - 1.5e-3).abs() < 1e-15);
        assert!((t.chi_out_m(3.0) - 11e-3).abs() < 1e-15);
        assert!((t.t_out_for_chi_n(5e-3) - 7.0).abs() < 1e-12);
        assert!((t.theta_for_chi_rad(5e-3) - 1.5).abs() < 1e-12);
        assert!((t.theta_for_chi_rad(t.chi_out_m(0.3)) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn rejects_malformed_tables() {
        assert_eq!(
            LookupTable::new(vec![0.0, 0.0], vec![0.0; 2], vec![0.0; 2]),
            Err(LookupError::NotIncreasing(1))
        );
        let ragged = LookupTable::new(vec![0.0], vec![0.0; 2], vec![0.0; 2]).unwrap_err();
        assert_eq!(
            (ragged.clone(), ragged.field()),
            (LookupError::Ragged(1, 2, 2), None)
        );
        assert_eq!(
            LookupTable::new(vec![0.0, 1.0], vec![0.0, f64::NAN], vec![0.0; 2])
                .unwrap_err()
                .field()
                .as_deref(),
            Some("chi_out_m[1]")
        );
        assert_eq!(
            LookupTable::new(vec![0.0, 2.0, 1.0], vec![0.0; 3], vec![0.0; 3])
                .unwrap_err()
                .field()
                .as_deref(),
            Some("theta_rad[2]")
        );
    }
}
