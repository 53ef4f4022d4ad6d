//! Which of a device's axes and buttons do what, read from a TOML file:
//! axis numbers, inversion, scale and deadband for the stick, and the
//! deadman, clutch and mode buttons.

use serde::{Deserialize, Serialize};

/// One stick axis driving one DOF.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisMap {
    /// The device's axis number (`js_event.number`).
    pub axis: u8,
    /// Pushing forward reads negative on most gamepads.
    pub invert: bool,
    /// Full deflection's share of the motion scaling, in (0, 1].
    pub scale: f64,
    /// Deflection under this share of full travel reads as none, in [0, 0.5]:
    /// a released stick never rests exactly at centre.
    pub deadband: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mapping {
    /// Drives the first DOF.
    pub x: AxisMap,
    /// Drives the second DOF.
    pub y: AxisMap,
    /// Held while the tip may move.
    pub deadman_button: u8,
    /// Held while the stick re-centres.
    pub clutch_button: u8,
    /// Pressed to toggle between rate and position mode.
    pub mode_button: Option<u8>,
}

/// A mapping file that could not be read, or is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MappingFileError {
    #[error("reading the teleop mapping {file}: {reason}")]
    Read { file: String, reason: String },
    #[error("{file}: {error}")]
    Invalid { file: String, error: MappingError },
}

/// What is wrong with a mapping file, by field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MappingError {
    #[error("teleop mapping: {0}")]
    Parse(String),
    #[error("teleop mapping: {field}: {value} is outside {expected}")]
    OutOfRange {
        field: String,
        value: f64,
        expected: &'static str,
    },
    #[error("teleop mapping: {field}: button {button} is also {other}")]
    SharedButton {
        field: &'static str,
        button: u8,
        other: &'static str,
    },
    #[error("teleop mapping: y.axis: axis {0} is also x.axis")]
    SharedAxis(u8),
}

impl Mapping {
    /// A generic gamepad (the Linux `xpad` layout): the left stick, the
    /// left shoulder button as deadman, the right one as clutch, A toggles
    /// the mode.
    pub fn generic_gamepad() -> Self {
        let stick = |axis, invert| AxisMap {
            axis,
            invert,
            scale: 1.0,
            deadband: 0.08,
        };
        Self {
            x: stick(0, false),
            y: stick(1, true),
            deadman_button: 4,
            clutch_button: 5,
            mode_button: Some(0),
        }
    }

    /// The terminal keyboard (`capstan teleop --keys`): the arrows as axes
    /// 0 and 1, space as deadman (button 0), `c` as clutch (1), `m` as
    /// mode (2). A key is all or nothing, so no deadband.
    pub fn keyboard() -> Self {
        let arrows = |axis| AxisMap {
            axis,
            invert: false,
            scale: 0.5,
            deadband: 0.0,
        };
        Self {
            x: arrows(0),
            y: arrows(1),
            deadman_button: 0,
            clutch_button: 1,
            mode_button: Some(2),
        }
    }

