//! The network edge beside a benchmarked system: certificates of a CA made
//! for the run, the gateway's config, and consoles as child processes.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// The system's name on the network in every bench.
pub const SYSTEM: &str = "bench";

/// The run's CA in `dir`, and from it the SBC's certificate (for
/// `sbc_ip`), a console's and a monitor's.
pub fn make_certs(dir: &Path, sbc_ip: &str) -> Result<()> {
    let _ = std::fs::remove_dir_all(dir);
    crate::certs::make_ca(dir, 30)?;
    crate::certs::issue(dir, "sbc", &[sbc_ip.to_string()], 30)?;
    crate::certs::issue(dir, "console", &[], 30)?;
    crate::certs::issue(dir, "monitor", &[], 30)
}

/// `dir/gateway.toml`: listening on `endpoint` with the certificates in
/// `certs`, "console" commanding, writing the master device `device`, the
/// shipped telemetry rates.
pub fn gateway_toml(dir: &Path, certs: &Path, endpoint: &str, device: &Path) -> Result<PathBuf> {
    let path = dir.join("gateway.toml");
    let p = |f: &str| certs.join(f).to_string_lossy().into_owned();
    let text = format!(
        "system = \"{SYSTEM}\"\nlisten = [\"{endpoint}\"]\n\n[tls]\nca = {:?}\ncertificate = {:?}\nkey = {:?}\n\n[access]\nconsoles = [\"console\"]\n\n[input]\ndevice = {:?}\nmax_age_ms = 150\nsilence_ms = 300\nanswer_within_ms = 2000\n",
        p("ca.pem"),
        p("sbc.pem"),
        p("sbc.key"),
        device.to_string_lossy()
    );
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// A loopback port nobody listens on now.
pub fn free_port() -> Result<u16> {
    let probe = std::net::TcpListener::bind("127.0.0.1:0").context("finding a free port")?;
    Ok(probe.local_addr()?.port())
}

/// A gateway on loopback and a console using it as an operator's would: it
/// watches the motor state and plays the shipped operator trace as its
/// master device, each a `capstan` child process, killed on drop.
pub struct Edge {
    /// The gateway's config, for the system's spec.
    pub config: PathBuf,
    endpoint: String,
    certs: PathBuf,
    dir: PathBuf,
    consoles: Vec<Child>,
}

impl Edge {
    /// Certificates and config in `dir` for a gateway writing `device`.
    pub fn prepare(dir: &Path, device: &Path) -> Result<Self> {
        let certs = dir.join("certs");
        make_certs(&certs, "127.0.0.1")?;
        let endpoint = format!("tls/127.0.0.1:{}", free_port()?);
        let config = gateway_toml(dir, &certs, &endpoint, device)?;
        Ok(Self {
            config,
            endpoint,
            certs,
            dir: dir.to_path_buf(),
            consoles: vec![],
        })
    }

    /// The console's two processes, once the gateway runs.
    pub fn connect_console(&mut self) -> Result<()> {
        let trace = self.dir.join("operator-trace.csv");
        std::fs::write(&trace, teleop::trace::SHIPPED_CSV)?;
        let watch = ["echo", "motor/state"].map(String::from);
        let play = ["teleop", "--repeat", "--play"].map(String::from);
        let trace = trace.to_string_lossy().into_owned();
        for args in [watch.to_vec(), [&play[..], &[trace]].concat()] {
            let child = self.capstan(&args)?;
            self.consoles.push(child);
        }
        Ok(())
    }

    /// An error if a console process has ended: its figures would be a
    /// run without it.
    pub fn ensure_running(&mut self) -> Result<()> {
        for c in &mut self.consoles {
            if let Some(status) = c.try_wait()? {
                anyhow::bail!("a console process ended during the benchmark ({status})");
            }
        }
        Ok(())
    }

    fn capstan(&self, args: &[String]) -> Result<Child> {
        use std::os::unix::process::CommandExt;
        let exe = std::env::current_exe().context("finding the capstan binary")?;
        let mut command = Command::new(exe);
        // SAFETY: between fork and exec the child makes one system call on
        // itself and allocates nothing.
        unsafe {
            // Off the loop's core, all its threads: a console is another
            // machine, not a neighbour of the real-time loop.
            command.pre_exec(|| {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::CPU_SET(super::control_loop::HOUSEKEEPING_CPU, &mut set);
                match libc::sched_setaffinity(0, std::mem::size_of_val(&set), &set) {
                    0 => Ok(()),
                    _ => Err(std::io::Error::last_os_error()),
                }
            });
        }
        command
            .args(args)
            .args(["--remote", &self.endpoint, "--system", SYSTEM])
            .arg("--certs")
            .arg(&self.certs)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()
            .with_context(|| format!("starting the console's capstan {}", args.join(" ")))
    }
}

impl Drop for Edge {
    fn drop(&mut self) {
        for c in &mut self.consoles {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}
