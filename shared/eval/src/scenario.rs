//! The experiment protocol as data. Units at this edge are mm, degrees and
//! seconds, and every field says which.

use control::reference::ReferenceShape;
use plant::{AdsParams, ConfigChange, ConfigSchedule, EndoscopeKind, Tool};
use serde::{Deserialize, Serialize};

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
    pub fn load(path: Option<&std::path::Path>) -> Result<Self, String> {
        let Some(path) = path else {
            return Ok(Self::paper());
        };
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("reading scenario file {}: {e}", path.display()))?;
        Self::from_toml(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Parses and validates a scenario file; errors name the field.
    pub fn from_toml(text: &str) -> Result<Self, String> {
        let s: Scenario = toml::from_str(text).map_err(|e| format!("scenario: {e}"))?;
        s.validate()?;
        Ok(s)
    }

    pub fn validate(&self) -> Result<(), String> {
        let check = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(format!("scenario: {name} = {v} is outside [{lo}, {hi}]"))
            }
        };
        check("duration_s", self.duration_s, 1.0, 3600.0)?;
        if let Some(b) = self.batch_seed.filter(|&b| b > plant::MAX_BATCH_SEED) {
            return Err(format!(
                "scenario: batch_seed = {b} is above {} (a TOML integer)",
                plant::MAX_BATCH_SEED
            ));
        }
        check("control_period_s", self.control_period_s, 1e-4, 1e-2)?;
        let c = &self.configuration;
        check(
            "configuration.initial_phi_l_deg",
            c.initial_phi_l_deg,
            0.0,
            720.0,
        )?;
        check("configuration.transition_s", c.transition_s, 0.01, 5.0)?;
        let mut last = 0.0;
        for (i, ch) in c.changes.iter().enumerate() {
            check(
                &format!("configuration.changes[{i}].at_s"),
                ch.at_s,
                last,
                self.duration_s,
            )?;
            check(
                &format!("configuration.changes[{i}].to_phi_l_deg"),
                ch.to_phi_l_deg,
                0.0,
                720.0,
            )?;
            last = ch.at_s + c.transition_s;
        }
        let r = &self.reference;
        check("reference.min_mm", r.min_mm, 0.0, 15.0)?;
        check("reference.max_mm", r.max_mm, r.min_mm + 0.1, 15.0)?;
        check("reference.min_segment_s", r.min_segment_s, 0.1, 60.0)?;
        check(
            "reference.max_segment_s",
            r.max_segment_s,
            r.min_segment_s,
            60.0,
        )?;
        check(
            "reference.min_step_mm",
            r.min_step_mm,
            0.0,
            r.max_mm - r.min_mm,
        )?;
        let a = &self.ads;
        check("ads.rate_hz", a.rate_hz, 1.0, 1000.0)?;
        check("ads.delay_s", a.delay_s, 0.0, 0.2)?;
        check("ads.theta_noise_deg", a.theta_noise_deg, 0.0, 10.0)?;
        check("ads.phi_l_noise_deg", a.phi_l_noise_deg, 0.0, 20.0)?;
        let k = &self.calibration;
        check(
            "calibration.feedforward_phi_l_deg",
            k.feedforward_phi_l_deg,
            0.0,
            720.0,
        )?;
        check(
            "calibration.adaptive_phi_l_deg",
            k.adaptive_phi_l_deg,
            0.0,
            720.0,
        )?;
        Ok(())
    }

    /// The scenario as TOML with every field commented with its unit.
    pub fn to_commented_toml(&self) -> String {
        let mut out = String::from("# Capstan scenario: the experiment protocol.\n");
        let mut field =
            |comment: &str, key: &str, value: String| push_field(&mut out, comment, key, &value);
        field(
            "run length, s",
            "duration_s",
            format!("{:?}", self.duration_s),
        );
        field(
            "control period, s",
            "control_period_s",
            format!("{:?}", self.control_period_s),
        );
        field(
            "endoscope type: \"gastroscope\" (L = 1 m) or \"colonoscope\" (L = 1.4 m)",
            "endoscope",
            format!("\"{}\"", self.endoscope),
        );
        field(
            "tool in the working channel: \"biopsy_forceps\", \"snare\" or \"knife\"",
            "tool",
            format!("\"{}\"", self.tool),
        );
        match self.batch_seed {
            Some(b) => field(
                "manufacturing batch of the endoscope (omit: the batch-mean endoscope)",
                "batch_seed",
                b.to_string(),
            ),
            None => field(
                "manufacturing batch of the endoscope, an integer from 0 to 2^63 - 1 (omitted: the batch-mean endoscope the calibration was made on; the study's JSON gives each subject's)",
                "# batch_seed",
                "1".into(),
            ),
        }
        let c = &self.configuration;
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
        let r = &self.reference;
        let a = &self.ads;
        let k = &self.calibration;
        let sections: [Section; 4] = [
            (
                "How the insertion tube is curled over time.",
                "configuration",
                vec![
                    (
                        "accumulated bend angle Phi_L at the start, deg",
                        "initial_phi_l_deg",
                        format!("{:?}", c.initial_phi_l_deg),
                    ),
                    (
                        "duration of one change, s",
                        "transition_s",
                        format!("{:?}", c.transition_s),
                    ),
                    (
                        "changes: onset at_s (s) and the new Phi_L to_phi_l_deg (deg)",
                        "changes",
                        format!("[\n{changes}]"),
                    ),
                ],
            ),
            (
                "The random smooth reference of the distal displacement, per DOF.",
                "reference",
                vec![
                    (
                        "lowest distal displacement, mm",
                        "min_mm",
                        format!("{:?}", r.min_mm),
                    ),
                    (
                        "highest distal displacement, mm",
                        "max_mm",
                        format!("{:?}", r.max_mm),
                    ),
                    (
                        "shortest segment between waypoints, s",
                        "min_segment_s",
                        format!("{:?}", r.min_segment_s),
                    ),
                    (
                        "longest segment between waypoints, s",
                        "max_segment_s",
                        format!("{:?}", r.max_segment_s),
                    ),
                    (
                        "smallest move between waypoints, mm",
                        "min_step_mm",
                        format!("{:?}", r.min_step_mm),
                    ),
                ],
            ),
            (
                "The angle-detecting system.",
                "ads",
                vec![
                    (
                        "offline sensing: \"imu\" (the emulated modules, fused as live) or \"model\"",
                        "sensing",
                        format!("{:?}", format!("{:?}", a.sensing).to_lowercase()),
                    ),
                    (
                        "rate the schemes are handed samples at, Hz",
                        "rate_hz",
                        format!("{:?}", a.rate_hz),
                    ),
                    (
                        "model: delay from sampling to delivery, s",
                        "delay_s",
                        format!("{:?}", a.delay_s),
                    ),
                    (
                        "model: bending-angle noise, one standard deviation, deg",
                        "theta_noise_deg",
                        format!("{:?}", a.theta_noise_deg),
                    ),
                    (
                        "model: Phi_L noise, one standard deviation, deg",
                        "phi_l_noise_deg",
                        format!("{:?}", a.phi_l_noise_deg),
                    ),
                ],
            ),
            (
                "Configurations of the offline identification.",
                "calibration",
                vec![
                    (
                        "Phi_L the feedforward scheme is identified at, deg",
                        "feedforward_phi_l_deg",
                        format!("{:?}", k.feedforward_phi_l_deg),
                    ),
                    (
                        "Phi_L the adaptive scheme starts from, deg",
                        "adaptive_phi_l_deg",
                        format!("{:?}", k.adaptive_phi_l_deg),
                    ),
                ],
            ),
        ];
        for (title, table, fields) in sections {
            out.push_str(&format!("\n# {title}\n[{table}]\n"));
            for (comment, key, value) in fields {
                push_field(&mut out, comment, key, &value);
            }
        }
        out
    }

    pub fn schedule(&self) -> ConfigSchedule {
        ConfigSchedule {
            initial_phi_l_deg: self.configuration.initial_phi_l_deg,
            changes: self
                .configuration
                .changes
                .iter()
                .map(|c| ConfigChange {
                    at_s: c.at_s,
                    to_phi_l_deg: c.to_phi_l_deg,
                })
                .collect(),
            transition_s: self.configuration.transition_s,
        }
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

    pub fn ads_params(&self) -> AdsParams {
        AdsParams {
            rate_hz: self.ads.rate_hz,
            delay_s: self.ads.delay_s,
            theta_noise_rad: self.ads.theta_noise_deg.to_radians(),
            phi_l_noise_rad: self.ads.phi_l_noise_deg.to_radians(),
            ..AdsParams::default()
        }
    }

    /// Onsets of the configuration changes.
    pub fn change_onsets_s(&self) -> Vec<f64> {
        self.configuration.changes.iter().map(|c| c.at_s).collect()
    }
}

