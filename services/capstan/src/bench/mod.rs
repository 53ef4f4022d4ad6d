//! `capstan bench`: the performance figures of the live system, each with
//! its baseline in the same run, as JSON (BENCHMARKS.md says what each
//! measured, where and what limits it).

mod control_loop;
mod edge;
mod host;
mod ipc;
mod netem;
mod netns;
mod probe;
mod remote;
pub(crate) mod summary;
mod teleop;
mod viewer;
mod zenoh;

use crate::live::{self, LiveArgs};
use crate::system::{self, System};
use anyhow::Result;
use control_loop::Beside;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::service::ipc::Service as Ipc;
use probe::{LoopProbe, LoopReport};
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(clap::Subcommand, Debug)]
pub enum BenchCommand {
    /// One-way latency: iceoryx2 (event-driven, busy polling) against a
    /// Unix socket and a pipe; and board frame in -> command frame out
    /// through motor-io and the controller.
    Ipc(ipc::IpcArgs),
    /// The control loop on the live system: period jitter, frame-to-command
    /// latency, deadline misses, CPU and memory per process; with and
    /// without SCHED_FIFO, with and without a CPU hog.
    Loop(control_loop::LoopArgs),
    /// An operator input's way to the motors: from its arrival in teleop
    /// to the first command frame written that follows it, on the live
    /// system driven by the simulated master device.
    Teleop(teleop::TeleopArgs),
    /// Capstan across two machines on one (network namespaces "sbc" and
    /// "console", TLS): telemetry and command latency, a cut link, delay
    /// and loss, and the peers that must be refused. Root only.
    Remote(remote::RemoteArgs),
    /// zenoh alone, as the gateway and a console use it (mutual TLS, on
    /// loopback, nothing else running): each telemetry put to its callback.
    Zenoh(zenoh::ZenohArgs),
    /// The sending side of `bench ipc` (started by it).
    #[command(hide = true)]
    IpcPeer(ipc::PeerArgs),
    /// Spins on one CPU until killed (started by `bench loop`).
    #[command(hide = true)]
    Hog(control_loop::HogArgs),
}

pub fn run(command: &BenchCommand) -> Result<()> {
    match command {
        BenchCommand::Ipc(args) => ipc::run(args),
        BenchCommand::Loop(args) => control_loop::run(args),
        BenchCommand::Teleop(args) => teleop::run(args),
        BenchCommand::Remote(args) => remote::run(args),
        BenchCommand::Zenoh(args) => zenoh::run(args),
        BenchCommand::IpcPeer(args) => ipc::peer(args),
        BenchCommand::Hog(args) => control_loop::hog(args),
    }
}

/// What the figures were measured on.
fn machine() -> serde_json::Value {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = cpuinfo
        .lines()
        .find_map(|l| l.strip_prefix("model name"))
        .map(|l| l.trim_start_matches([' ', '\t', ':']).to_string());
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default();
    serde_json::json!({
        "cpus": std::thread::available_parallelism().map_or(1, |n| n.get()),
        "cpu_model": model,
        "kernel": kernel.trim(),
    })
}

/// The live system as `capstan up` starts it (with its logger), watched
/// on `motor/state`.
struct LiveRun {
    system: System,
    node: iceoryx2::node::Node<Ipc>,
    states: Subscriber<Ipc, msgs::MotorState, ()>,
    log: Option<PathBuf>,
    /// The gateway's console, when the run has one.
    edge: Option<edge::Edge>,
    /// The live view's Foxglove client, when the run has one.
    viewer: Option<viewer::Viewer>,
}

impl LiveRun {
    /// The system under `scheme`, and `beside` it the gateway on loopback
    /// with a console watching and playing the operator trace, or the live
    /// view with a Foxglove client reading everything.
    fn start(domain: &str, scheme: control::Scheme, beside: Beside) -> Result<Self> {
        let args = LiveArgs::with_scheme(scheme);
        let mut spec = live::spec(domain, &args, Some(system::run_dir(domain).join("logs")));
        let edge_dir = spec.run_dir.join("edge");
        let mut edge = (beside == Beside::Gateway)
            .then(|| edge::Edge::prepare(&edge_dir, &spec.master_device()))
            .transpose()?;
        spec.gateway = edge.as_ref().map(|e| e.config.clone());
        if beside == Beside::LiveView {
            spec.viz = Some(format!("127.0.0.1:{}", edge::free_port()?));
        }
        let node = live::observer(&live::own_domain(domain)?, "capstan-bench")?;
        let states = msgs::subscriber(&node, msgs::service::MOTOR_STATE)?;
        let mut system = System::start(&spec)?;
        live::wait_until_commanding(Some(&mut system), &node)?;
        if let Some(edge) = &mut edge {
            edge.connect_console()?;
        }
        let viewer = spec
            .viz
            .as_deref()
            .map(viewer::Viewer::connect)
            .transpose()?;
        Ok(Self {
            system,
            node,
            states,
            log: spec.log,
            edge,
            viewer,
        })
    }

    fn pids(&self) -> Vec<(&'static str, u32)> {
        self.system.pids()
    }

    /// Watches the loop for `window`.
    fn watch(&mut self, window: Duration) -> Result<LoopReport> {
        let mut probe = LoopProbe::default();
        let host = host::CpuTimes::now();
        // Only samples from now on.
        while let Ok(Some(_)) = self.states.receive() {}
        let end = Instant::now() + window;
        while Instant::now() < end {
            while let Ok(Some(s)) = self.states.receive() {
                probe.observe(&s);
            }
            self.system.ensure_running("during the benchmark")?;
            if !node::keep_running(&self.node, Duration::from_millis(5)) {
                anyhow::bail!("interrupted");
            }
        }
        if let Some(edge) = &mut self.edge {
            edge.ensure_running()?;
        }
        if let Some(viewer) = &mut self.viewer {
            viewer.ensure_running()?;
        }
        Ok(probe.report(host::CpuTimes::now().steal_percent_since(&host)))
    }

    fn stop(mut self) {
        drop(self.edge.take());
        drop(self.viewer.take());
        for (name, status) in self.system.stop() {
            if !status.is_some_and(|s| s.success()) {
                eprintln!("{name} did not stop cleanly: {status:?}");
            }
        }
        if let Some(log) = self.log {
            let _ = std::fs::remove_file(log);
        }
    }
}
