//! The endoscope types and the tools in the working channel, by name: what
//! a scenario and a calibration file say they are for. Their physics is the
//! plant's.

use serde::{Deserialize, Serialize};
use std::fmt;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum EndoscopeKind {
    Gastroscope,
    Colonoscope,
}

impl EndoscopeKind {
    pub const ALL: [EndoscopeKind; 2] = [EndoscopeKind::Gastroscope, EndoscopeKind::Colonoscope];

    /// Insertion-section (sheath) length of the model.
    pub fn length_m(self) -> f64 {
        match self {
            EndoscopeKind::Gastroscope => 1.0,
            EndoscopeKind::Colonoscope => 1.4,
        }
    }
}

impl fmt::Display for EndoscopeKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            EndoscopeKind::Gastroscope => "gastroscope",
            EndoscopeKind::Colonoscope => "colonoscope",
        })
    }
}

/// A tool in the working channel: it rubs on the tendons' neighbourhood
/// (more friction) and stiffens the bending section.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Tool {
    /// Biopsy forceps (simulated biopsy).
    BiopsyForceps,
    /// Snare (simulated EMR).
    Snare,
    /// Electrosurgical knife (simulated ESD).
    Knife,
}

impl Tool {
    pub const ALL: [Tool; 3] = [Tool::BiopsyForceps, Tool::Snare, Tool::Knife];
}

impl fmt::Display for Tool {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Tool::BiopsyForceps => "biopsy_forceps",
            Tool::Snare => "snare",
            Tool::Knife => "knife",
        })
    }
}

/// The largest batch seed: TOML integers are signed 64-bit, and every
/// subject must be writable into a scenario file to be rerun alone.
pub const MAX_BATCH_SEED: u64 = i64::MAX as u64;
