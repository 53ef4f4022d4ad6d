//! Where the commands write their results. Every path is checked before
//! the run that fills it: a study, a tune or a live experiment is not lost
//! to a mistyped path at its end.

use crate::Outputs;
use anyhow::{Context, Result};
use std::path::Path;

impl Outputs {
    /// Fails now, naming the path, if the JSON file or the plots folder
    /// could not be written.
    pub fn check_writable(&self) -> Result<()> {
        if let Some(p) = &self.json {
            check_writable(p)?;
        }
        if let Some(dir) = &self.plots {
            check_folder(dir)?;
        }
        Ok(())
    }
}

/// Fails now, naming `path`, if a file could not be written there later.
/// Creates its folder; leaves an existing file as it is.
pub fn check_writable(path: &Path) -> Result<()> {
    create_parent(path)?;
    let existed = path.exists();
    std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(path)
        .with_context(|| format!("{} cannot be written", path.display()))?;
    if !existed {
        std::fs::remove_file(path).with_context(|| format!("removing {}", path.display()))?;
    }
    Ok(())
}

/// Fails now, naming `dir`, if files could not be written into it.
/// Creates it.
fn check_folder(dir: &Path) -> Result<()> {
    check_writable(&dir.join(".capstan-write-check"))
        .with_context(|| format!("the folder {} cannot be written", dir.display()))
}

pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    write_text(path, &(text + "\n"))
}

/// Writes `text` to `path`, creating its folder.
pub fn write_text(path: &Path, text: &str) -> Result<()> {
    create_parent(path)?;
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

fn create_parent(path: &Path) -> Result<()> {
    match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => std::fs::create_dir_all(dir)
            .with_context(|| format!("creating the folder {}", dir.display())),
        None => Ok(()),
    }
}
