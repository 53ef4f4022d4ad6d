//! Service configuration files: TOML into a `#[serde(deny_unknown_fields)]`
//! type, so a misspelt or unknown field is an error that names it.

use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("config {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("config {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("config {path}: {field}: {message}")]
    Invalid {
        path: PathBuf,
        field: String,
        message: String,
    },
}

/// Reads and parses `path`; `validate` checks ranges and returns the
/// offending field and why.
pub fn load_toml<T: DeserializeOwned>(
    path: &Path,
    validate: impl FnOnce(&T) -> Result<(), (String, String)>,
) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.into(),
        source,
    })?;
    let value: T = toml::from_str(&text).map_err(|e| ConfigError::Parse {
        path: path.into(),
        message: e.to_string(),
    })?;
    validate(&value).map_err(|(field, message)| ConfigError::Invalid {
        path: path.into(),
        field,
        message,
    })?;
    Ok(value)
}

/// A command-line number within `[min, max]` (a `clap` value parser);
/// the error says what was expected.
pub fn parse_in_range(
    text: &str,
    min: f64,
    max: f64,
    what: &'static str,
) -> Result<f64, RangeError> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && (min..=max).contains(&v) => Ok(v),
        _ => Err(RangeError {
            text: text.into(),
            what,
            min,
            max,
        }),
    }
}

/// A command-line number that is not one or is out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{text:?}: expected {what}, {min} to {max}")]
pub struct RangeError {
    pub text: String,
    pub what: &'static str,
    pub min: f64,
    pub max: f64,
}
