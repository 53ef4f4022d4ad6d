//! A domain: one Capstan system's private namespace in iceoryx2 (a file
//! prefix and, optionally, its own root directory), so parallel systems and
//! parallel tests never see each other's services.

use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, Path, SemanticString};
use std::fmt;

/// Longest domain name: iceoryx2 file names must stay short.
const MAX_LEN: usize = 32;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Domain {
    name: String,
    root: Option<std::path::PathBuf>,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DomainError {
    #[error("domain {0:?}: expected 1-32 characters of a-z, A-Z, 0-9, '-' or '_'")]
    BadName(String),
    #[error("ipc root {0:?}: expected an absolute path of at most 255 bytes")]
    BadRoot(std::path::PathBuf),
}

impl Domain {
    pub fn new(name: &str) -> Result<Self, DomainError> {
        let ok = !name.is_empty()
            && name.len() <= MAX_LEN
            && name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
        if !ok {
            return Err(DomainError::BadName(name.into()));
        }
        Ok(Self {
            name: name.into(),
            root: None,
        })
    }

    /// The same domain with iceoryx2's files under `root` (an absolute path).
    pub fn with_root(mut self, root: impl Into<std::path::PathBuf>) -> Result<Self, DomainError> {
        let root = root.into();
        let text = root.to_string_lossy();
        if !root.is_absolute() || text.len() > 255 {
            return Err(DomainError::BadRoot(root));
        }
        self.root = Some(root);
        Ok(self)
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The iceoryx2 configuration of this domain.
    pub fn iceoryx_config(&self) -> Result<Config, DomainError> {
        let mut config = Config::default();
        let prefix = format!("capstan_{}_", self.name);
        config.global.prefix = FileName::new(prefix.as_bytes())
            .map_err(|_| DomainError::BadName(self.name.clone()))?;
        if let Some(root) = &self.root {
            let path = Path::new(root.to_string_lossy().as_bytes())
                .map_err(|_| DomainError::BadRoot(root.clone()))?;
            config.global.set_root_path(&path);
        }
        Ok(config)
    }
}

impl fmt::Display for Domain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name)
    }
}
