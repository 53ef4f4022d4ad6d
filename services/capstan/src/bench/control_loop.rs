//! `capstan bench loop`: the control loop on the live system (rig-sim's
//! board at 1 kHz, motor-io, the controller running the mixed scheme, and
//! the rest as `capstan up` starts them), watched on `motor/state`, in eight
//! set-ups: as started, with the loop's processes under `SCHED_FIFO` and
//! pinned as the deployed units pin them, each with a CPU hog spinning on
//! the second core; and each without a hog beside the gateway and a console
//! on loopback (watching the motor state, playing the operator trace as its
//! stick), and beside the live view with a Foxglove client reading every
//! channel.

use super::probe::LoopReport;
use super::LiveRun;
use anyhow::{bail, Context, Result};
use serde::Serialize;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug)]
pub struct LoopArgs {
    /// Seconds each set-up is watched.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=3600))]
    pub seconds: u32,
    #[arg(long)]
    pub json: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
pub struct HogArgs {
    #[arg(long)]
    cpu: usize,
}

/// `SCHED_FIFO` priorities and CPUs: the board's stand-in above the loop it
/// paces and on a CPU of its own, motor-io above the controller it waits
/// for, both on CPU 1 as the deployed units put them (unpinned, a woken
/// FIFO task goes to the other, idle vCPU: the frame-to-command median
/// doubled, 69 -> 144 us).
const FIFO: [(&str, i32, usize); 3] = [
    ("rig-sim", 90, 0),
    ("motor-io", 80, 1),
    ("controller", 70, 1),
];
/// The hog's CPU: the second of the two.
const HOG_CPU: usize = 1;
/// Where the deployed units that are not the loop's run.
pub(super) const HOUSEKEEPING_CPU: usize = 0;
/// Settling after start-up (and after a change of policy) before watching.
const SETTLE: Duration = Duration::from_secs(2);

/// What runs beside the system, besides the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub(super) enum Beside {
    Nothing,
    /// The gateway, with a console on loopback.
    Gateway,
    /// The live view, with a Foxglove client reading every channel.
    LiveView,
}

#[derive(Debug, Clone, Copy, Serialize)]
struct Setup {
    fifo: bool,
    hog: bool,
    beside: Beside,
}

impl Setup {
    /// In the order they run: each set-up with something beside right
    /// after the one it adds to, so that the host's load drifts as little
    /// as it can between the two compared.
    const ALL: [Setup; 8] = [
        Setup::of(false, false, Beside::Nothing),
        Setup::of(false, false, Beside::Gateway),
        Setup::of(false, false, Beside::LiveView),
        Setup::of(true, false, Beside::Nothing),
        Setup::of(true, false, Beside::Gateway),
        Setup::of(true, false, Beside::LiveView),
        Setup::of(false, true, Beside::Nothing),
        Setup::of(true, true, Beside::Nothing),
    ];

    const fn of(fifo: bool, hog: bool, beside: Beside) -> Self {
        Self { fifo, hog, beside }
    }

    fn name(self) -> String {
        let mut parts = vec![];
        if self.fifo {
            parts.push("fifo");
        }
        if self.hog {
            parts.push("hog");
        }
        match self.beside {
            Beside::Nothing => {}
            Beside::Gateway => parts.push("gateway"),
            Beside::LiveView => parts.push("viz"),
        }
        if parts.is_empty() {
            "default".into()
        } else {
            parts.join("+")
        }
    }

    /// Its process, which `--fifo` pins to the housekeeping core as its
    /// unit's `CPUAffinity=` does.
    fn beside_process(self) -> Option<&'static str> {
        match self.beside {
            Beside::Nothing => None,
            Beside::Gateway => Some("gateway"),
            Beside::LiveView => Some("viz"),
        }
    }
}

#[derive(Debug, Serialize)]
struct ProcessUse {
    name: &'static str,
    /// Of one CPU, over the window.
    cpu_percent: f64,
    rss_kib: u64,
    peak_rss_kib: u64,
}

#[derive(Debug, Serialize)]
struct SetupReport {
    setup: String,
    fifo: bool,
    hog: bool,
    beside: Beside,
    seconds: u32,
    #[serde(flatten)]
    loop_: LoopReport,
    processes: Vec<ProcessUse>,
    /// Messages the Foxglove client read over the window (beside the live
    /// view).
    viewer_messages: Option<u64>,
}

