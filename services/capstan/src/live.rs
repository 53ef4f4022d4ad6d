//! The commands that run or steer the live system: `up`, `experiment
//! --live` and `switch`.

use crate::offline::{load_gains, load_scenario};
use crate::output::write_json;
use crate::system::{self, Spec, System};
use anyhow::{bail, Context, Result};
use control::Scheme;
use eval::experiment::{table, ExperimentReport};
use eval::pace::{self, Pace};
use eval::run::Trace;
use eval::RigScenario;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::service::ipc::Service as Ipc;
use setup::CalibrationFile;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// What `up` and `experiment --live` share.
#[derive(clap::Args, Debug, Clone)]
pub struct LiveArgs {
    /// The scheme the controller starts with.
    #[arg(long, default_value = "feedback")]
    pub scheme: Scheme,
    /// Seed of the reference and of the rig's noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// The MCAP log (default: `capstan.mcap` in the run folder,
    /// `$XDG_RUNTIME_DIR/capstan/<domain>` or the temporary folder's: the
    /// system logs about 150 MB per 40 s).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// The calibration file the controller loads (default: the simulated
    /// rig's, `data/calibration-sim.toml`; `capstan calibrate --live` makes one).
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Start the gateway too, with this config (`gateway.toml`; certificates
    /// from `capstan certs`): consoles and monitors reach the system over
    /// the network.
    #[arg(long, value_name = "CONFIG")]
    pub gateway: Option<PathBuf>,
    /// Serve the live view for Foxglove on HOST:PORT (`capstan up` serves
    /// it on 127.0.0.1:8765 unless --no-viz).
    #[arg(long, value_name = "HOST:PORT")]
    pub viz_addr: Option<String>,
}

impl LiveArgs {
    /// The default system (seed 1, the paper's scenario) under `scheme`,
    /// as the benches run it.
    pub fn with_scheme(scheme: Scheme) -> Self {
        Self {
            scheme,
            seed: 1,
            scenario: None,
            log: None,
            calibration: None,
            gateway: None,
            viz_addr: None,
        }
    }
}

/// Where `capstan up` serves the live view: where Foxglove looks first.
pub const DEFAULT_VIZ_ADDR: &str = "127.0.0.1:8765";

/// Time the services get to come up before scenario time 0.
const START_MARGIN: Duration = Duration::from_secs(3);

pub(crate) fn spec(domain: &str, live: &LiveArgs, service_logs: Option<PathBuf>) -> Spec {
    Spec {
        domain: domain.into(),
        scheme: live.scheme,
        seed: live.seed,
        scenario: live.scenario.clone(),
        epoch_ns: node::monotonic_ns() + START_MARGIN.as_nanos() as u64,
        run_dir: system::run_dir(domain),
        log: Some(
            live.log
                .clone()
                .unwrap_or_else(|| system::run_dir(domain).join("capstan.mcap")),
        ),
        service_logs,
        calibration: live.calibration.clone(),
        bench: None,
        gateway: live.gateway.clone(),
        viz: live.viz_addr.clone(),
    }
}

pub(crate) fn observer(domain: &node::Domain, name: &str) -> Result<iceoryx2::node::Node<Ipc>> {
    Ok(node::open_node(domain, name)?)
}

/// A domain of a system this process starts.
pub(crate) fn own_domain(name: &str) -> Result<node::Domain> {
    Ok(node::Domain::new(name)?)
}

/// Waits until a controller's command reaches `motor/command`, watching
/// the services when we started them.
pub(crate) fn wait_until_commanding(
    mut system: Option<&mut System>,
    node: &iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
) -> Result<()> {
    let commands = msgs::subscriber::<msgs::MotorCommand>(node, msgs::service::MOTOR_COMMAND)?;
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if let Ok(Some(_)) = commands.receive() {
            return Ok(());
        }
        if let Some(system) = system.as_deref_mut() {
            system.ensure_running("during start-up")?;
        }
        if Instant::now() > deadline || !node::keep_running(node, Duration::from_millis(5)) {
            bail!("no command on motor/command within 30 s of start-up");
        }
    }
}

