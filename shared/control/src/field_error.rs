//! What is wrong with a value read from a file (calibration, gains,
//! scenario): the message names the field by its full path, so a user finds
//! it in the file.

/// A field that is not what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FieldError {
    /// A number not finite or outside its range.
    #[error("{field}: {value} is outside [{min}, {max}]")]
    OutOfRange {
        field: String,
        value: f64,
        min: f64,
        max: f64,
    },
    /// Any other problem with one field.
    #[error("{field}: {problem}")]
    Invalid { field: String, problem: String },
    /// The text did not parse (the parser's message, with its line).
    #[error("{0}")]
    Parse(String),
    /// An error inside the named file or table.
    #[error("{within}: {error}")]
    In {
        within: String,
        error: Box<FieldError>,
    },
}

impl FieldError {
    pub fn invalid(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::Invalid {
            field: field.into(),
            problem: problem.into(),
        }
    }

    /// The same error with its field's path under `parent` (`dofs[0]` and
    /// `lookup` make `dofs[0].lookup`).
    pub fn field_in(self, parent: &str) -> Self {
        match self {
            Self::OutOfRange {
                field,
                value,
                min,
                max,
            } => Self::OutOfRange {
                field: format!("{parent}.{field}"),
                value,
                min,
                max,
            },
            Self::Invalid { field, problem } => Self::Invalid {
                field: format!("{parent}.{field}"),
                problem,
            },
            other => other,
        }
    }

    /// The same error said of file or table `within`.
    pub fn within(self, within: impl Into<String>) -> Self {
        Self::In {
            within: within.into(),
            error: Box::new(self),
        }
    }

    /// The field the error is about, with its full path, if it names one.
    pub fn field(&self) -> Option<&str> {
        match self {
            Self::OutOfRange { field, .. } | Self::Invalid { field, .. } => Some(field),
            Self::Parse(_) => None,
            Self::In { error, .. } => error.field(),
        }
    }
}

/// `v` finite and within `range`, or an error naming `name`: how every
/// number read from a file (calibration, gains, scenario) is checked.
pub fn check_range(
    name: &str,
    v: f64,
    range: std::ops::RangeInclusive<f64>,
) -> Result<(), FieldError> {
    if v.is_finite() && range.contains(&v) {
        Ok(())
    } else {
        let (min, max) = range.into_inner();
        Err(FieldError::OutOfRange {
            field: name.into(),
            value: v,
            min,
            max,
        })
    }
}
