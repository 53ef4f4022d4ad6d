//! The live system as child processes of `capstan`: what `capstan up` and
//! `capstan experiment --live` start in development and tests (systemd
//! starts the same binaries in deployment). The services are the binaries
//! beside `capstan`, started in dependency order and stopped in reverse
//! with SIGTERM, like systemd would.

use anyhow::{bail, Context, Result};
use control::Scheme;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// What to start.
#[derive(Debug, Clone)]
pub struct Spec {
    pub domain: String,
    pub scheme: Scheme,
    pub seed: u64,
    pub scenario: Option<PathBuf>,
    /// Scenario time 0, CLOCK_MONOTONIC ns.
    pub epoch_ns: u64,
    /// Runtime folder: the board's serial link lives here.
    pub run_dir: PathBuf,
    /// The MCAP file; `None` runs no logger.
    pub log: Option<PathBuf>,
    /// Each service's stderr goes to `<dir>/<service>.log` instead of ours.
    pub service_logs: Option<PathBuf>,
    /// The calibration file `ads` and the controller load (`None`: their
    /// default).
    pub calibration: Option<PathBuf>,
    /// Lay the rig out as the calibration bench (sheath length m, fixed
    /// `Phi_L` deg) and start only the rig's side: `rig-sim`, `motor-io`
    /// and `ads`, for `capstan calibrate --live` to command.
    pub bench: Option<(f64, f64)>,
    /// The gateway's config (`gateway.toml`); `None` runs no gateway.
    pub gateway: Option<PathBuf>,
    /// Where the live view serves (HOST:PORT); `None` runs none.
    pub viz: Option<String>,
}

/// Each service's command line (`--domain` aside).
impl Spec {
    /// The board's serial link, which `rig-sim` creates.
    fn link(&self) -> PathBuf {
        self.run_dir.join("board.tty")
    }

    /// The simulated master device: a FIFO that a simulated master (the
    /// operator experiment's) writes `js_event`s to, as the kernel writes
    /// them to `/dev/input/jsN`. Until one does, teleop's device is absent.
    pub fn master_device(&self) -> PathBuf {
        self.run_dir.join("master.fifo")
    }

    fn teleop_args(&self) -> Result<Vec<String>> {
        let fifo = self.master_device();
        make_fifo(&fifo)?;
        let mut args = strings(["--device", &fifo.to_string_lossy()]);
        args.extend(self.scenario_args());
        Ok(args)
    }

    fn link_arg(&self) -> String {
        self.link().to_string_lossy().into_owned()
    }

    fn scenario_args(&self) -> Vec<String> {
        let path = self.scenario.iter().map(|p| p.to_string_lossy());
        path.flat_map(|p| strings(["--scenario", &p])).collect()
    }

    fn calibration_args(&self) -> Vec<String> {
        let path = self.calibration.iter().map(|p| p.to_string_lossy());
        path.flat_map(|p| strings(["--calibration", &p])).collect()
    }

    fn rig_args(&self) -> Vec<String> {
        let (seed, epoch) = (self.seed.to_string(), self.epoch_ns.to_string());
        let mut args = strings([
            "--link",
            &self.link_arg(),
            "--seed",
            &seed,
            "--epoch-ns",
            &epoch,
        ]);
        args.extend(self.scenario_args());
        if let Some((length_m, phi_l_deg)) = self.bench {
            let (length_m, phi_l_deg) = (length_m.to_string(), phi_l_deg.to_string());
            args.extend(strings([
                "--bench-length-m",
                &length_m,
                "--bench-phi-l-deg",
                &phi_l_deg,
            ]));
        }
        args
    }

    /// Where `ads` keeps what the modules learnt. It outlives a crash of
    /// `ads`, not the rig: a new rig has new modules.
    fn ads_state(&self) -> PathBuf {
        self.run_dir.join("ads-state.toml")
    }

