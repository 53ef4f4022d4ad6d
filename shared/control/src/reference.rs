//! The paper's random smooth reference: waypoints at random intervals and
//! levels, joined by raised-cosine segments, so the tip reverses often but
//! never steps. Seeded, so every scheme sees the same reference.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReferenceShape {
    /// Lowest and highest distal displacement.
    pub min_m: f64,
    pub max_m: f64,
    /// Range of segment durations between waypoints.
    pub min_segment_s: f64,
    pub max_segment_s: f64,
    /// Smallest displacement between successive waypoints.
    pub min_step_m: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RandomSmoothReference {
    times_s: Vec<f64>,
    values_m: Vec<f64>,
}

impl RandomSmoothReference {
    /// Starts at rest at 0 (the tendon at pre-tension) and covers `duration_s`.
    pub fn new(shape: ReferenceShape, duration_s: f64, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut times_s, mut values_m) = (vec![0.0], vec![0.0]);
        let mut t = 0.0;
        while t <= duration_s {
            t += rng.gen_range(shape.min_segment_s..=shape.max_segment_s);
            let last = *values_m.last().unwrap_or(&0.0);
            let mut v = rng.gen_range(shape.min_m..=shape.max_m);
            for _ in 0..16 {
                if (v - last).abs() >= shape.min_step_m {
                    break;
                }
                v = rng.gen_range(shape.min_m..=shape.max_m);
            }
            times_s.push(t);
            values_m.push(v);
        }
        Self { times_s, values_m }
    }

    /// Value and rate at `t_s`.
    pub fn at(&self, t_s: f64) -> (f64, f64) {
        let i = self.times_s.partition_point(|&x| x <= t_s);
        if i == 0 {
            return (self.values_m[0], 0.0);
        }
        if i >= self.times_s.len() {
            return (*self.values_m.last().unwrap_or(&0.0), 0.0);
        }
        let (t0, t1) = (self.times_s[i - 1], self.times_s[i]);
        raised_cosine(self.values_m[i - 1], self.values_m[i], t_s - t0, t1 - t0)
    }
}

/// Value and rate `elapsed_s` into a move from `from` to `to` that lasts
/// `duration_s` and is at rest at both ends (half a cosine); `to` after it.
pub fn raised_cosine(from: f64, to: f64, elapsed_s: f64, duration_s: f64) -> (f64, f64) {
    if elapsed_s >= duration_s || duration_s <= 0.0 {
        return (to, 0.0);
    }
    let pi = std::f64::consts::PI;
    let phase = pi * elapsed_s.max(0.0) / duration_s;
    let value = from + (to - from) * 0.5 * (1.0 - phase.cos());
    let rate = (to - from) * 0.5 * phase.sin() * pi / duration_s;
    (value, rate)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape() -> ReferenceShape {
        ReferenceShape {
            min_m: 1e-3,
            max_m: 8e-3,
            min_segment_s: 0.8,
            max_segment_s: 2.0,
            min_step_m: 1.5e-3,
        }
    }

    #[test]
    fn smooth_bounded_and_reproducible() {
        let r = RandomSmoothReference::new(shape(), 40.0, 5);
        assert_eq!(r, RandomSmoothReference::new(shape(), 40.0, 5));
        let mut last = r.at(0.0).0;
        for k in 1..40_000 {
            let (v, rate) = r.at(k as f64 * 1e-3);
            assert!((-1e-12..=8e-3 + 1e-12).contains(&v));
            assert!((v - last).abs() < 0.05e-3, "no steps");
            assert!(
                (v - last - rate * 1e-3).abs() < 1e-6,
                "rate is the derivative"
            );
            last = v;
        }
    }
}

/// A reference recorded or written by hand: CSV rows of
/// `time_s,chi_ref_dof1_mm,chi_ref_dof2_mm` (a header row first, `#`
/// comments allowed), interpolated linearly and held after the last row.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvTrajectory {
    times_s: Vec<f64>,
    values_m: Vec<[f64; 2]>,
}

/// The widest displacement a CSV reference may ask for, mm.
const CSV_MAX_MM: f64 = 20.0;

/// What is wrong with a reference CSV, by line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CsvError {
    #[error("empty: expected a header and at least one row")]
    Empty,
    #[error("no rows: expected at least one after the header")]
    NoRows,
    #[error("line {line}: {problem}")]
    Line { line: usize, problem: String },
}

impl CsvError {
    fn at(line: usize, problem: String) -> Self {
        Self::Line { line, problem }
    }
}

