//! The file where `ads` keeps what its modules learnt (their gyro biases),
//! so that a restarted service carries on from it: written once a second,
//! atomically and off the sampling thread (a write behind a busy disk must
//! not delay a sample), and read at start. A missing file starts afresh; a bad, too
//! old or other boot's one too, with a warning that says why.

use ads::fusion::LearntBias;
use ads::learnt::LearntState;
use ads::pipeline::Pipeline;
use embedded_hal::i2c::I2c;
use std::path::Path;
use std::sync::mpsc::{sync_channel, SyncSender};

pub struct StateFile {
    learnt: LearntState,
    /// To the writer thread; a state it is not ready for is skipped (the
    /// next second's carries the same and newer).
    writer: SyncSender<LearntState>,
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
        let (writer, states) = sync_channel::<LearntState>(1);
        let path = path.to_path_buf();
        std::thread::spawn(move || {
            let mut failing = false;
            for state in states {
                failing = write(&path, &state, failing);
            }
        });
        Self { learnt, writer }
    }

    /// Keeps what the modules have learnt by `now_ns` (a module with
    /// nothing now keeps its last entry) and has it written.
    pub fn save(&mut self, now_ns: u64, learnt: [Option<LearntBias>; 3]) {
        self.learnt = self.learnt.updated(now_ns, learnt);
        let _ = self.writer.try_send(self.learnt);
    }
}

/// Writes `state` atomically (a crash mid-write leaves the last whole
/// file); whether it failed, logged when that changes.
fn write(path: &Path, state: &LearntState, failing: bool) -> bool {
    let tmp = path.with_extension("tmp");
    let written = std::fs::write(&tmp, state.to_toml()).and_then(|()| std::fs::rename(&tmp, path));
    match (&written, failing) {
        (Err(e), false) => tracing::warn!("writing the state file {}: {e}", path.display()),
        (Ok(()), true) => tracing::info!("the state file {} is written again", path.display()),
        _ => {}
    }
    written.is_err()
}

fn load(path: &Path) -> Result<LearntState, String> {
    match std::fs::read_to_string(path) {
        Ok(text) => LearntState::from_toml(&text).map_err(|e| e.to_string()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(LearntState::default()),
        Err(e) => Err(e.to_string()),
    }
}
