//! The file where `ads` keeps what its modules learnt (their gyro biases),
//! so that a restarted service carries on from it: written once a second,
//! atomically, and read at start. A missing file starts afresh; a bad, too
//! old or other boot's one too, with a warning that says why.

use ads::fusion::LearntBias;
use ads::learnt::LearntState;
use ads::pipeline::Pipeline;
use embedded_hal::i2c::I2c;
use std::path::{Path, PathBuf};

pub struct StateFile {
    path: PathBuf,
    learnt: LearntState,
    /// The last write failed (logged once until one succeeds).
    failing: bool,
}

impl StateFile {
    /// The state at `path`, its usable biases handed to `pipeline`.
    pub fn resume<D: I2c>(path: &Path, pipeline: &mut Pipeline<D>) -> Self {
        let learnt = load(path).unwrap_or_else(|e| {
            tracing::warn!("ignoring the state file {}: {e}", path.display());
            LearntState::default()
        });
        let (biases, refused) = learnt.resumable(node::monotonic_ns(), pipeline.bias_params());
        for why in refused {
            tracing::warn!("not resuming from {}: {why}", path.display());
        }
        let modules = biases.iter().flatten().count();
        if modules > 0 {
            tracing::info!(file = %path.display(), modules, "resuming the modules' learnt gyro biases");
        }
        pipeline.resume(biases);
        Self {
            path: path.to_path_buf(),
            learnt,
            failing: false,
        }
    }

    /// Writes what the modules have learnt by `now_ns`; a module with
    /// nothing now keeps its last entry.
    pub fn save(&mut self, now_ns: u64, learnt: [Option<LearntBias>; 3]) {
        self.learnt = self.learnt.updated(now_ns, learnt);
        // Atomically: a crash mid-write leaves the last whole file.
        let tmp = self.path.with_extension("tmp");
        let written = std::fs::write(&tmp, self.learnt.to_toml())
            .and_then(|()| std::fs::rename(&tmp, &self.path));
        match (&written, self.failing) {
            (Err(e), false) => {
                tracing::warn!("writing the state file {}: {e}", self.path.display())
            }
            (Ok(()), true) => {
                tracing::info!("the state file {} is written again", self.path.display())
            }
            _ => {}
        }
        self.failing = written.is_err();
    }
}

fn load(path: &Path) -> Result<LearntState, String> {
    match std::fs::read_to_string(path) {
        Ok(text) => LearntState::from_toml(&text),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(LearntState::default()),
        Err(e) => Err(e.to_string()),
    }
}