impl CsvTrajectory {
    /// Parses the CSV text; errors name the line and what was expected.
    pub fn parse(text: &str) -> Result<Self, CsvError> {
        let mut rows = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        match rows.next() {
            Some((_, header))
                if header.replace(' ', "") == "time_s,chi_ref_dof1_mm,chi_ref_dof2_mm" => {}
            Some((n, other)) => {
                return Err(CsvError::at(
                    n,
                    format!("header {other:?}: expected time_s,chi_ref_dof1_mm,chi_ref_dof2_mm"),
                ))
            }
            None => return Err(CsvError::Empty),
        }
        let mut t = Self {
            times_s: vec![],
            values_m: vec![],
        };
        for (n, line) in rows {
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            let [time, a, b] = fields[..] else {
                return Err(CsvError::at(
                    n,
                    format!("{} fields: expected 3", fields.len()),
                ));
            };
            let number = |s: &str, what: &str| {
                s.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        CsvError::at(n, format!("{what} {s:?}: expected a finite number"))
                    })
            };
            let time_s = number(time, "time_s")?;
            if t.times_s.last().is_some_and(|&last| time_s <= last) {
                return Err(CsvError::at(
                    n,
                    format!("time_s {time_s}: expected later than the row before"),
                ));
            }
            let mut value = [0.0; 2];
            for (v, (s, name)) in value
                .iter_mut()
                .zip([(a, "chi_ref_dof1_mm"), (b, "chi_ref_dof2_mm")])
            {
                let mm = number(s, name)?;
                if !(-CSV_MAX_MM..=CSV_MAX_MM).contains(&mm) {
                    return Err(CsvError::at(
                        n,
                        format!("{name} {mm}: expected -{CSV_MAX_MM} to {CSV_MAX_MM} mm"),
                    ));
                }
                *v = mm * 1e-3;
            }
            t.times_s.push(time_s);
            t.values_m.push(value);
        }
        if t.times_s.is_empty() {
            return Err(CsvError::NoRows);
        }
        Ok(t)
    }

    /// Position and rate of each DOF at `t_s`.
    /// The last row's time, s: held after.
    pub fn duration_s(&self) -> f64 {
        self.times_s.last().copied().unwrap_or(0.0)
    }

    pub fn at(&self, t_s: f64) -> [(f64, f64); 2] {
        let i = self.times_s.partition_point(|&x| x <= t_s);
        if i == 0 || i == self.times_s.len() {
            let v = self.values_m[i.saturating_sub(1)];
            return v.map(|x| (x, 0.0));
        }
        let (t0, t1) = (self.times_s[i - 1], self.times_s[i]);
        let (v0, v1) = (self.values_m[i - 1], self.values_m[i]);
        let phase = (t_s - t0) / (t1 - t0);
        [0, 1].map(|d| {
            let rate = (v1[d] - v0[d]) / (t1 - t0);
            (v0[d] + (v1[d] - v0[d]) * phase, rate)
        })
    }
}

#[cfg(test)]
mod csv_tests {
    use super::*;

    #[test]
    fn rows_are_interpolated_with_their_rate_and_held_at_the_ends() {
        let t = CsvTrajectory::parse(
            "# a ramp\ntime_s,chi_ref_dof1_mm,chi_ref_dof2_mm\n0,2,3\n1,4,3\n",
        )
        .unwrap();
        let [(a, ra), (b, rb)] = t.at(0.5);
        assert!((a - 3e-3).abs() < 1e-12 && (ra - 2e-3).abs() < 1e-12);
        assert!((b - 3e-3).abs() < 1e-12 && rb == 0.0);
        assert_eq!(t.at(-1.0), [(2e-3, 0.0), (3e-3, 0.0)]);
        assert_eq!(t.at(9.0), [(4e-3, 0.0), (3e-3, 0.0)]);
    }

    #[test]
    fn bad_files_name_the_line_and_what_was_expected() {
        let cases = [
            ("", "empty"),
            ("t,a,b\n0,1,1", "line 1: header"),
            (
                "time_s,chi_ref_dof1_mm,chi_ref_dof2_mm\n0,1",
                "line 2: 2 fields",
            ),
            (
                "time_s,chi_ref_dof1_mm,chi_ref_dof2_mm\n0,x,1",
                "line 2: chi_ref_dof1_mm \"x\"",
            ),
            (
                "time_s,chi_ref_dof1_mm,chi_ref_dof2_mm\n0,1,1\n0,1,1",
                "line 3: time_s 0: expected later",
            ),
            (
                "time_s,chi_ref_dof1_mm,chi_ref_dof2_mm\n0,1,99",
                "line 2: chi_ref_dof2_mm 99",
            ),
            (
                "time_s,chi_ref_dof1_mm,chi_ref_dof2_mm\n0,NaN,1",
                "expected a finite number",
            ),
            ("time_s,chi_ref_dof1_mm,chi_ref_dof2_mm\n", "no rows"),
        ];
        for (text, expected) in cases {
            let err = CsvTrajectory::parse(text).unwrap_err().to_string();
            assert!(err.contains(expected), "{text:?}: {err}");
        }
    }
}
