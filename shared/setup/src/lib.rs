//! What a run is set up with, live or offline: the scenario (the protocol
//! as data), the calibration file `capstan calibrate` writes, and the gains
//! `capstan tune` shipped. The runtime processes need these and nothing of
//! the study, so they live apart from it.

pub mod calibration_file;
pub mod endoscope;
pub mod gains;
pub mod scenario;

pub use calibration_file::CalibrationFile;
pub use endoscope::{EndoscopeKind, Tool, MAX_BATCH_SEED};
pub use scenario::Scenario;

use std::path::{Path, PathBuf};

/// Why a scenario or calibration file cannot be used; the message names the
/// file and the field.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// (The I/O error is part of the message, not a source, so that
    /// `{:#}` does not repeat it.)
    #[error("reading {what} {}: {io}", path.display())]
    Read {
        what: &'static str,
        path: PathBuf,
        io: std::io::Error,
    },
    /// An error in the file named.
    #[error("{file}: {error}")]
    InFile {
        file: String,
        error: Box<SetupError>,
    },
    #[error(transparent)]
    Field(#[from] control::FieldError),
    #[error(transparent)]
    Modules(#[from] ads::CalibrationError),
    #[error("the calibration was made for a {:?} with {:?}, the scenario runs a {:?} with {:?}: run `capstan calibrate` for it", made_for.0, made_for.1, scenario.0, scenario.1)]
    MadeForOther {
        made_for: (EndoscopeKind, Tool),
        scenario: (EndoscopeKind, Tool),
    },
    #[error("the calibration identified the {scheme} model at {have_deg:.1} deg, the scenario wants {want_deg} deg")]
    IdentifiedElsewhere {
        scheme: &'static str,
        have_deg: f64,
        want_deg: f64,
    },
}

impl SetupError {
    /// The same error said of `file`.
    pub fn in_file(self, file: impl AsRef<Path>) -> Self {
        Self::InFile {
            file: file.as_ref().display().to_string(),
            error: Box::new(self),
        }
    }
}

fn read_file(what: &'static str, path: &Path) -> Result<String, SetupError> {
    std::fs::read_to_string(path).map_err(|io| SetupError::Read {
        what,
        path: path.into(),
        io,
    })
}
