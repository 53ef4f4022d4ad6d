//! A Capstan deployment under real systemd, for the deployment test: a
//! Debian root file system (made once by `debootstrap` and cached), a fresh
//! copy per test with Capstan installed by `deploy/install.sh`, booted with
//! `systemd-nspawn -b`, and commands run inside it through `nsenter` (the
//! host is not run by systemd, so `machinectl` cannot reach it).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};
use testkit::succeed as run;

/// The cached root file system; a new name when what goes into it changes.
const ROOTFS_CACHE: &str = "/var/cache/capstan/rootfs-bookworm-v2";
/// What the image holds beyond Debian's minimal base: systemd, and the
/// libraries `capstan` draws its plots with (install.sh would fetch them).
const PACKAGES: [&str; 6] = [
    "systemd",
    "systemd-sysv",
    "dbus",
    "libfontconfig1",
    "libfreetype6",
    "fonts-dejavu-core",
];
/// Written last: a cache without it is an interrupted build.
const COMPLETE_MARK: &str = ".capstan-rootfs-complete";

/// The repository this test runs from.
pub fn repo_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The release binaries beside this test's executable (`target/release`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test's own path");
    let deps = exe.parent().expect("target/release/deps");
    let dir = deps.parent().expect("target/release").to_path_buf();
    assert!(
        dir.join("motor-io").exists(),
        "{}: no service binaries; build them first (cargo build --release --workspace --bins; .ci/run does)",
        dir.display()
    );
    dir
}

/// The cached Debian root file system, made with `debootstrap` on first use
/// (about a minute; the packages come from Debian's mirror).
pub fn cached_rootfs() -> PathBuf {
    let cache = PathBuf::from(ROOTFS_CACHE);
    if cache.join(COMPLETE_MARK).exists() {
        return cache;
    }
    let building = cache.with_extension("building");
    let _ = std::fs::remove_dir_all(&building);
    let _ = std::fs::remove_dir_all(&cache);
    std::fs::create_dir_all(cache.parent().unwrap()).unwrap();
    run(Command::new("debootstrap")
        .args([
            "--variant=minbase",
            &format!("--include={}", PACKAGES.join(",")),
        ])
        .arg("bookworm")
        .arg(&building));
    std::fs::write(building.join(COMPLETE_MARK), b"").unwrap();
    std::fs::rename(&building, &cache).unwrap();
    cache
}

/// A booted container with Capstan installed; powered off and removed on
/// drop.
pub struct Container {
    root: PathBuf,
    nspawn: Child,
    /// The container's PID 1 (systemd), as the host sees it.
    init_pid: u32,
}

