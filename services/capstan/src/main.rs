//! `capstan`: the command line of the Capstan endoscope control system.

mod bench;
mod calibrate;
mod certs;
mod drive;
mod fault;
mod inspect;
mod keys;
mod live;
mod master;
mod offline;
mod operator;
mod output;
mod remote;
mod replay;
mod report;
mod system;
mod target;
mod teleop;

use anyhow::Result;
use clap::{Parser, Subcommand};
use control::Scheme;
use eval::calibration_file::BenchKind;
use eval::Scenario;
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "capstan",
    version,
    about = "Control of a tendon-driven robotic flexible endoscope"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print a scenario as TOML, every field commented with its unit.
    Scenario {
        #[arg(value_parser = ["default", "tuning"], default_value = "default")]
        which: String,
    },
    /// Run the paper's experiment and print the metrics: `--offline` runs
    /// the four schemes on the simulated rig in this process; `--live` runs
    /// them in turn (or one, `--scheme`) on a live system of processes
    /// started for it, switching its controller between runs; `--live
    /// --attach` on the running system (e.g. the deployed one, sim profile).
    Experiment(ExperimentArgs),
    /// Score the runs an MCAP log holds (a live experiment's, or a session
    /// of the deployed system) as the live experiment does: a line per run,
    /// the metrics of each whole one, the figures of each scheme's kept run.
    Report {
        /// One or more MCAP files, read as one.
        #[arg(required = true)]
        logs: Vec<PathBuf>,
        /// The scenario the runs ran (default: the paper's): their length
        /// and the onsets of the configuration changes.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Seconds of each run to score (default: the scenario's length).
        #[arg(long)]
        duration: Option<f64>,
        /// Write the runs and their metrics as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write figures 11-15 of each scheme's kept run here (the last that
        /// kept real time, else the least disturbed).
        #[arg(long)]
        plots: Option<PathBuf>,
    },
    /// Publish a log's samples again at the pace they were logged, their
    /// clock stamps moved to now, in a domain of their own (refused where a
    /// service other than a logger runs), for `echo`, `status`, a logger or
    /// a viewer to watch a recorded session; Ctrl-C stops it.
    Replay(ReplayArgs),
    /// Start rig-sim and every service as a local development system; Ctrl-C stops it.
    Up {
        #[arg(long, default_value = "capstan")]
        domain: String,
        #[command(flatten)]
        live: live::LiveArgs,
        /// Run no live view (by default it serves on 127.0.0.1:8765).
        #[arg(long, conflicts_with = "viz_addr")]
        no_viz: bool,
    },
    /// Lead the system's reference with a CSV trajectory
    /// (`time_s,chi_ref_dof1_mm,chi_ref_dof2_mm`) through the reference
    /// lease, from where the reference stands, then give it back.
    Drive {
        #[arg(long)]
        csv: PathBuf,
        #[command(flatten)]
        target: target::Target,
    },
    /// Every service alive or dead, and each topic's rate and last sample age.
    Status {
        #[command(flatten)]
        target: target::Target,
        #[command(flatten)]
        remote: remote::RemoteArgs,
        #[arg(long)]
        json: bool,
    },
    /// Print a topic's samples as JSON lines (e.g. `motor/state`).
    Echo {
        topic: String,
        #[command(flatten)]
        target: target::Target,
        /// Stop after this many samples.
        #[arg(long)]
        count: Option<u64>,
        #[command(flatten)]
        remote: remote::RemoteArgs,
    },
    /// The full evaluation: subjects x tools x schemes x trials, with ANOVA.
    Study {
        #[arg(long, default_value_t = 20)]
        subjects: u32,
        #[arg(long, default_value_t = 3)]
        trials: u32,
        #[command(flatten)]
        outputs: Outputs,
    },
    /// The system graph: the processes and their topics as a mermaid
    /// flowchart and a table (what the README shows).
    Graph,
    /// Every result table of the offline reproduction as markdown: what
    /// `docs/results.md` holds (`capstan results > docs/results.md`).
    Results,
    /// Switch the active controller to SCHEME at its next cycle, bumpless;
    /// with `--instance NAME`, that instance takes the lease (and SCHEME, if given).
    Switch {
        scheme: Option<Scheme>,
        /// The controller instance that takes over (started with `--instance NAME`).
        #[arg(long)]
        instance: Option<String>,
        #[command(flatten)]
        target: target::Target,
        #[command(flatten)]
        remote: remote::RemoteArgs,
    },
    /// Teleoperation's state: enable it (the tip follows the master device
    /// while its deadman is held), disable it, or read it.
    Teleop {
        #[arg(value_enum, required_unless_present_any = ["keys", "play"])]
        action: Option<teleop::Action>,
        /// Be the master device from this terminal: arrows, space for the
        /// deadman, c clutch, m mode, q quits.
        #[arg(long, conflicts_with_all = ["action", "play"])]
        keys: bool,
        /// Be the simulated master device, playing this operator trace.
        #[arg(long, conflicts_with = "action")]
        play: Option<PathBuf>,
        /// With --play: from the start again at its end, until stopped.
        #[arg(long, requires = "play")]
        repeat: bool,
        /// The FIFO the teleop process reads as its device [default: the
        /// one `capstan up` makes for the domain, else the deployed
        /// system's, /run/capstan/master.fifo].
        #[arg(long)]
        device: Option<PathBuf>,
        /// With --keys: the teleop process's mapping (default: the
        /// generic gamepad's, as the process's).
        #[arg(long)]
        mapping: Option<PathBuf>,
        #[command(flatten)]
        target: target::Target,
        #[command(flatten)]
        remote: remote::RemoteArgs,
    },
    /// The system's own certificate authority and its machines'
    /// certificates, for the gateway's mutual TLS.
    Certs {
        #[command(subcommand)]
        command: certs::CertsCommand,
    },
    /// Run the calibration protocol for the scenario's endoscope and tool
    /// and write the calibration file the controller loads: `--live` on
    /// the rig through its processes (`rig-sim` laid out as the bench,
    /// `motor-io`, `ads`; about 3 minutes), `--offline` on the in-process
    /// plant with the ADS measurement model.
    Calibrate {
        #[command(flatten)]
        place: Place,
        #[arg(long)]
        scenario: Option<PathBuf>,
        #[arg(long, default_value_t = eval::experiment::CALIBRATION_SEED)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Inject a fault into a running system (the deployed one by default):
    /// hardware faults through the simulated rig, a broken controller, a
    /// rogue publisher or a broken angle-detecting system played by this
    /// process.
    Fault {
        #[command(subcommand)]
        command: fault::FaultCommand,
        #[command(flatten)]
        target: target::Target,
    },
    /// Performance figures of the live system, with baselines, as JSON.
    Bench {
        #[command(subcommand)]
        command: bench::BenchCommand,
    },
    /// Tune every scheme's gains by the same automatic procedure on the
    /// tuning scenario and write the gains file.
    Tune {
        #[arg(long, default_value = "data/gains.toml")]
        out: PathBuf,
        /// Evaluation scenario whose ADS, endoscope and calibration the
        /// tuning scenario takes (default: the paper's).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Tune only these schemes (comma-separated); the others keep the
        /// gains of the file being replaced.
        #[arg(long, value_delimiter = ',')]
        scheme: Vec<Scheme>,
    },
}

