//! What every multi-process test needs: the service binaries beside the
//! test's own, a child process that is stopped like systemd stops it
//! (SIGTERM) and killed if the test fails, and a private scratch folder.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

/// A running service; killed on drop if the test did not stop it.
pub struct Proc(Child);

impl Proc {
    pub fn spawn(binary: &Path, args: &[&str]) -> Self {
        let child = Command::new(binary)
            .args(args)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {}: {e}", binary.display()));
        Self(child)
    }

    /// Like [`Proc::spawn`], with the child's stderr (its log) in `log`.
    pub fn spawn_logged(binary: &Path, args: &[&str], log: &Path) -> Self {
        let file = std::fs::File::create(log)
            .unwrap_or_else(|e| panic!("creating {}: {e}", log.display()));
        let child = Command::new(binary)
            .args(args)
            .stderr(file)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {}: {e}", binary.display()));
        Self(child)
    }

    pub fn id(&self) -> u32 {
        self.0.id()
    }

    /// SIGKILL: a crash, with no chance to clean up.
    pub fn kill(mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }

    /// SIGTERM, then waits up to 5 s for the exit.
    pub fn terminate(mut self) -> ExitStatus {
        // SAFETY: signalling our own child process.
        unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            if let Some(status) = self.0.try_wait().expect("waiting for the child") {
                return status;
            }
            assert!(
                Instant::now() < deadline,
                "pid {} ignored SIGTERM",
                self.0.id()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Runs `command` to its end and insists it succeeded, showing its stderr
/// if not.
pub fn succeed(command: &mut Command) -> std::process::Output {
    let out = command
        .output()
        .unwrap_or_else(|e| panic!("running {command:?}: {e}"));
    assert!(
        out.status.success(),
        "{command:?} failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The service binary `name` beside `own_binary` (a `CARGO_BIN_EXE_*`).
pub fn sibling_binary(own_binary: &str, name: &str) -> PathBuf {
    let path = Path::new(own_binary).with_file_name(name);
    assert!(
        path.exists(),
        "{} missing: build every service first (cargo build --workspace --release --bins; .ci/run does)",
        path.display()
    );
    path
}

/// Waits until `path` exists (a symlink counts), or panics naming `what`.
pub fn wait_for_path(path: &Path, what: &str) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while path.symlink_metadata().is_err() {
        assert!(
            Instant::now() < deadline,
            "{what} never created {}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A scratch folder private to this test process and `tag`, removed when
/// dropped unless the test is failing (then its logs stay for a look; the
/// folders of passing runs piled up by the hundred on the CI machine).
pub struct ScratchDir(PathBuf);

impl std::ops::Deref for ScratchDir {
    type Target = Path;

    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for ScratchDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// Creates the [`ScratchDir`] for `tag`: keep it alive while it is in use.
#[must_use = "the folder is removed when this is dropped"]
pub fn scratch_dir(tag: &str) -> ScratchDir {
    let dir = std::env::temp_dir().join(format!("capstan-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("creating the scratch folder");
    ScratchDir(dir)
}

/// A live simulated system in its own iceoryx2 domain: `rig-sim` with the
/// board on a pseudo-terminal, then `motor-io`, `reference` and whatever
/// else a test starts, each with `--domain`. [`LiveRig::stop`] stops them
/// in reverse order and insists each exited cleanly.
pub struct LiveRig {
    own_binary: String,
    pub domain: String,
    procs: Vec<(String, Proc)>,
    /// Last, so it is removed after the processes are stopped.
    pub dir: ScratchDir,
}

impl LiveRig {
    /// Starts the rig on `scenario_toml` (a scenario file's text) with
    /// `rig_args` added, and `motor-io` and `reference` behind it.
    pub fn start(own_binary: &str, tag: &str, scenario_toml: &str, rig_args: &[&str]) -> Self {
        let domain = format!("{tag}{}", std::process::id());
        let dir = scratch_dir(&domain);
        let scenario = dir.join("scenario.toml");
        std::fs::write(&scenario, scenario_toml).expect("writing the scenario");
        let link = dir.join("board.tty");
        let mut rig = Self {
            own_binary: own_binary.to_string(),
            domain,
            procs: vec![],
            dir,
        };
        let (link_s, scenario_s) = (link.to_string_lossy(), scenario.to_string_lossy());
        rig.add(
            "rig-sim",
            &[&["--link", &link_s, "--scenario", &scenario_s], rig_args].concat(),
        );
        wait_for_path(&link, "rig-sim");
        rig.add("motor-io", &["--port", &link_s]);
        rig.add("reference", &["--scenario", &scenario_s]);
        rig
    }

    /// Starts the service binary `name` (beside the test's) in the domain.
    pub fn add(&mut self, name: &str, args: &[&str]) {
        let binary = sibling_binary(&self.own_binary, name);
        let log = self.dir.join(format!("{name}-{}.log", self.procs.len()));
        let all = [&["--domain", self.domain.as_str()], args].concat();
        self.procs
            .push((name.to_string(), Proc::spawn_logged(&binary, &all, &log)));
    }

    /// SIGKILLs the newest process started as `name`.
    pub fn kill(&mut self, name: &str) {
        let i = self
            .procs
            .iter()
            .rposition(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("{name} is not running"));
        self.procs.remove(i).1.kill();
    }

    /// Stops every process, newest first, and checks each exited cleanly.
    pub fn stop(mut self) {
        while let Some((name, p)) = self.procs.pop() {
            let status = p.terminate();
            assert!(
                status.success(),
                "{name} exited with {status}; logs in {}",
                self.dir.display()
            );
        }
    }
}