impl Container {
    /// A fresh copy of the cached root file system, Capstan installed into
    /// it with `deploy/install.sh --profile PROFILE`, `before_boot` given
    /// the root file system (to add what an administrator would), booted.
    pub fn install_and_boot(tag: &str, profile: &str, before_boot: impl FnOnce(&Path)) -> Self {
        let root = std::env::temp_dir().join(format!("capstan-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        run(Command::new("cp")
            .args(["-a", "--reflink=auto"])
            .arg(cached_rootfs())
            .arg(&root));
        run(Command::new("bash")
            .arg(repo_dir().join("deploy/install.sh"))
            .args(["--profile", profile, "--root"])
            .arg(&root)
            .arg("--bin-dir")
            .arg(bin_dir()));
        before_boot(&root);
        Self::boot(root)
    }

    fn boot(root: PathBuf) -> Self {
        let log = std::fs::File::create(root.with_extension("console.log")).unwrap();
        let nspawn = Command::new("systemd-nspawn")
            .arg("-D")
            .arg(&root)
            .args(["-b", "--console=read-only", "--register=no", "--keep-unit"])
            // motor-io locks its memory with CAP_IPC_LOCK: nspawn does not
            // pass it by default, and this host cannot raise RLIMIT_MEMLOCK.
            .arg("--capability=CAP_IPC_LOCK")
            .stdin(Stdio::null())
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .expect("starting systemd-nspawn (apt-get install systemd-container)");
        let init_pid = wait_for_child(nspawn.id(), Duration::from_secs(30));
        let container = Self {
            root,
            nspawn,
            init_pid,
        };
        container.wait_until_booted(Duration::from_secs(90));
        container
    }

    /// The root file system, as the host sees it.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// `args` run inside the container (all its namespaces), to the end.
    pub fn exec(&self, args: &[&str]) -> Output {
        Command::new("nsenter")
            .args(["-t", &self.init_pid.to_string(), "-a"])
            .args(args)
            .output()
            .unwrap_or_else(|e| panic!("nsenter {args:?}: {e}"))
    }

    /// `args` started inside, running on beside the test; its output piped.
    pub fn spawn(&self, args: &[&str]) -> Child {
        Command::new("nsenter")
            .args(["-t", &self.init_pid.to_string(), "-a"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("nsenter {args:?}: {e}"))
    }

    /// `args` run inside; they must succeed. Returns stdout.
    pub fn must(&self, args: &[&str]) -> String {
        let out = self.exec(args);
        assert!(
            out.status.success(),
            "in the container, {args:?} failed ({}):\n{}\n{}\nthe journal's end:\n{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr),
            self.journal_tail()
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// `systemctl show -p PROPERTY --value UNIT`.
    pub fn property(&self, unit: &str, property: &str) -> String {
        self.must(&["systemctl", "show", "-p", property, "--value", unit])
            .trim()
            .to_string()
    }

    /// Waits until `check` holds, polling; panics with `what` after `timeout`.
    pub fn wait_until(&self, what: &str, timeout: Duration, mut check: impl FnMut() -> bool) {
        let deadline = Instant::now() + timeout;
        while !check() {
            assert!(
                Instant::now() < deadline,
                "{what}: not within {timeout:?}\n{}",
                self.journal_tail()
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// The last lines of the container's journal, for a failure's report.
    pub fn journal_tail(&self) -> String {
        let out = self.exec(&[
            "journalctl",
            "--no-pager",
            "-n",
            "60",
            "-o",
            "short-monotonic",
        ]);
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    fn wait_until_booted(&self, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        loop {
            let out = self.exec(&["systemctl", "is-system-running"]);
            let state = String::from_utf8_lossy(&out.stdout).trim().to_string();
            if state == "running" || state == "degraded" {
                return;
            }
            assert!(
                Instant::now() < deadline,
                "the container did not boot within {timeout:?}: {state}"
            );
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

impl Drop for Container {
    fn drop(&mut self) {
        let _ = self.exec(&["systemctl", "poweroff"]);
        let deadline = Instant::now() + Duration::from_secs(20);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.nspawn.try_wait() {
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        let _ = self.nspawn.kill();
        let _ = self.nspawn.wait();
        if std::env::var_os("CAPSTAN_KEEP_CONTAINER").is_none() {
            let _ = std::fs::remove_dir_all(&self.root);
            // A failing test's console tells why; a passing one's is noise.
            if !std::thread::panicking() {
                let _ = std::fs::remove_file(self.root.with_extension("console.log"));
            }
        }
    }
}

/// The first child process of `pid` (the container's init, for nspawn).
fn wait_for_child(pid: u32, timeout: Duration) -> u32 {
    let deadline = Instant::now() + timeout;
    loop {
        let children = std::fs::read_dir(format!("/proc/{pid}/task"))
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|t| std::fs::read_to_string(t.path().join("children")).ok())
            .flat_map(|c| {
                c.split_whitespace()
                    .filter_map(|p| p.parse().ok())
                    .collect::<Vec<u32>>()
            })
            .next();
        let comm = |p: u32| std::fs::read_to_string(format!("/proc/{p}/comm")).unwrap_or_default();
        if let Some(child) = children.filter(|&c| comm(c).trim() == "systemd") {
            return child;
        }
        assert!(
            Instant::now() < deadline,
            "systemd-nspawn started no container within {timeout:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A number unique within this test process, for file names.
pub fn unique() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// The overall exposure `systemd-analyze security` printed ("→ Overall
/// exposure level for capstan-x.service: 4.2 OK").
pub fn overall_exposure(report: &str) -> Option<f64> {
    let line = report
        .lines()
        .find(|l| l.contains("Overall exposure level"))?;
    let (_, after) = line.rsplit_once(": ")?;
    after.split_whitespace().next()?.parse().ok()
}

#[cfg(test)]
mod tests {
    #[test]
    fn reads_the_overall_exposure() {
        let report = "  NAME  DESCRIPTION  EXPOSURE\n→ Overall exposure level for capstan-motor-io.service: 4.2 OK 🙂\n";
        assert_eq!(super::overall_exposure(report), Some(4.2));
        assert_eq!(super::overall_exposure("nothing"), None);
    }
}
