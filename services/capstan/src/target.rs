//! Which running system a command talks to. On the deployed SBC `capstan
//! status` must find the services systemd runs (their domain and iceoryx2
//! folder are in `/etc/capstan/capstan.env`) without being told; in
//! development, the system `capstan up` started.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// The deployment's settings, read by every unit (`EnvironmentFile=`).
const DEPLOYED_ENV: &str = "/etc/capstan/capstan.env";
const DEFAULT_DOMAIN: &str = "capstan";

#[derive(clap::Args, Debug, Clone, Default)]
pub struct Target {
    /// The system's domain [default: $CAPSTAN_DOMAIN, else the deployed
    /// system's (/etc/capstan/capstan.env), else "capstan"].
    #[arg(long, global = true)]
    domain: Option<String>,
    /// The folder of its iceoryx2 files [default: $CAPSTAN_IPC_ROOT, else
    /// the deployed system's, else iceoryx2's own].
    #[arg(long, global = true)]
    ipc_root: Option<PathBuf>,
}

impl Target {
    /// Whether either option was given.
    pub fn given(&self) -> bool {
        self.domain.is_some() || self.ipc_root.is_some()
    }

    /// The domain named by the options, the environment, the deployment or
    /// the default, in that order.
    pub fn domain(&self) -> Result<node::Domain> {
        let deployed = deployed_settings(Path::new(DEPLOYED_ENV))?;
        let setting = |flag: Option<String>, key: &str| {
            flag.or_else(|| std::env::var(key).ok().filter(|v| !v.is_empty()))
                .or_else(|| lookup(&deployed, key))
        };
        let name =
            setting(self.domain.clone(), "CAPSTAN_DOMAIN").unwrap_or_else(|| DEFAULT_DOMAIN.into());
        let root = setting(
            self.ipc_root
                .as_ref()
                .map(|p| p.to_string_lossy().into_owned()),
            "CAPSTAN_IPC_ROOT",
        );
        let domain = node::Domain::new(&name)?;
        Ok(match root {
            Some(root) => {
                same_owner(Path::new(&root))?;
                domain.with_root(root)?
            }
            None => domain,
        })
    }
}

/// iceoryx2 shares its memory with the owner only (files of mode 0600): a
/// command run as another user than the system's sees its services but
/// never a sample. Say so instead.
fn same_owner(root: &Path) -> Result<()> {
    use std::os::unix::fs::MetadataExt;
    let Ok(meta) = std::fs::metadata(root) else {
        return Ok(()); // not running (yet): the command says what it misses
    };
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    if meta.uid() != me {
        bail!(
            "{}: the system there runs as uid {} and iceoryx2 shares its memory only with that user; run this as it (e.g. sudo -u capstan capstan ...)",
            root.display(),
            meta.uid()
        );
    }
    Ok(())
}

/// `KEY=VALUE` lines of an environment file (comments and blank lines
/// skipped); none when the file does not exist.
fn deployed_settings(path: &Path) -> Result<Vec<(String, String)>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(vec![]),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    Ok(parse_env(&text))
}

fn parse_env(text: &str) -> Vec<(String, String)> {
    text.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.trim().to_string(), v.trim().trim_matches('"').to_string()))
        .collect()
}

fn lookup(settings: &[(String, String)], key: &str) -> Option<String> {
    settings
        .iter()
        .rev()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.clone())
        .filter(|v| !v.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_deployment_environment_file() {
        let text = "# comment\nCAPSTAN_DOMAIN=plant\n\nCAPSTAN_IPC_ROOT=\"/run/capstan\"\nCAPSTAN_SCHEME=\n";
        let settings = parse_env(text);
        assert_eq!(
            lookup(&settings, "CAPSTAN_DOMAIN").as_deref(),
            Some("plant")
        );
        assert_eq!(
            lookup(&settings, "CAPSTAN_IPC_ROOT").as_deref(),
            Some("/run/capstan")
        );
        assert_eq!(lookup(&settings, "CAPSTAN_SCHEME"), None, "empty is unset");
        assert_eq!(lookup(&settings, "CAPSTAN_SEED"), None);
    }

    #[test]
    fn the_options_come_first() {
        let t = Target {
            domain: Some("mine".into()),
            ipc_root: Some("/run/mine".into()),
        };
        assert_eq!(t.domain().unwrap().name(), "mine");
        let bad = Target {
            domain: Some("no spaces".into()),
            ipc_root: None,
        };
        assert!(bad.domain().unwrap_err().to_string().contains("no spaces"));
    }
}