/// Where a command runs: `--offline` (the simulated rig in this process)
/// or `--live` (the rig through a live system of processes).
#[derive(clap::Args)]
#[group(required = true, multiple = false)]
struct Place {
    #[arg(long)]
    offline: bool,
    #[arg(long)]
    live: bool,
}

impl Place {
    fn kind(&self) -> BenchKind {
        if self.live {
            BenchKind::Live
        } else {
            BenchKind::Offline
        }
    }
}

/// Where a run writes its results, and which gains it runs with.
#[derive(clap::Args)]
pub struct Outputs {
    /// Write the results as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write the PNG figures into this folder.
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// Gains file (default: the tuned gains shipped with Capstan).
    #[arg(long)]
    pub gains: Option<PathBuf>,
}

#[derive(clap::Args)]
struct ExperimentArgs {
    #[command(flatten)]
    place: Place,
    /// Live: run on the system already running (`--domain`,
    /// `--ipc-root`; default: the deployed one) instead of starting one.
    /// Its rig and reference must run the scenario and seed given here.
    #[arg(long, requires = "live")]
    attach: bool,
    #[command(flatten)]
    target: target::Target,
    #[arg(long)]
    scenario: Option<PathBuf>,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Live: only this scheme (default: all four in turn).
    #[arg(long)]
    scheme: Option<Scheme>,
    /// Live: seconds of scenario time to run and score per scheme
    /// (default: the scenario's length).
    #[arg(long)]
    duration: Option<f64>,
    /// Live: the MCAP log (default: `capstan.mcap` in the system's run
    /// folder).
    #[arg(long)]
    log: Option<PathBuf>,
    /// The calibration file (default live: the simulated rig's,
    /// `data/calibration-sim.toml`, which the offline comparison also
    /// uses; default offline: the offline protocol's, run at start).
    #[arg(long)]
    calibration: Option<PathBuf>,
    /// Live: drive the tip through teleop with the simulated master
    /// device replaying this operator trace (`time_s,x,y,deadman,clutch`;
    /// `data/teleop/operator-trace.csv` ships), scored against the
    /// reference teleop had the system publish.
    /// Offline: the same trace through the teleop core in this process.
    #[arg(long, conflicts_with = "attach")]
    operator: Option<PathBuf>,
    /// Operator: unplug the master device this many seconds into each run.
    #[arg(long, requires = "operator")]
    unplug_at: Option<f64>,
    /// Operator: for this long before it is plugged back (s).
    #[arg(long, requires = "unplug_at", default_value_t = 1.0)]
    unplug_for: f64,
    #[command(flatten)]
    outputs: Outputs,
}