/// A commented TOML table: its comment, its name and its fields
/// (comment, key, value).
type Section<'a> = (&'a str, &'a str, Vec<(&'a str, &'a str, String)>);

/// One TOML entry with its comment line above it.
fn push_field(out: &mut String, comment: &str, key: &str, value: &str) {
    out.push_str(&format!("# {comment}\n{key} = {value}\n"));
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
    fn errors_name_the_field() {
        let text = Scenario::paper().to_commented_toml();
        let bad = text.replace("duration_s = 40.0", "duration_s = -1.0");
        assert!(Scenario::from_toml(&bad)
            .unwrap_err()
            .contains("duration_s"));
        let unknown = text.replace("[ads]\n", "[ads]\nbogus_field = 1\n");
        assert!(Scenario::from_toml(&unknown)
            .unwrap_err()
            .contains("bogus_field"));
        let late = text.replace("at_s = 30.0", "at_s = 90.0");
        assert!(Scenario::from_toml(&late)
            .unwrap_err()
            .contains("changes[2].at_s"));
        let kind = text.replace("\"gastroscope\"\n", "\"bronchoscope\"\n");
        assert!(Scenario::from_toml(&kind)
            .unwrap_err()
            .contains("bronchoscope"));
        // A batch no scenario file could hold.
        let mut unwritable = Scenario::paper();
        unwritable.batch_seed = Some(plant::MAX_BATCH_SEED + 1);
        assert!(unwritable.validate().unwrap_err().contains("batch_seed"));
        unwritable.batch_seed = Some(plant::MAX_BATCH_SEED);
        assert_eq!(
            Scenario::from_toml(&unwritable.to_commented_toml()).unwrap(),
            unwritable
        );
    }
}