/// `capstan up`: starts the system and keeps it up until Ctrl-C.
pub fn up(domain: &str, live: &LiveArgs) -> Result<()> {
    let start = Instant::now();
    let spec = spec(domain, live, None);
    let mut system = System::start(&spec)?;
    let node = observer(&own_domain(domain)?, "capstan-up")?;
    wait_until_commanding(Some(&mut system), &node)?;
    println!(
        "capstan up in domain {domain} after {:.1} s: {}",
        start.elapsed().as_secs_f64(),
        system
            .pids()
            .iter()
            .map(|(n, p)| format!("{n} ({p})"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    if let Some(addr) = &spec.viz {
        println!("live view: open ws://{addr} in Foxglove (layout: deploy/foxglove/capstan.json)");
    }
    if let Some(log) = &spec.log {
        println!("logging to {}; Ctrl-C stops", log.display());
    }
    let outcome = loop {
        if !node::keep_running(&node, Duration::from_millis(100)) {
            break Ok(());
        }
        if let Some((name, status)) = system.exited() {
            break Err(anyhow::anyhow!(
                "{name} exited ({status}); stopping the system"
            ));
        }
    };
    for (name, status) in system.stop() {
        let how = status.map_or("killed".to_string(), |s| s.to_string());
        eprintln!("{name}: {how}");
    }
    outcome
}

/// `capstan experiment --live`: the four schemes in turn on one live
/// system, switched at runtime between runs, each run on the same scenario
/// and seed and scored on `truth/state` exactly like the offline run, which
/// it also runs for comparison. `duration_s` defaults to the scenario's
/// length.
pub fn experiment(
    live: &LiveArgs,
    schemes: &[Scheme],
    duration_s: Option<f64>,
    attach: Option<&node::Domain>,
    outputs: &crate::Outputs,
) -> Result<()> {
    outputs.check_writable()?;
    let scenario = load_scenario(live.scenario.as_deref())?;
    let duration_s = duration_s.unwrap_or(scenario.duration_s);
    if !(1.0..=scenario.duration_s).contains(&duration_s) {
        bail!(
            "--duration {duration_s}: expected 1 to {} s (the scenario's length)",
            scenario.duration_s
        );
    }
    let first = *schemes.first().context("no scheme to run")?;
    // First, so a bad gains or calibration file fails before the live runs.
    let offline = offline_traces(live, outputs, &scenario, schemes, duration_s)?;
    let target = Target::of(live, first, attach)?;
    let (traces, tallies) = live_traces(&target, &scenario, live.seed, schemes, duration_s)?;
    let onsets: Vec<f64> = scenario
        .change_onsets_s()
        .into_iter()
        .filter(|&t| t < duration_s)
        .collect();
    let report = |traces: &[Trace]| {
        let runs = schemes.iter().copied().zip(traces);
        ExperimentReport::scored(scenario.clone(), live.seed, runs, &onsets)
    };
    let (live_report, offline_report) = (report(&traces), report(&offline));
    print_comparison(duration_s, &live_report, &offline_report);
    if let Some(p) = &outputs.json {
        let value = serde_json::json!({
            "mode": "live",
            "duration_s": duration_s,
            "scenario": live_report.scenario,
            "seed": live_report.seed,
            "schemes": live_report.schemes,
            "offline": { "schemes": offline_report.schemes },
            "truth": tallies,
            "log": target.log(),
        });
        write_json(p, &value)?;
    }
    if let Some(dir) = &outputs.plots {
        let pairs: Vec<_> = schemes.iter().copied().zip(traces.iter()).collect();
        for p in eval::plots::experiment_figures(dir, &pairs)? {
            eprintln!("wrote {}", p.display());
        }
    }
    Ok(())
}

/// Each scheme's run in turn on the target system, and its truth tally;
/// the services we started are stopped after the last.
fn live_traces(
    target: &Target,
    scenario: &setup::Scenario,
    seed: u64,
    schemes: &[Scheme],
    duration_s: f64,
) -> Result<(Vec<Trace>, Vec<TruthTally>)> {
    let mut bench = Bench::open(&target.domain)?;
    let mut system = match &target.own {
        Some(spec) => Some(System::start(spec)?),
        None => None,
    };
    wait_until_commanding(system.as_mut(), &bench.node)
        .with_context(|| format!("in domain {}", target.domain))?;
    let mut runs = Runs {
        system: system.as_mut(),
        bench: &mut bench,
        epoch_ns: target.epoch_ns(),
        count: 0,
    };
    let kept: Vec<_> = schemes
        .iter()
        .map(|&scheme| runs.in_real_time(scheme, scenario, seed, duration_s))
        .collect::<Result<_>>()?;
    for (name, status) in system.map(System::stop).unwrap_or_default() {
        if !status.is_some_and(|s| s.success()) {
            eprintln!("{name} did not stop cleanly: {status:?}");
        }
    }
    Ok(kept.into_iter().unzip())
}

/// The system an experiment runs on: our own in its own domain, or the
/// running one it attaches to.
struct Target {
    own: Option<Spec>,
    domain: node::Domain,
}

impl Target {
    fn of(live: &LiveArgs, first: Scheme, attach: Option<&node::Domain>) -> Result<Self> {
        if let Some(domain) = attach {
            return Ok(Self {
                own: None,
                domain: domain.clone(),
            });
        }
        let name = format!("exp{}", std::process::id());
        let args = LiveArgs {
            scheme: first,
            ..live.clone()
        };
        let spec = spec(&name, &args, Some(system::run_dir(&name).join("logs")));
        Ok(Self {
            domain: own_domain(&name)?,
            own: Some(spec),
        })
    }

    /// The first run's time 0 (a running system announces its own: 0).
    fn epoch_ns(&self) -> u64 {
        self.own.as_ref().map_or(0, |s| s.epoch_ns)
    }

    /// Our own system's log.
    fn log(&self) -> Option<&PathBuf> {
        self.own.as_ref().and_then(|s| s.log.as_ref())
    }
}

/// The same schemes offline on the calibration the live controller ran
/// on, so the two runs differ only in how they ran.
fn offline_traces(
    live: &LiveArgs,
    outputs: &crate::Outputs,
    scenario: &setup::Scenario,
    schemes: &[Scheme],
    duration_s: f64,
) -> Result<Vec<Trace>> {
    let gains = load_gains(outputs.gains.as_deref())?;
    let cal = CalibrationFile::load_checked(live.calibration.as_deref(), scenario)?.calibration;
    let endoscope = scenario.endoscope();
    Ok(schemes
        .iter()
        .map(|&s| {
            eval::run::run_scheme(scenario, endoscope, &cal, &gains, s, live.seed)
                .truncated(duration_s)
        })
        .collect())
}

fn print_comparison(duration_s: f64, live: &ExperimentReport, offline: &ExperimentReport) {
    println!("live, {duration_s} s per scheme:");
    print!("{}", table(live));
    println!("offline, same scenario, seed, calibration and duration:");
    print!("{}", table(offline));
    for (l, o) in live.schemes.iter().zip(&offline.schemes) {
        let (l, o, name) = (l.metrics.mse_mm2, o.metrics.mse_mm2, l.name);
        println!(
            "{name}: live MSE {:+.0} % against offline",
            100.0 * (l - o) / o
        );
    }
}

/// A run with a gap longer than the board's heartbeat timeout is repeated:
/// the whole machine froze (the rig too), and the board relaxed the tendons
/// as it must when the PC falls silent; that shows the host, not the
/// system. (Gaps over 50 ms: one in 175 s of a loaded run here, none in
/// two others.) Shorter stalls the schemes ride through.
pub(crate) const MAX_RUN_GAP_S: f64 = board::emulator::HEARTBEAT_TIMEOUT_US as f64 * 1e-6;
/// From one run's end to the next one's time 0: the reference returns to
/// its start (1.5 s) and the rig's tube to the initial configuration
/// (0.4 s), then everything holds.
const BETWEEN_RUNS: Duration = Duration::from_millis(4000);
/// The next scheme takes over this long before time 0, at rest, as a
/// scheme does on a fresh system (it commands about 1.75 s before time 0
/// there) and offline (held 1 s).
const SWITCH_BEFORE: Duration = Duration::from_millis(1750);

/// What `capstan experiment --live` listens and talks to.
pub(crate) struct Bench {
    pub node: iceoryx2::node::Node<Ipc>,
    pub truth: Subscriber<Ipc, msgs::Truth, ()>,
    pub references: Subscriber<Ipc, msgs::Reference, ()>,
    /// For the board's heartbeat timeouts during a run.
    pub states: Subscriber<Ipc, msgs::MotorState, ()>,
    runs: iceoryx2::port::publisher::Publisher<Ipc, msgs::RunStart, ()>,
}

impl Bench {
    pub(crate) fn open(domain: &node::Domain) -> Result<Self> {
        let node = observer(domain, "capstan-experiment")?;
        Ok(Self {
            truth: msgs::subscriber(&node, msgs::service::TRUTH)?,
            references: msgs::subscriber(&node, msgs::service::REFERENCE)?,
            states: msgs::subscriber(&node, msgs::service::MOTOR_STATE)?,
            runs: msgs::publisher(&node, msgs::service::EXPERIMENT_RUN)?,
            node,
        })
    }
}

/// The experiment's runs on one system: ours, or one we attached to (whose
/// every run is announced, as it did not start on our epoch).
pub(crate) struct Runs<'a> {
    pub system: Option<&'a mut System>,
    pub bench: &'a mut Bench,
    /// Time 0 of the run under way or next.
    pub epoch_ns: u64,
    /// Runs recorded so far.
    pub count: u64,
}

impl Runs<'_> {
    /// One scheme's run, repeated while the rig fell behind real time (see
    /// [`pace`]), as a bench operator discards a disturbed run.
    fn in_real_time(
        &mut self,
        scheme: Scheme,
        scenario: &setup::Scenario,
        seed: u64,
        duration_s: f64,
    ) -> Result<(Trace, TruthTally)> {
        let what = format!("the {scheme} run");
        let kept = pace::repeat_until_kept(&what, MAX_RUN_GAP_S, |_| {
            let (trace, tally) = self.run(scheme, scenario, seed, duration_s)?;
            let pace = Pace::of(trace.time_s.iter().copied(), duration_s)
                .with_board_timeouts(tally.pace.board_timeouts);
            Ok::<_, anyhow::Error>(((trace, tally), pace))
        })?;
        let (trace, mut tally) = kept.recording;
        tally.attempts = kept.attempts;
        tally.kept_attempt = kept.kept_attempt;
        tally.pace = kept.pace;
        Ok((trace, tally))
    }

    /// One run of `scheme`: the first on the system as started, each later
    /// one announced on `experiment/run`, with the scheme switched in at
    /// rest before its time 0.
    fn run(
        &mut self,
        scheme: Scheme,
        scenario: &setup::Scenario,
        seed: u64,
        duration_s: f64,
    ) -> Result<(Trace, TruthTally)> {
        self.begin(scheme)?;
        let now_ns = self.before_time_0(&format!("{scheme} took over"))?;
        eprintln!(
            "live {scheme} run {} of {duration_s} s, commanding {:.2} s before time 0...",
            self.count + 1,
            (self.epoch_ns - now_ns) as f64 * 1e-9,
        );
        let refs = scenario.references(seed);
        let run = record(self, &refs, duration_s)?;
        self.count += 1;
        Ok(run)
    }

    /// Readies the next run for `scheme`: the first on the system as
    /// started is; each later one is announced on `experiment/run`, with
    /// the scheme switched in at rest before its time 0.
    pub(crate) fn begin(&mut self, scheme: Scheme) -> Result<()> {
        if self.count > 0 || self.system.is_none() {
            self.announce()?;
            self.wait_until(self.epoch_ns - SWITCH_BEFORE.as_nanos() as u64)?;
            let request = remote::operator::switch_request(Some(scheme), None)?;
            let who = "the active controller";
            let reply = request_switch(&self.bench.node, request, who)?;
            remote::operator::switch_outcome(reply, request, who).map_err(anyhow::Error::msg)?;
        }
        Ok(())
    }

    /// CLOCK_MONOTONIC now, or an error saying that `what` happened after
    /// the run's time 0.
    pub(crate) fn before_time_0(&self, what: &str) -> Result<u64> {
        let now_ns = node::monotonic_ns();
        if now_ns > self.epoch_ns {
            bail!("run {}: {what} after its time 0", self.count + 1);
        }
        Ok(now_ns)
    }

    /// Announces the next run and waits until the reference and the rig
    /// follow it.
    fn announce(&mut self) -> Result<()> {
        let now_ns = node::monotonic_ns();
        self.epoch_ns = now_ns + BETWEEN_RUNS.as_nanos() as u64;
        let start = msgs::RunStart {
            header: msgs::Header {
                seq: self.count + 1,
                sample_time_ns: now_ns,
            },
            epoch_ns: self.epoch_ns,
        };
        self.bench
            .runs
            .send_copy(start)
            .map_err(|e| anyhow::anyhow!("announcing run {}: {e:?}", self.count + 1))?;
        let deadline = Instant::now() + Duration::from_secs(1);
        let (mut reference, mut rig) = (false, false);
        while !(reference && rig) {
            while let Ok(Some(r)) = self.bench.references.receive() {
                reference |= r.run_epoch_ns == self.epoch_ns;
            }
            while let Ok(Some(t)) = self.bench.truth.receive() {
                rig |= t.run_epoch_ns == self.epoch_ns;
            }
            if Instant::now() > deadline {
                let who = if reference { "rig-sim" } else { "reference" };
                bail!("{who} did not take up run {} within 1 s", self.count + 1);
            }
            self.pause()?;
        }
        Ok(())
    }

    /// Waits (watching the services) until CLOCK_MONOTONIC `at_ns`.
    fn wait_until(&mut self, at_ns: u64) -> Result<()> {
        while node::monotonic_ns() < at_ns {
            // Keep the subscriber's buffer fresh for the run.
            while let Ok(Some(_)) = self.bench.truth.receive() {}
            self.pause()?;
        }
        Ok(())
    }

    /// 5 ms of waiting, unless a service exited or we were interrupted.
    pub(crate) fn pause(&mut self) -> Result<()> {
        if let Some(system) = self.system.as_deref_mut() {
            system.ensure_running("during the experiment")?;
        }
        if !node::keep_running(&self.bench.node, Duration::from_millis(5)) {
            bail!("interrupted");
        }
        Ok(())
    }
}

/// How much of `truth/state` the recorder saw: `published` counts the
/// rig's samples in the run (by sequence number), `received` those that
/// reached the trace. A loaded machine lowers `published` (the rig runs
/// late cycles long); a stalled recorder opens a gap between the two.
#[derive(Debug, Default, Clone, Copy, serde::Serialize)]
pub struct TruthTally {
    pub published: u64,
    pub received: u64,
    /// The runs it took to get one in real time (see [`pace`]).
    pub attempts: u32,
    /// Which of them this is (from 1; the least disturbed when none kept
    /// real time).
    pub kept_attempt: u32,
    /// The kept run's samples per sample expected, its longest gap and its
    /// board cycles timed out (`record` counts those).
    pub pace: Pace,
}

impl TruthTally {
    fn count(&mut self, first_seq: &mut Option<u64>, seq: u64) {
        let first = *first_seq.get_or_insert(seq);
        self.published = seq.saturating_sub(first) + 1;
        self.received += 1;
    }
}

/// Collects the run's `truth/state` from its time 0 to `duration_s`.
fn record(
    runs: &mut Runs,
    refs: &[control::reference::RandomSmoothReference; 2],
    duration_s: f64,
) -> Result<(Trace, TruthTally)> {
    let epoch_ns = runs.epoch_ns;
    let mut trace = Trace::default();
    let (mut tally, mut first_seq) = (TruthTally::default(), None);
    let until_start = Duration::from_nanos(epoch_ns.saturating_sub(node::monotonic_ns()));
    let deadline = Instant::now() + until_start + Duration::from_secs_f64(duration_s + 10.0);
    loop {
        while let Some(t) = runs
            .bench
            .truth
            .receive()
            .map_err(|e| anyhow::anyhow!("truth: {e:?}"))?
        {
            if t.run_epoch_ns != epoch_ns {
                continue;
            }
            let time_s = node::scenario_time_s(epoch_ns, t.header.sample_time_ns);
            if time_s >= duration_s {
                return Ok((trace, tally));
            }
            if time_s >= 0.0 {
                tally.count(&mut first_seq, t.header.seq);
                let chi_ref = [0, 1].map(|d| refs[d].at(time_s).0);
                trace.push(time_s, chi_ref, t.chi_out_m, t.chi_in_m, t.phi_l_rad);
            }
        }
        while let Ok(Some(s)) = runs.bench.states.receive() {
            let time_s = node::scenario_time_s(epoch_ns, s.header.sample_time_ns);
            if eval::pace::board_timed_out(s.board_flags, time_s, duration_s) {
                tally.pace.board_timeouts += 1;
            }
        }
        if Instant::now() > deadline {
            bail!("truth/state stopped before the run's end");
        }
        runs.pause()?;
    }
}

/// `capstan switch`: the active controller changes scheme at its next
/// cycle, bumpless; or the named instance takes the lease.
pub fn switch(
    scheme: Option<Scheme>,
    instance: Option<&str>,
    via: crate::remote::Via,
) -> Result<()> {
    let request = remote::operator::switch_request(scheme, instance)?;
    let who = instance.map_or("the active controller".to_string(), |n| {
        format!("instance {n}")
    });
    let reply = match via {
        crate::remote::Via::Local(domain) => {
            let node = observer(domain, "capstan-switch")?;
            request_switch(&node, request, &who).with_context(|| format!("in domain {domain}"))?
        }
        crate::remote::Via::Remote(link) => {
            match link.command(remote::message::Request::Switch(request))? {
                remote::message::Reply::Switch(r) => r,
                remote::message::Reply::Refused(why) => bail!("{who}: {why}"),
                other => bail!("{who}: the gateway answered {other:?}"),
            }
        }
    };
    remote::operator::switch_outcome(reply, request, &who).map_err(anyhow::Error::msg)?;
    let scheme = scheme.map_or(String::new(), |s| format!(" runs {s}"));
    let lease = if instance.is_some() {
        " takes the lease"
    } else {
        ""
    };
    println!("{who}{lease}{scheme} from its next cycle");
    Ok(())
}

/// Sends `request` and waits up to 2 s for the answer.
fn request_switch(
    node: &iceoryx2::node::Node<Ipc>,
    request: msgs::SwitchRequest,
    who: &str,
) -> Result<msgs::SwitchReply> {
    let client = msgs::client::<msgs::SwitchRequest, msgs::SwitchReply>(
        node,
        msgs::service::CONTROLLER_SWITCH,
    )?;
    node::ask(&client, request, Duration::from_secs(2))
        .map_err(|e| anyhow::anyhow!("sending the switch request: {e}"))?
        .ok_or_else(|| anyhow::anyhow!("{who} did not answer within 2 s"))
}