pub fn run(args: &LoopArgs) -> Result<()> {
    if let Some(path) = &args.json {
        crate::output::check_writable(path)?;
    }
    let mut reports = vec![];
    for setup in Setup::ALL {
        eprintln!("{}: {} s...", setup.name(), args.seconds);
        let r = measure(setup, args.seconds)?;
        print_report(&r);
        reports.push(r);
    }
    if let Some(path) = &args.json {
        let value = serde_json::json!({
            "bench": "loop",
            "scheme": "mixed",
            "setups": reports,
            "fifo_priorities": FIFO.iter().map(|(n, p, cpu)| serde_json::json!({"process": n, "priority": p, "cpu": cpu})).collect::<Vec<_>>(),
            "hog_cpu": HOG_CPU,
            "machine": super::machine(),
        });
        crate::output::write_json(path, &value)?;
    }
    Ok(())
}

fn print_report(r: &SetupReport) {
    println!("{} ({} cycles):", r.setup, r.loop_.cycles);
    if let Some(j) = &r.loop_.period_jitter {
        println!("  period jitter     {}", j.line());
    }
    if let Some(a) = &r.loop_.frame_to_command {
        println!("  frame to command  {}", a.line());
    }
    println!("  deadline misses   {}", r.loop_.deadline_misses);
    if let Some(n) = r.viewer_messages {
        println!("  Foxglove client   {n} messages read");
    }
    if let Some(steal) = r.loop_.steal_percent {
        println!("  hypervisor steal  {steal:.0} % of the CPU time");
    }
    for p in &r.processes {
        println!(
            "  {:16} cpu {:5.1} %  rss {:6} KiB (peak {})",
            p.name, p.cpu_percent, p.rss_kib, p.peak_rss_kib
        );
    }
}

fn measure(setup: Setup, seconds: u32) -> Result<SetupReport> {
    let domain = format!(
        "loop{}{}{}{}",
        std::process::id(),
        u8::from(setup.fifo),
        u8::from(setup.hog),
        setup.beside as u8
    );
    let mut run = LiveRun::start(&domain, control::Scheme::Mixed, setup.beside)?;
    let outcome = watch(&mut run, setup, seconds);
    run.stop();
    outcome
}

fn watch(run: &mut LiveRun, setup: Setup, seconds: u32) -> Result<SetupReport> {
    let pids = run.pids();
    if setup.fifo {
        for (name, priority, cpu) in FIFO {
            let pid = pids.iter().find(|(n, _)| *n == name).map(|p| p.1);
            set_fifo(
                pid.with_context(|| format!("{name} is not running"))?,
                priority,
                cpu,
            )
            .with_context(|| format!("SCHED_FIFO for {name} (needs root or CAP_SYS_NICE)"))?;
        }
    }
    if let (true, Some(name)) = (setup.fifo, setup.beside_process()) {
        // On the housekeeping core, as its unit's CPUAffinity= puts it.
        let pid = pids.iter().find(|(n, _)| *n == name).map(|p| p.1);
        pin(
            pid.with_context(|| format!("{name} is not running"))?,
            HOUSEKEEPING_CPU,
        )?;
    }
    let hog = setup.hog.then(spawn_hog).transpose()?;
    std::thread::sleep(SETTLE);
    let before: Vec<_> = pids.iter().map(|&(_, pid)| cpu_ticks(pid)).collect();
    let start = Instant::now();
    let viewed_before = run.viewer.as_ref().map(|v| v.received());
    let probe = run.watch(Duration::from_secs(u64::from(seconds)));
    let wall_s = start.elapsed().as_secs_f64();
    let viewer_messages = run
        .viewer
        .as_ref()
        .zip(viewed_before)
        .map(|(v, before)| v.received() - before);
    let processes = pids
        .iter()
        .zip(before)
        .map(|(&(name, pid), before)| {
            let used = cpu_ticks(pid).zip(before).map(|(a, b)| a.saturating_sub(b));
            let (rss_kib, peak_rss_kib) = rss_kib(pid).unwrap_or((0, 0));
            ProcessUse {
                name,
                cpu_percent: used.map_or(0.0, |t| 100.0 * t as f64 / clock_ticks_per_s() / wall_s),
                rss_kib,
                peak_rss_kib,
            }
        })
        .collect();
    if let Some(mut h) = hog {
        let _ = h.kill();
        let _ = h.wait();
    }
    Ok(SetupReport {
        setup: setup.name(),
        fifo: setup.fifo,
        hog: setup.hog,
        beside: setup.beside,
        seconds,
        loop_: probe?,
        processes,
        viewer_messages,
    })
}

