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

/// One process a test starts: its name in the system graph
/// (`msgs::graph`), a label naming this instance (two controllers), and
/// the arguments of its own beyond what [`LiveRig`] gives every process.
#[derive(Debug, Clone, Copy)]
pub struct Start<'a> {
    pub process: &'a str,
    pub label: &'a str,
    pub args: &'a [&'a str],
}

impl<'a> Start<'a> {
    pub fn new(process: &'a str, args: &'a [&'a str]) -> Self {
        Self {
            process,
            label: process,
            args,
        }
    }

    pub fn labelled(process: &'a str, label: &'a str, args: &'a [&'a str]) -> Self {
        Self {
            process,
            label,
            args,
        }
    }
}

/// A live simulated system in its own iceoryx2 domain, its processes
/// started in the system graph's order (`msgs::graph::PROCESSES`), each
/// with `--domain`: `rig-sim` with the board on a pseudo-terminal (and the
/// scenario), `motor-io` on it, `reference` on the scenario.
/// [`LiveRig::stop`] stops them in reverse order and insists each exited
/// cleanly.
pub struct LiveRig {
    own_binary: String,
    pub domain: String,
    /// Each process's label, the process and its log.
    procs: Vec<(String, Proc, PathBuf)>,
    link: PathBuf,
    scenario: Option<PathBuf>,
    /// Last, so it is removed after the processes are stopped.
    pub dir: ScratchDir,
}

impl LiveRig {
    /// Starts the rig on `scenario_toml` (a scenario file's text) with
    /// `rig_args` added, and `motor-io` and `reference` behind it.
    pub fn start(own_binary: &str, tag: &str, scenario_toml: &str, rig_args: &[&str]) -> Self {
        Self::system(
            own_binary,
            tag,
            Some(scenario_toml),
            &[
                Start::new("rig-sim", rig_args),
                Start::new("motor-io", &[]),
                Start::new("reference", &[]),
            ],
        )
    }

    /// Starts `processes` in the system graph's start order, on
    /// `scenario_toml` (default: the paper's scenario).
    pub fn system(
        own_binary: &str,
        tag: &str,
        scenario_toml: Option<&str>,
        processes: &[Start],
    ) -> Self {
        let domain = format!("{tag}{}", std::process::id());
        let dir = scratch_dir(&domain);
        let scenario = scenario_toml.map(|text| {
            let path = dir.join("scenario.toml");
            std::fs::write(&path, text).expect("writing the scenario");
            path
        });
        let mut rig = Self {
            own_binary: own_binary.to_string(),
            domain,
            procs: vec![],
            link: dir.join("board.tty"),
            scenario,
            dir,
        };
        let mut ordered = processes.to_vec();
        ordered.sort_by_key(|s| start_rank(s.process));
        for s in ordered {
            rig.start_one(s);
        }
        rig
    }

    /// Starts one more process of the graph, after those running.
    pub fn start_one(&mut self, s: Start) {
        let link = self.link.to_string_lossy().to_string();
        let scenario = self
            .scenario
            .as_ref()
            .map(|p| p.to_string_lossy().to_string());
        let mut args: Vec<&str> = match s.process {
            "rig-sim" => vec!["--link", &link],
            "motor-io" => vec!["--port", &link],
            _ => vec![],
        };
        if let (Some(path), "rig-sim" | "reference") = (&scenario, s.process) {
            args.extend(["--scenario", path.as_str()]);
        }
        args.extend(s.args);
        self.add_labelled(s.process, s.label, &args);
        if s.process == "rig-sim" {
            wait_for_path(&self.link, "rig-sim");
        }
    }

    /// The board's pseudo-terminal.
    pub fn link(&self) -> &Path {
        &self.link
    }

    /// Starts the service binary `name` (beside the test's) in the domain.
    pub fn add(&mut self, name: &str, args: &[&str]) {
        self.add_labelled(name, name, args);
    }

    fn add_labelled(&mut self, name: &str, label: &str, args: &[&str]) {
        let binary = sibling_binary(&self.own_binary, name);
        let log = self.dir.join(format!("{label}-{}.log", self.procs.len()));
        let all = [&["--domain", self.domain.as_str()], args].concat();
        let proc = Proc::spawn_logged(&binary, &all, &log);
        self.procs.push((label.to_string(), proc, log));
    }

    /// Where the newest process started as `label` logs.
    pub fn log(&self, label: &str) -> PathBuf {
        let (_, _, log) = &self.procs[self.index(label)];
        log.clone()
    }

    fn index(&self, label: &str) -> usize {
        self.procs
            .iter()
            .rposition(|(n, _, _)| n == label)
            .unwrap_or_else(|| panic!("{label} is not running"))
    }

    /// Takes the newest process started as `label` out of the rig.
    pub fn take(&mut self, label: &str) -> Proc {
        let i = self.index(label);
        self.procs.remove(i).1
    }

    /// SIGKILLs the newest process started as `label`.
    pub fn kill(&mut self, label: &str) {
        self.take(label).kill();
    }

    /// Stops every process, newest first, and checks each exited cleanly.
    /// The scratch directory (the logs, the board's link) is handed back:
    /// it is removed when the caller drops it.
    pub fn stop(mut self) -> ScratchDir {
        while let Some((name, p, _)) = self.procs.pop() {
            let status = p.terminate();
            assert!(
                status.success(),
                "{name} exited with {status}; logs in {}",
                self.dir.display()
            );
        }
        self.dir
    }
}

/// Where `process` starts in the system graph; a name the graph lacks is
/// the test's mistake.
fn start_rank(process: &str) -> usize {
    msgs::graph::PROCESSES
        .iter()
        .position(|p| p.name == process)
        .unwrap_or_else(|| panic!("{process} is not a process of the system graph"))
}