#[derive(clap::Args)]
struct ReplayArgs {
    log: PathBuf,
    #[arg(long, default_value = "replay")]
    domain: String,
    /// The folder of the domain's iceoryx2 files (default: iceoryx2's own).
    #[arg(long)]
    ipc_root: Option<PathBuf>,
    /// Times as fast as logged.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Only these topics (comma-separated, e.g. `ads/shape,config/state`).
    #[arg(long, value_delimiter = ',')]
    topic: Vec<String>,
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Scenario { which } => {
            let s = if which == "tuning" {
                Scenario::tuning()
            } else {
                Scenario::paper()
            };
            print!("{}", s.to_commented_toml());
            Ok(())
        }
        Command::Experiment(args) => experiment(args),
        Command::Study {
            subjects,
            trials,
            outputs,
        } => offline::study(subjects, trials, &outputs),
        Command::Results => offline::results(),
        Command::Graph => {
            print!("{}", msgs::graph::readme_section());
            Ok(())
        }
        Command::Calibrate {
            place,
            scenario,
            seed,
            out,
        } => calibrate::calibrate(place.kind(), scenario.as_deref(), seed, &out),
        Command::Bench { command } => bench::run(&command),
        Command::Tune {
            out,
            scenario,
            scheme,
        } => offline::tune(&out, scenario.as_deref(), &scheme),
        Command::Switch {
            scheme,
            instance,
            target,
            remote,
        } => match remote.link(false)? {
            Some(link) => live::switch(scheme, instance.as_deref(), remote::Via::Remote(&link)),
            None => live::switch(
                scheme,
                instance.as_deref(),
                remote::Via::Local(&target.domain()?),
            ),
        },
        Command::Certs { command } => certs::run(&command),
        Command::Teleop {
            action,
            keys,
            play,
            repeat,
            device,
            mapping,
            target,
            remote,
        } => {
            // A console outlives a cut network; a one-shot command does not.
            let link = remote.link(action.is_none())?;
            let replay = |trace: &std::path::Path| {
                let plan = operator::OperatorPlan {
                    trace: Some(trace),
                    duration_s: None,
                    unplug: None,
                };
                operator::load_replay(&plan).map(|(r, _)| r)
            };
            let mapping = || ::teleop::Mapping::load(mapping.as_deref());
            match (action, play, link) {
                (Some(action), _, Some(link)) => {
                    teleop::command(action, remote::Via::Remote(&link))
                }
                (Some(action), _, None) => {
                    teleop::command(action, remote::Via::Local(&target.domain()?))
                }
                (None, Some(trace), Some(link)) => {
                    master::play_remote(&link, replay(&trace)?, repeat)
                }
                (None, Some(trace), None) => {
                    let device = teleop::master_device(device, &target.domain()?)?;
                    master::play_forever(&device, replay(&trace)?, repeat)
                }
                (None, None, Some(link)) => {
                    let mut device = remote::RemoteDevice::open(&link)?;
                    keys::run(&mut device, "the gateway", &mapping()?)
                }
                (None, None, None) => {
                    debug_assert!(keys);
                    let path = teleop::master_device(device, &target.domain()?)?;
                    let mut device = master::open(&path)?;
                    keys::run(&mut device, &path.display().to_string(), &mapping()?)
                }
            }
        }
        Command::Report {
            logs,
            scenario,
            duration,
            json,
            plots,
        } => report::report(
            &logs,
            scenario.as_deref(),
            duration,
            json.as_deref(),
            plots.as_deref(),
        ),
        Command::Replay(args) => replay(args),
        Command::Up {
            domain,
            mut live,
            no_viz,
        } => {
            if !no_viz && live.viz_addr.is_none() {
                live.viz_addr = Some(live::DEFAULT_VIZ_ADDR.into());
            }
            live::up(&domain, &live)
        }
        Command::Drive { csv, target } => drive::run(&csv, &target.domain()?),
        Command::Status {
            target,
            remote,
            json,
        } => match remote.link(false)? {
            Some(link) => inspect::print_status(&link.status()?, json),
            None => inspect::status(&target.domain()?, json),
        },
        Command::Fault { command, target } => fault::run(command, &target.domain()?),
        Command::Echo {
            topic,
            target,
            count,
            remote,
        } => match remote.link(true)? {
            Some(link) => {
                node::signals::install();
                link.echo(&topic, count)
            }
            None => inspect::echo(&target.domain()?, &topic, count),
        },
    }
}

