//! The scaffolding every Capstan service uses, so a service's `main` is a
//! few lines: `--config FILE` (TOML, validated, errors name the field) and
//! `--domain NAME` (isolates parallel systems), tracing, an iceoryx2 node in
//! the domain with dead-node cleanup, systemd readiness and watchdog pings
//! (no-ops outside systemd), and optional real-time setup.
//!
//! SIGTERM and SIGINT end a service: [`keep_running`] says stop from then
//! on. SIGABRT (systemd's watchdog) ends it at once ([`signals`]).

pub mod alloc;
mod bounded;
pub mod config;
pub mod domain;
pub mod event;
pub mod fifo;
pub mod realtime;
pub mod shell;
pub mod signals;
pub mod systemd;
mod unix_clock;

pub use unix_clock::UnixClock;

pub use bounded::Bounded;
pub use config::{load_toml, parse_in_range, ConfigError, RangeError};
pub use domain::{Domain, DomainError};
pub use realtime::{Realtime, RealtimeError};
pub use shell::{Core, Pace, Ports, Process};
pub use systemd::Watchdog;

/// The iceoryx2 node every process opens.
pub type IpcNode = iceoryx2::node::Node<iceoryx2::service::ipc::Service>;

use iceoryx2::prelude::*;
use std::path::PathBuf;

/// The command-line options every service takes.
#[derive(Debug, Clone, clap::Args)]
pub struct ServiceArgs {
    /// Configuration file (TOML).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Isolates this system's shared memory from any other on the machine.
    #[arg(long, default_value = "capstan")]
    pub domain: String,
    /// Directory for iceoryx2's files (deployment: under /run).
    #[arg(long)]
    pub ipc_root: Option<PathBuf>,
}