    /// The mapping file at `path`, or the generic gamepad's without one.
    pub fn load(path: Option<&std::path::Path>) -> Result<Self, MappingFileError> {
        let Some(path) = path else {
            return Ok(Self::generic_gamepad());
        };
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| MappingFileError::Read {
            file: file.clone(),
            reason: e.to_string(),
        })?;
        Self::from_toml(&text).map_err(|error| MappingFileError::Invalid { file, error })
    }

    pub fn from_toml(text: &str) -> Result<Self, MappingError> {
        let m: Self = toml::from_str(text).map_err(|e| MappingError::Parse(e.to_string()))?;
        m.validate()?;
        Ok(m)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a mapping always serialises")
    }

    pub fn validate(&self) -> Result<(), MappingError> {
        for (name, a) in [("x", &self.x), ("y", &self.y)] {
            let range = |field: &str, value: f64, ok: bool, expected| match ok && value.is_finite()
            {
                true => Ok(()),
                false => Err(MappingError::OutOfRange {
                    field: format!("{name}.{field}"),
                    value,
                    expected,
                }),
            };
            range("scale", a.scale, a.scale > 0.0 && a.scale <= 1.0, "(0, 1]")?;
            range(
                "deadband",
                a.deadband,
                (0.0..=0.5).contains(&a.deadband),
                "[0, 0.5]",
            )?;
        }
        if self.x.axis == self.y.axis {
            return Err(MappingError::SharedAxis(self.y.axis));
        }
        let buttons = [
            ("deadman_button", Some(self.deadman_button)),
            ("clutch_button", Some(self.clutch_button)),
            ("mode_button", self.mode_button),
        ];
        for (i, (field, b)) in buttons.iter().enumerate() {
            let Some(b) = b else { continue };
            if let Some((other, _)) = buttons[..i].iter().find(|(_, o)| *o == Some(*b)) {
                return Err(MappingError::SharedButton {
                    field,
                    button: *b,
                    other,
                });
            }
        }
        Ok(())
    }

    /// The deflection `value` (-32767..=32767) of `axis` gives, after
    /// inversion, deadband and scale, in [-1, 1]; `None` for an axis not
    /// mapped. Past the deadband the deflection rises from 0, so the
    /// motion starts without a step.
    pub fn deflection(&self, axis: u8, value: i16) -> Option<(usize, f64)> {
        let (dof, a) = [&self.x, &self.y]
            .into_iter()
            .enumerate()
            .find(|(_, a)| a.axis == axis)?;
        let raw = (f64::from(value) / 32767.0).clamp(-1.0, 1.0);
        let raw = if a.invert { -raw } else { raw };
        let beyond = ((raw.abs() - a.deadband) / (1.0 - a.deadband)).max(0.0);
        Some((dof, raw.signum() * beyond * a.scale))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_files_are_the_defaults() {
        let file = |name: &str| {
            let path = format!("{}/../../data/teleop/{name}", env!("CARGO_MANIFEST_DIR"));
            Mapping::from_toml(&std::fs::read_to_string(&path).unwrap()).unwrap()
        };
        assert_eq!(file("gamepad.toml"), Mapping::generic_gamepad());
        assert_eq!(file("keyboard.toml"), Mapping::keyboard());
    }

    #[test]
    fn the_defaults_are_valid_and_round_trip() {
        for m in [Mapping::generic_gamepad(), Mapping::keyboard()] {
            m.validate().unwrap();
            assert_eq!(Mapping::from_toml(&m.to_toml()).unwrap(), m);
        }
    }

    #[test]
    fn a_bad_mapping_names_its_field() {
        let m = Mapping::generic_gamepad().to_toml();
        let err = |text: &str| Mapping::from_toml(text).unwrap_err().to_string();
        let e = err(&m.replacen("deadband = 0.08", "deadband = 0.9", 1));
        assert!(e.contains("x.deadband") && e.contains("0.9"), "{e}");
        let e = err(&m.replace("scale = 1.0", "scale = nan"));
        assert!(e.contains("x.scale"), "{e}");
        let e = err(&m.replace("clutch_button = 5", "clutch_button = 4"));
        assert!(
            e.contains("clutch_button") && e.contains("deadman_button"),
            "{e}"
        );
        let e = err(&m.replace("deadman_button", "deadman"));
        assert!(e.contains("deadman"), "{e}");
        let e = err(&m.replacen("axis = 0", "axis = 1", 1));
        assert!(e.contains("y.axis"), "{e}");
    }

    #[test]
    fn deflection_has_its_deadband_inversion_and_scale() {
        let m = Mapping::generic_gamepad();
        assert_eq!(m.deflection(0, 32767), Some((0, 1.0)));
        assert_eq!(m.deflection(1, 32767), Some((1, -1.0)));
        assert_eq!(m.deflection(0, 2000), Some((0, 0.0)));
        let (_, just_past) = m.deflection(0, (0.09 * 32767.0) as i16).unwrap();
        assert!(just_past > 0.0 && just_past < 0.02, "{just_past}");
        assert_eq!(m.deflection(7, 100), None);
        let k = Mapping::keyboard();
        assert_eq!(k.deflection(0, -32767), Some((0, -0.5)));
    }
}
