//! The experiment protocol as data. Units at this edge are mm, degrees and
//! seconds, and every field says which.

use crate::endoscope::{EndoscopeKind, Tool, MAX_BATCH_SEED};
use crate::SetupError;
use control::reference::{RandomSmoothReference, ReferenceShape};
use control::FieldError;
use serde::{Deserialize, Serialize};
use std::ops::RangeInclusive;

/// The endoscopes gains are tuned on: eight batches, none of them the
/// batch-mean endoscope that the calibration and the evaluation use. On one
/// alone the search fitted each scheme's adaptation to that endoscope; on
/// four, feedforward's loop gains still swung with the draw.
pub const TUNING_BATCH_SEEDS: [u64; 8] = [7, 8, 9, 10, 11, 12, 13, 14];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub duration_s: f64,
    pub control_period_s: f64,
    pub endoscope: EndoscopeKind,
    pub tool: Tool,
    /// Manufacturing batch of the endoscope; absent: the batch-mean
    /// endoscope the calibration was made on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub batch_seed: Option<u64>,
    pub configuration: Configuration,
    pub reference: ReferenceSpec,
    pub ads: AdsSpec,
    pub calibration: CalibrationSpec,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Configuration {
    pub initial_phi_l_deg: f64,
    pub transition_s: f64,
    pub changes: Vec<Change>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Change {
    pub at_s: f64,
    pub to_phi_l_deg: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSpec {
    pub min_mm: f64,
    pub max_mm: f64,
    pub min_segment_s: f64,
    pub max_segment_s: f64,
    pub min_step_mm: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdsSpec {
    /// How offline runs sense the shape (the live system always reads the
    /// modules). Files without it mean the measurement model.
    #[serde(default)]
    pub sensing: Sensing,
    pub rate_hz: f64,
    pub delay_s: f64,
    pub theta_noise_deg: f64,
    pub phi_l_noise_deg: f64,
    /// The emulated modules' samples reach the schemes this long after the
    /// bus read (live, `ads` takes 1.2-1.3 ms to read and publish, and the
    /// controller takes a sample at its next cycle). Files without it: 0,
    /// the bus read as instant.
    #[serde(default)]
    pub delivery_s: f64,
}

/// The angle-detecting system offline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sensing {
    /// The emulated MPU-9250 modules read through the driver and fused by
    /// the `ads` pipeline at 200 Hz, as live; handed to the schemes at
    /// `rate_hz`. `delay_s` and the noise fields do not apply.
    Imu,
    /// The measurement model: truth at `rate_hz`, after `delay_s`, with
    /// the noise below.
    #[default]
    Model,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationSpec {
    pub feedforward_phi_l_deg: f64,
    pub adaptive_phi_l_deg: f64,
}

impl Scenario {
    /// The paper's protocol: 40 s, L = 1 m (gastroscope),
    /// `Phi_L` 160 -> 90 -> 45 -> 180 deg.
    pub fn paper() -> Self {
        Self {
            duration_s: 40.0,
            control_period_s: 1e-3,
            endoscope: EndoscopeKind::Gastroscope,
            tool: Tool::BiopsyForceps,
            batch_seed: None,
            configuration: Configuration {
                initial_phi_l_deg: 160.0,
                transition_s: 0.4,
                changes: vec![
                    Change {
                        at_s: 10.0,
                        to_phi_l_deg: 90.0,
                    },
                    Change {
                        at_s: 20.0,
                        to_phi_l_deg: 45.0,
                    },
                    Change {
                        at_s: 30.0,
                        to_phi_l_deg: 180.0,
                    },
                ],
            },
            reference: ReferenceSpec {
                min_mm: 1.0,
                max_mm: 7.0,
                min_segment_s: 0.8,
                max_segment_s: 2.0,
                min_step_mm: 1.5,
            },
            // The paper's ADS: three MPU-9250 modules read at 10-12 Hz.
            ads: AdsSpec {
                sensing: Sensing::Imu,
                rate_hz: 12.0,
                delay_s: 0.06,
                theta_noise_deg: 0.5,
                phi_l_noise_deg: 1.5,
                // As live (see `AdsSpec::delivery_s`).
                delivery_s: 0.0017,
            },
            calibration: CalibrationSpec {
                feedforward_phi_l_deg: 160.0,
                adaptive_phi_l_deg: 180.0,
            },
        }
    }

    /// The scenario gains are tuned on: another schedule, batch and length
    /// (the caller uses other seeds), so no scheme is tuned on the test.
    pub fn tuning() -> Self {
        Self::tuning_for(&Self::paper())
    }

    /// The tuning scenario for an evaluation scenario: its endoscope type,
    /// tool, ADS and calibration, with the tuning schedule, on the first of
    /// the tuning batches (the tuner runs it on each of them).
    pub fn tuning_for(evaluation: &Scenario) -> Self {
        let mut s = evaluation.clone();
        s.duration_s = 30.0;
        s.batch_seed = Some(TUNING_BATCH_SEEDS[0]);
        s.configuration = Configuration {
            initial_phi_l_deg: 120.0,
            transition_s: 0.3,
            changes: vec![
                Change {
                    at_s: 8.0,
                    to_phi_l_deg: 200.0,
                },
                Change {
                    at_s: 15.0,
                    to_phi_l_deg: 70.0,
                },
                Change {
                    at_s: 23.0,
                    to_phi_l_deg: 140.0,
                },
            ],
        };
        s
    }

    /// The scenario in the file at `path`, or the paper's protocol without
    /// one; errors name the file and the field.
    pub fn load(path: Option<&std::path::Path>) -> Result<Self, SetupError> {
        let Some(path) = path else {
            return Ok(Self::paper());
        };
        let text = crate::read_file("scenario file", path)?;
        Self::from_toml(&text).map_err(|e| SetupError::from(e).in_file(path))
    }

    /// Parses and validates a scenario file; errors name the field.
    pub fn from_toml(text: &str) -> Result<Self, FieldError> {
        let s: Scenario = toml::from_str(text)
            .map_err(|e| FieldError::Parse(e.to_string()).within("scenario"))?;
        s.validate()?;
        Ok(s)
    }

    pub fn validate(&self) -> Result<(), FieldError> {
        for table in self.tables() {
            for entry in &table.entries {
                entry.check(table.name)?;
            }
        }
        if let Some(b) = self.batch_seed.filter(|&b| b > MAX_BATCH_SEED) {
            return Err(FieldError::invalid(
                "batch_seed",
                format!("{b} is above {MAX_BATCH_SEED} (a TOML integer)"),
            )
            .within("scenario"));
        }
        let c = &self.configuration;
        let mut earliest_s = 0.0;
        for (i, ch) in c.changes.iter().enumerate() {
            let change = |field, value, range, by| {
                let name = format!("configuration.changes[{i}].{field}");
                control::check_range(&name, value, range)
                    .map_err(|e| bounded(e, by).within("scenario"))
            };
            let after = match i {
                0 => "duration_s".to_string(),
                _ => format!(
                    "configuration.changes[{}].at_s + configuration.transition_s and duration_s",
                    i - 1
                ),
            };
            change("at_s", ch.at_s, earliest_s..=self.duration_s, Some(&after))?;
            change("to_phi_l_deg", ch.to_phi_l_deg, PHI_L_DEG, None)?;
            earliest_s = ch.at_s + c.transition_s;
        }
        Ok(())
    }

    /// The scenario as TOML with every field commented with its unit.
    pub fn to_commented_toml(&self) -> String {
        let mut out = String::from("# Capstan scenario: the experiment protocol.\n");
        for table in self.tables() {
            if let Some(name) = table.name {
                out.push_str(&format!("\n# {}\n[{name}]\n", table.title));
            }
            for e in &table.entries {
                out.push_str(&format!("# {}\n{} = {}\n", e.comment, e.key, e.value));
            }
        }
        out
    }

    /// Every field of the file, in its order: the one place each is named,
    /// commented and given its range, for the file and for its checks.
    fn tables(&self) -> [Table; 5] {
        let c = &self.configuration;
        let r = &self.reference;
        let a = &self.ads;
        let k = &self.calibration;
        let batch_seed = match self.batch_seed {
            Some(b) => Entry::text(
                "batch_seed",
                "manufacturing batch of the endoscope (omit: the batch-mean endoscope)",
                b.to_string(),
            ),
            None => Entry::text(
                "# batch_seed",
                "manufacturing batch of the endoscope, an integer from 0 to 2^63 - 1 (omitted: the batch-mean endoscope the calibration was made on; the study's JSON gives each subject's)",
                "1".into(),
            ),
        };
        let changes: String = c
            .changes
            .iter()
            .map(|ch| {
                format!(
                    "    {{ at_s = {:?}, to_phi_l_deg = {:?} }},\n",
                    ch.at_s, ch.to_phi_l_deg
                )
            })
            .collect();
        [
            Table {
                title: "",
                name: None,
                entries: vec![
                    Entry::number("duration_s", "run length, s", self.duration_s, 1.0..=3600.0),
                    Entry::number(
                        "control_period_s",
                        "control period, s",
                        self.control_period_s,
                        1e-4..=1e-2,
                    ),
                    Entry::text(
                        "endoscope",
                        "endoscope type: \"gastroscope\" (L = 1 m) or \"colonoscope\" (L = 1.4 m)",
                        format!("\"{}\"", self.endoscope),
                    ),
                    Entry::text(
                        "tool",
                        "tool in the working channel: \"biopsy_forceps\", \"snare\" or \"knife\"",
                        format!("\"{}\"", self.tool),
                    ),
                    batch_seed,
                ],
            },
            Table {
                title: "How the insertion tube is curled over time.",
                name: Some("configuration"),
                entries: vec![
                    Entry::number(
                        "initial_phi_l_deg",
                        "accumulated bend angle Phi_L at the start, deg",
                        c.initial_phi_l_deg,
                        PHI_L_DEG,
                    ),
                    Entry::number(
                        "transition_s",
                        "duration of one change, s",
                        c.transition_s,
                        0.01..=5.0,
                    ),
                    Entry::text(
                        "changes",
                        "changes: onset at_s (s) and the new Phi_L to_phi_l_deg (deg)",
                        format!("[\n{changes}]"),
                    ),
                ],
            },
            Table {
                title: "The random smooth reference of the distal displacement, per DOF.",
                name: Some("reference"),
                entries: vec![
                    Entry::number("min_mm", "lowest distal displacement, mm", r.min_mm, 0.0..=15.0),
                    Entry::number(
                        "max_mm",
                        "highest distal displacement, mm",
                        r.max_mm,
                        r.min_mm + 0.1..=15.0,
                    )
                    .bounded_by("reference.min_mm"),
                    Entry::number(
                        "min_segment_s",
                        "shortest segment between waypoints, s",
                        r.min_segment_s,
                        0.1..=60.0,
                    ),
                    Entry::number(
                        "max_segment_s",
                        "longest segment between waypoints, s",
                        r.max_segment_s,
                        r.min_segment_s..=60.0,
                    )
                    .bounded_by("reference.min_segment_s"),
                    Entry::number(
                        "min_step_mm",
                        "smallest move between waypoints, mm",
                        r.min_step_mm,
                        0.0..=r.max_mm - r.min_mm,
                    )
                    .bounded_by("reference.max_mm - reference.min_mm"),
                ],
            },
            Table {
                title: "The angle-detecting system.",
                name: Some("ads"),
                entries: vec![
                    Entry::text(
                        "sensing",
                        "offline sensing: \"imu\" (the emulated modules, fused as live) or \"model\"",
                        format!("{:?}", format!("{:?}", a.sensing).to_lowercase()),
                    ),
                    Entry::number(
                        "rate_hz",
                        "rate the schemes are handed samples at, Hz",
                        a.rate_hz,
                        1.0..=1000.0,
                    ),
                    Entry::number(
                        "delay_s",
                        "model: delay from sampling to delivery, s",
                        a.delay_s,
                        0.0..=0.2,
                    ),
                    Entry::number(
                        "delivery_s",
                        "imu: from the modules' read to the schemes, s (0: instant; 0.0017: as live, ads reading and publishing, the controller picking up)",
                        a.delivery_s,
                        0.0..=0.05,
                    ),
                    Entry::number(
                        "theta_noise_deg",
                        "model: bending-angle noise, one standard deviation, deg",
                        a.theta_noise_deg,
                        0.0..=10.0,
                    ),
                    Entry::number(
                        "phi_l_noise_deg",
                        "model: Phi_L noise, one standard deviation, deg",
                        a.phi_l_noise_deg,
                        0.0..=20.0,
                    ),
                ],
            },
            Table {
                title: "Configurations of the offline identification.",
                name: Some("calibration"),
                entries: vec![
                    Entry::number(
                        "feedforward_phi_l_deg",
                        "Phi_L the feedforward scheme is identified at, deg",
                        k.feedforward_phi_l_deg,
                        PHI_L_DEG,
                    ),
                    Entry::number(
                        "adaptive_phi_l_deg",
                        "Phi_L the adaptive scheme starts from, deg",
                        k.adaptive_phi_l_deg,
                        PHI_L_DEG,
                    ),
                ],
            },
        ]
    }

    pub fn reference_shape(&self) -> ReferenceShape {
        let r = &self.reference;
        ReferenceShape {
            min_m: r.min_mm * 1e-3,
            max_m: r.max_mm * 1e-3,
            min_segment_s: r.min_segment_s,
            max_segment_s: r.max_segment_s,
            min_step_m: r.min_step_mm * 1e-3,
        }
    }

    /// The per-DOF references of a run with `seed`: every scheme run with
    /// the same seed sees the same reference.
    pub fn references(&self, seed: u64) -> [RandomSmoothReference; 2] {
        [0, 1].map(|d| {
            RandomSmoothReference::new(
                self.reference_shape(),
                self.duration_s,
                reference_seed(seed, d),
            )
        })
    }

    /// Onsets of the configuration changes.
    pub fn change_onsets_s(&self) -> Vec<f64> {
        self.configuration.changes.iter().map(|c| c.at_s).collect()
    }
}

/// The seed of DOF `dof`'s reference, derived from the run's one seed.
fn reference_seed(seed: u64, dof: u64) -> u64 {
    seed.wrapping_mul(0x9e37_79b9_7f4a_7c15)
        .wrapping_add(dof + 1)
}

/// The range of every `Phi_L` in a scenario, deg.
const PHI_L_DEG: RangeInclusive<f64> = 0.0..=720.0;

/// A TOML table of the scenario file (`name` `None`: the top level).
struct Table {
    title: &'static str,
    name: Option<&'static str>,
    entries: Vec<Entry>,
}

/// One field: its comment line, key and value as written, and the range a
/// number must lie in (other fields are checked by serde or apart).
struct Entry {
    key: &'static str,
    comment: &'static str,
    value: String,
    number: Option<(f64, RangeInclusive<f64>)>,
    /// The other fields the range follows from, named in the error: a
    /// bound the user did not write is found by what set it.
    bounded_by: Option<&'static str>,
}

impl Entry {
    fn number(
        key: &'static str,
        comment: &'static str,
        value: f64,
        range: RangeInclusive<f64>,
    ) -> Self {
        Self {
            key,
            comment,
            value: format!("{value:?}"),
            number: Some((value, range)),
            bounded_by: None,
        }
    }

    fn text(key: &'static str, comment: &'static str, value: String) -> Self {
        Self {
            key,
            comment,
            value,
            number: None,
            bounded_by: None,
        }
    }

    fn bounded_by(self, fields: &'static str) -> Self {
        Self {
            bounded_by: Some(fields),
            ..self
        }
    }

    /// A number outside its range is an error that names the field.
    fn check(&self, table: Option<&str>) -> Result<(), FieldError> {
        let Some((v, range)) = self.number.clone() else {
            return Ok(());
        };
        let name = match table {
            Some(t) => format!("{t}.{}", self.key),
            None => self.key.to_string(),
        };
        control::check_range(&name, v, range)
            .map_err(|e| bounded(e, self.bounded_by).within("scenario"))
    }
}

/// `error`, saying which fields its range follows from.
fn bounded(error: FieldError, by: Option<&str>) -> FieldError {
    match (error, by) {
        (
            FieldError::OutOfRange {
                field,
                value,
                min,
                max,
            },
            Some(by),
        ) => FieldError::invalid(
            field,
            format!("{value} is outside [{min}, {max}], a range set by {by}"),
        ),
        (error, _) => error,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commented_toml_round_trips_and_comments_every_field() {
        let s = Scenario::paper();
        let text = s.to_commented_toml();
        assert_eq!(Scenario::from_toml(&text).unwrap(), s);
        let lines: Vec<_> = text.lines().collect();
        for (i, l) in lines.iter().enumerate() {
            if l.contains(" = ") && !l.starts_with('#') && !l.starts_with(' ') {
                assert!(lines[i - 1].starts_with('#'), "field without comment: {l}");
            }
        }
        let tuning = Scenario::tuning();
        assert_eq!(
            Scenario::from_toml(&tuning.to_commented_toml()).unwrap(),
            tuning
        );
    }

    #[test]
    fn every_number_out_of_range_is_an_error_that_names_it() {
        let s = Scenario::paper();
        let text = s.to_commented_toml();
        for table in s.tables() {
            let from = table
                .name
                .map_or(0, |n| text.find(&format!("\n[{n}]\n")).unwrap());
            for e in table.entries.iter().filter(|e| e.number.is_some()) {
                let line = format!("\n{} = {}\n", e.key, e.value);
                let at = from + text[from..].find(&line).unwrap();
                let bad = format!(
                    "{}\n{} = nan\n{}",
                    &text[..at],
                    e.key,
                    &text[at + line.len()..]
                );
                let named = match table.name {
                    Some(t) => format!("scenario: {t}.{}: NaN is outside", e.key),
                    None => format!("scenario: {}: NaN is outside", e.key),
                };
                let err = Scenario::from_toml(&bad).unwrap_err().to_string();
                assert!(err.contains(&named), "{err}: expected {named}");
            }
        }
    }

    #[test]
    fn errors_name_the_field() {
        let text = Scenario::paper().to_commented_toml();
        let bad = text.replace("duration_s = 40.0", "duration_s = -1.0");
        assert!(Scenario::from_toml(&bad)
            .unwrap_err()
            .to_string()
            .contains("duration_s"));
        let unknown = text.replace("[ads]\n", "[ads]\nbogus_field = 1\n");
        assert!(Scenario::from_toml(&unknown)
            .unwrap_err()
            .to_string()
            .contains("bogus_field"));
        let late = text.replace("at_s = 30.0", "at_s = 90.0");
        assert!(Scenario::from_toml(&late)
            .unwrap_err()
            .to_string()
            .contains("changes[2].at_s"));
        let kind = text.replace("\"gastroscope\"\n", "\"bronchoscope\"\n");
        assert!(Scenario::from_toml(&kind)
            .unwrap_err()
            .to_string()
            .contains("bronchoscope"));
        // A batch no scenario file could hold.
        let mut unwritable = Scenario::paper();
        unwritable.batch_seed = Some(MAX_BATCH_SEED + 1);
        assert!(unwritable
            .validate()
            .unwrap_err()
            .to_string()
            .contains("batch_seed"));
        unwritable.batch_seed = Some(MAX_BATCH_SEED);
        assert_eq!(
            Scenario::from_toml(&unwritable.to_commented_toml()).unwrap(),
            unwritable
        );
    }
}