impl ServiceArgs {
    /// The domain these options name, with its root when given.
    pub fn domain(&self) -> Result<Domain, DomainError> {
        let domain = Domain::new(&self.domain)?;
        match &self.ipc_root {
            Some(root) => domain.with_root(root),
            None => Ok(domain),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Domain(#[from] DomainError),
    #[error("node name {0:?}: {1:?}")]
    Name(String, SemanticStringError),
    #[error("creating the iceoryx2 node {name:?} in domain {domain}: {message}")]
    Create {
        name: String,
        domain: String,
        message: String,
    },
}

/// Paces a fixed-period loop on absolute deadlines, so the period does not
/// drift with the work done per cycle; after an overrun it starts afresh
/// rather than bursting to catch up.
#[derive(Debug)]
pub struct Ticker {
    period: std::time::Duration,
    next: std::time::Instant,
}

impl Ticker {
    pub fn new(period: std::time::Duration) -> Self {
        Self {
            period,
            next: std::time::Instant::now(),
        }
    }

    /// Sleeps until the next deadline.
    pub fn wait(&mut self) {
        self.next += self.period;
        match self.next.checked_duration_since(std::time::Instant::now()) {
            Some(left) => std::thread::sleep(left),
            None => self.next = std::time::Instant::now(),
        }
    }
}

/// Waits `cycle` on `node`; false once SIGTERM or SIGINT asked the process
/// to stop, on this call and every later one. Any other signal that cuts
/// the sleep short (SIGCONT after a SIGSTOP, a debugger) is no request to
/// stop: a process stopped and continued goes on.
pub fn keep_running(node: &Node<ipc::Service>, cycle: std::time::Duration) -> bool {
    if !signals::stop_requested() {
        // Fails only when a signal cut the sleep short: the latch says why.
        let _ = node.wait(cycle);
    }
    !signals::stop_requested()
}

/// CLOCK_MONOTONIC now, in nanoseconds: the one clock every process stamps
/// its samples with, so stamps compare across processes.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid clock id and a valid out-pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}

/// Starts logging: under systemd to the journal (levels become its
/// priorities, an event's fields its own `F_`-prefixed fields), elsewhere
/// to stderr. `RUST_LOG` overrides the `info` default.
pub fn init_tracing() {
    init_tracing_with(tracing_subscriber::layer::Identity::new());
}

/// [`init_tracing`], and `layer` beside it: what the gateway uses to count
/// the refusals its libraries log below `info`. `layer` must filter itself
/// (`Layer::with_filter`): an unfiltered one would enable every callsite.
pub fn init_tracing_with<L>(layer: L)
where
    L: tracing_subscriber::Layer<tracing_subscriber::Registry> + Send + Sync + 'static,
{
    use tracing_subscriber::prelude::*;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let output = match journal() {
        Some(journal) => journal.with_filter(filter).boxed(),
        None => {
            use std::io::IsTerminal;
            tracing_subscriber::fmt::layer()
                .with_ansi(std::io::stderr().is_terminal())
                .with_writer(std::io::stderr)
                .with_filter(filter)
                .boxed()
        }
    };
    // A second call (tests) keeps the first subscriber.
    let _ = tracing_subscriber::registry()
        .with(vec![layer.boxed(), output])
        .try_init();
}

/// The journal, when systemd connected our output to it (it says so in
/// `JOURNAL_STREAM`) and its socket opens.
fn journal() -> Option<tracing_journald::Layer> {
    std::env::var_os("JOURNAL_STREAM")?;
    match tracing_journald::layer() {
        Ok(layer) => Some(layer),
        Err(e) => {
            eprintln!("the journal's socket: {e}; logging to stderr");
            None
        }
    }
}

/// An iceoryx2 node named `name` in `domain`. Creating it removes what dead
/// nodes of the domain left behind (their shared memory), so a restarted
/// service never trips over its crashed predecessor.
pub fn open_node(domain: &Domain, name: &str) -> Result<Node<ipc::Service>, NodeError> {
    let node_name = NodeName::new(name).map_err(|e| NodeError::Name(name.into(), e))?;
    let mut config = domain.iceoryx_config()?;
    config.global.node.cleanup_dead_nodes_on_creation = true;
    signals::install();
    NodeBuilder::new()
        .name(&node_name)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| NodeError::Create {
            name: name.into(),
            domain: domain.to_string(),
            message: format!("{e:?}"),
        })
}

/// Scenario time 0 shared by the processes of one run, so `rig-sim`'s
/// configuration schedule, `reference`'s trajectory and the truth stamps
/// line up although the processes start at different moments.
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct EpochArgs {
    /// CLOCK_MONOTONIC nanoseconds of scenario time 0 (default: this
    /// process's start). `capstan up` gives every process the same one.
    #[arg(long)]
    pub epoch_ns: Option<u64>,
}

impl EpochArgs {
    pub fn epoch_ns(&self) -> u64 {
        self.epoch_ns.unwrap_or_else(monotonic_ns)
    }
}

/// Scenario time at `now_ns` for a run that started at `epoch_ns`, in
/// seconds; negative before the start.
pub fn scenario_time_s(epoch_ns: u64, now_ns: u64) -> f64 {
    (i128::from(now_ns) - i128::from(epoch_ns)) as f64 * 1e-9
}

/// Sends `request` on `client` and waits up to `within` for the answer;
/// `None` if none came (the server is not running, or too slow).
pub fn ask<Req, Resp>(
    client: &iceoryx2::port::client::Client<ipc::Service, Req, (), Resp, ()>,
    request: Req,
    within: std::time::Duration,
) -> Result<Option<Resp>, String>
where
    Req: std::fmt::Debug + ZeroCopySend + Copy,
    Resp: std::fmt::Debug + ZeroCopySend + Copy,
{
    let pending = client.send_copy(request).map_err(|e| format!("{e:?}"))?;
    let deadline = std::time::Instant::now() + within;
    while std::time::Instant::now() < deadline {
        if let Ok(Some(reply)) = pending.receive() {
            return Ok(Some(*reply));
        }
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    Ok(None)
}