/// Every thread of `pid` under `SCHED_FIFO` at `priority` on `cpu`, as
/// systemd's `CPUSchedulingPolicy=fifo` and `CPUAffinity=` put a service.
fn set_fifo(pid: u32, priority: i32, cpu: usize) -> Result<()> {
    for tid in threads(pid)? {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: plain syscall on a thread id, with a valid parameter.
        if unsafe { libc::sched_setscheduler(tid, libc::SCHED_FIFO, &param) } != 0 {
            bail!(
                "sched_setscheduler({tid}): {}",
                std::io::Error::last_os_error()
            );
        }
        pin_thread(tid, cpu)?;
    }
    Ok(())
}

/// Every thread of `pid` on `cpu` (threads it starts later inherit it), as
/// `CPUAffinity=` puts a service.
fn pin(pid: u32, cpu: usize) -> Result<()> {
    threads(pid)?
        .into_iter()
        .try_for_each(|tid| pin_thread(tid, cpu))
}

fn threads(pid: u32) -> Result<Vec<libc::pid_t>> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task"))
        .with_context(|| format!("listing the threads of {pid}"))?;
    tasks
        .map(|task| {
            let name = task?.file_name();
            name.to_string_lossy().parse().context("a thread id")
        })
        .collect()
}

/// `tid` (0: the calling thread) on `cpu` alone (0 or 1 here, far below
/// `CPU_SETSIZE`).
pub(super) fn pin_thread(tid: libc::pid_t, cpu: usize) -> Result<()> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set, and `cpu` is far
    // below CPU_SETSIZE.
    let set = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        set
    };
    // SAFETY: plain syscall with a valid set of the right size.
    if unsafe { libc::sched_setaffinity(tid, std::mem::size_of_val(&set), &set) } != 0 {
        bail!(
            "sched_setaffinity({tid}, CPU {cpu}): {}",
            std::io::Error::last_os_error()
        );
    }
    Ok(())
}

pub(super) fn spawn_hog() -> Result<Child> {
    let exe = std::env::current_exe().context("finding the capstan binary")?;
    Command::new(exe)
        .args(["bench", "hog", "--cpu", &HOG_CPU.to_string()])
        .stdin(Stdio::null())
        .spawn()
        .context("starting the CPU hog")
}

/// `capstan bench hog`: pinned to `cpu`, spins until killed.
pub fn hog(args: &HogArgs) -> Result<()> {
    let realtime = node::Realtime {
        cpu: Some(args.cpu),
        ..Default::default()
    };
    realtime.apply()?;
    let mut x = 0u64;
    loop {
        x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
    }
}

/// User + system CPU time of `pid`, in clock ticks.
fn cpu_ticks(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    parse_cpu_ticks(&stat)
}

/// `utime` and `stime` are the 14th and 15th fields; the name (2nd) may
/// hold spaces and parentheses, so count from its closing one.
fn parse_cpu_ticks(stat: &str) -> Option<u64> {
    let rest = &stat[stat.rfind(')')? + 1..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let field = |k: usize| fields.get(k)?.parse::<u64>().ok();
    Some(field(11)? + field(12)?)
}

fn clock_ticks_per_s() -> f64 {
    // SAFETY: plain query.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if hz > 0 {
        hz as f64
    } else {
        100.0
    }
}

/// (VmRSS, VmHWM) of `pid`, KiB.
fn rss_kib(pid: u32) -> Option<(u64, u64)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kib = |key: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(key))?
            .split_whitespace()
            .next()?
            .parse::<u64>()
            .ok()
    };
    Some((kib("VmRSS:")?, kib("VmHWM:")?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_time_is_read_past_a_name_with_spaces() {
        let stat =
            "4242 (motor io) S 1 4242 4242 0 -1 4194560 120 0 0 0 37 5 0 0 20 0 3 0 100 1000 200";
        assert_eq!(parse_cpu_ticks(stat), Some(42));
        assert_eq!(parse_cpu_ticks("garbage"), None);
    }

    #[test]
    fn this_process_has_a_resident_set() {
        let (rss, peak) = rss_kib(std::process::id()).unwrap();
        assert!(rss > 0 && peak >= rss);
        assert!(cpu_ticks(std::process::id()).is_some());
    }
}