    /// Removes the last rig's [`Spec::ads_state`].
    fn forget_the_last_rigs_modules(&self) -> Result<()> {
        let state = self.ads_state();
        match std::fs::remove_file(&state) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                bail!("removing the last rig's {}: {e}", state.display())
            }
            _ => Ok(()),
        }
    }

    /// `ads` needs to know where the tube starts (whole turns of `Phi_L`).
    fn ads_args(&self) -> Result<Vec<String>> {
        let initial_phi_l_deg = match self.bench {
            Some((_, phi_l_deg)) => phi_l_deg,
            None => {
                let scenario = eval::Scenario::load(self.scenario.as_deref());
                scenario?.configuration.initial_phi_l_deg
            }
        };
        let mut args = strings(["--initial-phi-l-deg", &initial_phi_l_deg.to_string()]);
        args.extend(self.calibration_args());
        if self.bench.is_none() {
            args.extend(strings(["--state", &self.ads_state().to_string_lossy()]));
        }
        Ok(args)
    }

    fn reference_args(&self) -> Vec<String> {
        let (seed, epoch) = (self.seed.to_string(), self.epoch_ns.to_string());
        let mut args = strings(["--seed", &seed, "--epoch-ns", &epoch]);
        args.extend(self.scenario_args());
        args
    }

    /// Process `name`'s command line, `None` when the spec runs without it.
    fn args(&self, name: &str) -> Result<Option<Vec<String>>> {
        Ok(Some(match name {
            "rig-sim" => self.rig_args(),
            "motor-io" => strings(["--port", &self.link_arg()]),
            "ads" => {
                self.forget_the_last_rigs_modules()?;
                self.ads_args()?
            }
            "change-detector" => vec![],
            "reference" => self.reference_args(),
            "teleop" => self.teleop_args()?,
            "logger" => match &self.log {
                Some(log) => strings(["--out", &log.to_string_lossy()]),
                None => return Ok(None),
            },
            "controller" => self.controller_args(),
            "gateway" => match &self.gateway {
                Some(config) => strings(["--config", &config.to_string_lossy()]),
                None => return Ok(None),
            },
            "viz" => match &self.viz {
                Some(addr) => self.viz_args(addr),
                None => return Ok(None),
            },
            other => bail!("no command line for process {other}"),
        }))
    }

    /// The view draws the scenario's endoscope and reads the controller's
    /// calibration.
    fn viz_args(&self, addr: &str) -> Vec<String> {
        let mut args = strings(["--viz-addr", addr]);
        args.extend(self.scenario_args());
        args.extend(self.calibration_args());
        args
    }

    fn controller_args(&self) -> Vec<String> {
        let mut args = strings(["--scheme", self.scheme.name()]);
        args.extend(self.scenario_args());
        args.extend(self.calibration_args());
        args
    }
}

/// A FIFO at `path`, unless one is there.
fn make_fifo(path: &std::path::Path) -> Result<()> {
    use std::os::unix::fs::FileTypeExt;
    if std::fs::metadata(path).is_ok_and(|m| m.file_type().is_fifo()) {
        return Ok(());
    }
    let c = std::ffi::CString::new(path.as_os_str().as_encoded_bytes())
        .with_context(|| format!("{}: a path with a NUL", path.display()))?;
    // SAFETY: `c` is a valid NUL-terminated path for the call's duration.
    if unsafe { libc::mkfifo(c.as_ptr(), 0o660) } != 0 {
        return Err(std::io::Error::last_os_error())
            .with_context(|| format!("making the master device's FIFO {}", path.display()));
    }
    Ok(())
}

fn strings<const N: usize>(args: [&str; N]) -> Vec<String> {
    args.map(String::from).to_vec()
}

struct Service {
    name: &'static str,
    child: Child,
}

/// The running services; dropping it kills what is left.
pub struct System {
    services: Vec<Service>,
    service_logs: Option<PathBuf>,
}

/// How long a service gets to stop after SIGTERM before it is killed.
const STOP_GRACE: Duration = Duration::from_secs(5);

impl System {
    pub fn start(spec: &Spec) -> Result<Self> {
        std::fs::create_dir_all(&spec.run_dir)
            .with_context(|| format!("creating {}", spec.run_dir.display()))?;
        let mut system = Self {
            services: vec![],
            service_logs: spec.service_logs.clone(),
        };
        for process in &msgs::graph::PROCESSES {
            if spec.bench.is_some() && !process.on_bench {
                continue;
            }
            let Some(args) = spec.args(process.name)? else {
                continue;
            };
            system.spawn(spec, process.name, args)?;
            if process.name == "rig-sim" {
                system.wait_for_path(&spec.link(), "rig-sim")?;
            }
        }
        Ok(system)
    }

    /// Starts service `name` in the spec's domain with `args`.
    fn spawn(&mut self, spec: &Spec, name: &'static str, args: Vec<String>) -> Result<()> {
        let binary = service_binary(name)?;
        let mut command = Command::new(&binary);
        command
            .args(["--domain", &spec.domain])
            .args(args)
            .stdin(Stdio::null());
        if let Some(dir) = &spec.service_logs {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
            let path = dir.join(format!("{name}.log"));
            let file = std::fs::File::create(&path)
                .with_context(|| format!("creating {}", path.display()))?;
            command.stderr(file).stdout(Stdio::null());
        }
        let child = command
            .spawn()
            .with_context(|| format!("starting {}", binary.display()))?;
        self.services.push(Service { name, child });
        Ok(())
    }