fn experiment(a: ExperimentArgs) -> Result<()> {
    if let (BenchKind::Offline, Some(trace)) = (a.place.kind(), &a.operator) {
        if a.unplug_at.is_some() {
            anyhow::bail!(
                "--unplug-at: the offline operator experiment has no device to unplug; add --live"
            );
        }
        return offline::operator(
            trace,
            a.scenario.as_deref(),
            a.seed,
            a.calibration.as_deref(),
            &a.outputs,
        );
    }
    if matches!(a.place.kind(), BenchKind::Offline) {
        return offline::experiment(
            a.scenario.as_deref(),
            a.seed,
            a.calibration.as_deref(),
            &a.outputs,
        );
    }
    if !a.attach && a.target.given() {
        anyhow::bail!("--domain and --ipc-root name a running system: add --attach");
    }
    if a.attach && a.log.is_some() {
        anyhow::bail!("--log: an attached system's own logger writes the log");
    }
    let schemes = a.scheme.map_or(Scheme::ALL.to_vec(), |s| vec![s]);
    let attached = a.attach.then(|| a.target.domain()).transpose()?;
    let args = live::LiveArgs {
        scheme: schemes[0],
        seed: a.seed,
        scenario: a.scenario,
        log: a.log,
        calibration: a.calibration,
        gateway: None,
        viz_addr: None,
    };
    if let Some(trace) = &a.operator {
        let plan = operator::OperatorPlan {
            trace: Some(trace),
            duration_s: a.duration,
            unplug: a.unplug_at.map(|at_s| master::Unplug {
                at_s,
                for_s: a.unplug_for,
            }),
        };
        return operator::experiment(&args, &schemes, &plan, &a.outputs);
    }
    live::experiment(&args, &schemes, a.duration, attached.as_ref(), &a.outputs)
}

fn replay(a: ReplayArgs) -> Result<()> {
    let domain = node::Domain::new(&a.domain)?;
    let domain = match a.ipc_root {
        Some(root) => domain.with_root(root)?,
        None => domain,
    };
    replay::replay(&a.log, &domain, a.speed, &a.topic)
}