    fn wait_for_path(&mut self, path: &Path, service: &str) -> Result<()> {
        let deadline = Instant::now() + Duration::from_secs(10);
        while path.symlink_metadata().is_err() {
            if let Some((name, status)) = self.exited() {
                bail!("{name} exited ({status}) during start-up");
            }
            if Instant::now() > deadline {
                bail!("{service} did not create {} within 10 s", path.display());
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(())
    }

    /// The first service that has exited, if any.
    pub fn exited(&mut self) -> Option<(&'static str, ExitStatus)> {
        self.services.iter_mut().find_map(|s| {
            s.child
                .try_wait()
                .ok()
                .flatten()
                .map(|status| (s.name, status))
        })
    }

    /// Why service `name` ended, as far as its log says: its last lines
    /// (when its log went to a file), for the error a user reads.
    /// Fails, naming the service and its last log lines, if one exited;
    /// `during` says when ("during start-up").
    pub fn ensure_running(&mut self, during: &str) -> Result<()> {
        if let Some((name, status)) = self.exited() {
            bail!("{name} exited {during} ({status}){}", self.last_words(name));
        }
        Ok(())
    }

    pub fn last_words(&self, name: &str) -> String {
        let Some(dir) = &self.service_logs else {
            return String::new();
        };
        let path = dir.join(format!("{name}.log"));
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        // Its last log lines, without a backtrace.
        let lines: Vec<&str> = text
            .lines()
            .take_while(|l| !l.starts_with("Stack backtrace"))
            .filter(|l| !l.trim().is_empty())
            .collect();
        let tail = lines[lines.len().saturating_sub(3)..].join("\n");
        format!("\n{tail}\n(its log: {})", path.display())
    }

    /// Process ids by service name.
    pub fn pids(&self) -> Vec<(&'static str, u32)> {
        self.services
            .iter()
            .map(|s| (s.name, s.child.id()))
            .collect()
    }

    /// Stops every service in reverse start order: SIGTERM, then SIGKILL
    /// after the grace period. Returns how each one ended.
    pub fn stop(mut self) -> Vec<(&'static str, Option<ExitStatus>)> {
        let mut ended = vec![];
        while let Some(mut s) = self.services.pop() {
            ended.push((s.name, stop_child(&mut s.child)));
        }
        ended
    }
}

impl Drop for System {
    fn drop(&mut self) {
        for s in self.services.iter_mut().rev() {
            let _ = s.child.kill();
            let _ = s.child.wait();
        }
    }
}

fn stop_child(child: &mut Child) -> Option<ExitStatus> {
    if let Ok(Some(status)) = child.try_wait() {
        return Some(status);
    }
    // SAFETY: signalling our own child, whose pid has not been reaped.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let deadline = Instant::now() + STOP_GRACE;
    while Instant::now() < deadline {
        if let Ok(Some(status)) = child.try_wait() {
            return Some(status);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = child.kill();
    child.wait().ok()
}

/// The service binary `name` beside this executable.
pub(crate) fn service_binary(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the capstan executable")?;
    let path = exe.with_file_name(name);
    if !path.exists() {
        bail!(
            "service binary {} not found beside capstan: build every service (cargo build --release --workspace --bins)",
            path.display()
        );
    }
    Ok(path)
}

/// A runtime folder for `domain`: `$XDG_RUNTIME_DIR/capstan/<domain>`, or
/// under the temporary folder.
pub fn run_dir(domain: &str) -> PathBuf {
    std::env::var_os("XDG_RUNTIME_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(std::env::temp_dir)
        .join("capstan")
        .join(domain)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(dir: &Path) -> Spec {
        Spec {
            domain: "graph-test".into(),
            scheme: Scheme::Mixed,
            seed: 1,
            scenario: None,
            epoch_ns: 1,
            run_dir: dir.into(),
            log: Some(dir.join("run.mcap")),
            service_logs: None,
            calibration: None,
            bench: None,
            gateway: Some(dir.join("gateway.toml")),
            viz: Some("127.0.0.1:0".into()),
        }
    }

    #[test]
    fn every_process_of_the_graph_has_a_command_line() {
        let dir = std::env::temp_dir().join(format!("capstan-graph-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let spec = spec(&dir);
        for process in &msgs::graph::PROCESSES {
            let args = spec.args(process.name).unwrap();
            assert!(args.is_some(), "{} would not start", process.name);
        }
        let without = Spec {
            log: None,
            gateway: None,
            viz: None,
            ..spec
        };
        assert_eq!(without.args("logger").unwrap(), None);
        assert_eq!(without.args("gateway").unwrap(), None);
        assert_eq!(without.args("viz").unwrap(), None);
        assert!(without.args("plotter").is_err(), "an unknown process");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
