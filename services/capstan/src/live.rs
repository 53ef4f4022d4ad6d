//! The commands that run or steer the live system: `up`, `experiment
//! --live` and `switch`.

use crate::offline::{load_gains, load_scenario, write_json};
use crate::system::{self, Spec, System};
use anyhow::{bail, Result};
use control::Scheme;
use eval::calibration_file::CalibrationFile;
use eval::experiment::{table, ExperimentReport, SchemeResult};
use eval::metrics::metrics;
use eval::run::Trace;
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
    /// `$XDG_RUNTIME_DIR/capstan/<domain>` or the temporary folder's: a
    /// 40 s run logs about 150 MB).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// The calibration file the controller loads (default: the simulated
    /// rig's, `data/calibration-sim.toml`; `capstan calibrate --live` makes one).
    #[arg(long)]
    pub calibration: Option<PathBuf>,
}

/// Time the services get to come up before scenario time 0.
const START_MARGIN: Duration = Duration::from_secs(3);

fn spec(domain: &str, live: &LiveArgs, service_logs: Option<PathBuf>) -> Spec {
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
    }
}

fn observer(
    domain: &str,
    name: &str,
) -> Result<iceoryx2::node::Node<iceoryx2::service::ipc::Service>> {
    Ok(node::open_node(&node::Domain::new(domain)?, name)?)
}

/// Waits until the controller's first command reaches `motor/command`.
fn wait_until_commanding(
    system: &mut System,
    node: &iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
) -> Result<()> {
    let commands = msgs::subscriber::<msgs::MotorCommand>(node, msgs::service::MOTOR_COMMAND)
        .map_err(anyhow::Error::msg)?;
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if let Ok(Some(_)) = commands.receive() {
            return Ok(());
        }
        if let Some((name, status)) = system.exited() {
            bail!(
                "{name} exited during start-up ({status}){}",
                system.last_words(name)
            );
        }
        if Instant::now() > deadline || node.wait(Duration::from_millis(5)).is_err() {
            bail!("no command on motor/command within 30 s of start-up");
        }
    }
}

/// `capstan up`: starts the system and keeps it up until Ctrl-C.
pub fn up(domain: &str, live: &LiveArgs) -> Result<()> {
    let start = Instant::now();
    let spec = spec(domain, live, None);
    let mut system = System::start(&spec)?;
    let node = observer(domain, "capstan-up")?;
    wait_until_commanding(&mut system, &node)?;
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
    if let Some(log) = &spec.log {
        println!("logging to {}; Ctrl-C stops", log.display());
    }
    let outcome = loop {
        if node.wait(Duration::from_millis(100)).is_err() {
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

/// `capstan experiment --live`: each scheme in turn on a fresh live system
/// in its own domain, on the same scenario and seed, scored on
/// `truth/state` exactly like the offline run, which it also runs for
/// comparison. `duration_s` defaults to the scenario's length.
pub fn experiment(
    live: &LiveArgs,
    schemes: &[Scheme],
    duration_s: Option<f64>,
    outputs: &crate::Outputs,
) -> Result<()> {
    let scenario = load_scenario(live.scenario.as_deref())?;
    let duration_s = duration_s.unwrap_or(scenario.duration_s);
    if !(1.0..=scenario.duration_s).contains(&duration_s) {
        bail!(
            "--duration {duration_s}: expected 1 to {} s (the scenario's length)",
            scenario.duration_s
        );
    }
    let mut traces = vec![];
    let mut tallies = vec![];
    let mut logs = serde_json::Map::new();
    for &scheme in schemes {
        let args = LiveArgs {
            scheme,
            log: live
                .log
                .as_ref()
                .map(|l| per_scheme_log(l, scheme, schemes.len())),
            ..live.clone()
        };
        let (trace, tally, log) = run_in_real_time(&args, &scenario, duration_s)?;
        logs.insert(scheme.name().into(), serde_json::json!(log));
        traces.push(trace);
        tallies.push(tally);
    }
    let onsets: Vec<f64> = scenario
        .change_onsets_s()
        .into_iter()
        .filter(|&t| t < duration_s)
        .collect();
    let report = |traces: &[Trace]| ExperimentReport {
        scenario: scenario.clone(),
        seed: live.seed,
        schemes: schemes
            .iter()
            .zip(traces)
            .map(|(&name, t)| SchemeResult {
                name,
                metrics: metrics(t, &onsets),
            })
            .collect(),
    };
    let live_report = report(&traces);
    let gains = load_gains(outputs.gains.as_deref())?;
    // The calibration the live controller ran on, so the two runs differ
    // only in how they ran.
    let cal = CalibrationFile::load_checked(live.calibration.as_deref(), &scenario)
        .map_err(anyhow::Error::msg)?
        .calibration;
    let endoscope = eval::run::endoscope_of(&scenario);
    let offline: Vec<Trace> = schemes
        .iter()
        .map(|&s| {
            eval::run::run_scheme(&scenario, endoscope, &cal, &gains, s, live.seed)
                .truncated(duration_s)
        })
        .collect();
    let offline_report = report(&offline);
    println!("live, {duration_s} s per scheme:");
    print!("{}", table(&live_report));
    println!("offline, same scenario, seed, calibration and duration:");
    print!("{}", table(&offline_report));
    for (l, o) in live_report.schemes.iter().zip(&offline_report.schemes) {
        let (l, o, name) = (l.metrics.mse_mm2, o.metrics.mse_mm2, l.name);
        println!(
            "{name}: live MSE {:+.0} % against offline",
            100.0 * (l - o) / o
        );
    }
    if let Some(p) = &outputs.json {
        let value = serde_json::json!({
            "mode": "live",
            "duration_s": duration_s,
            "scenario": live_report.scenario,
            "seed": live_report.seed,
            "schemes": live_report.schemes,
            "offline": { "schemes": offline_report.schemes },
            "truth": tallies,
            "logs": logs,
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

/// `--log F` names one file; with several schemes each gets `F-<scheme>`.
fn per_scheme_log(log: &std::path::Path, scheme: Scheme, schemes: usize) -> PathBuf {
    if schemes == 1 {
        return log.to_path_buf();
    }
    let stem = log
        .file_stem()
        .map_or("capstan".into(), |s| s.to_string_lossy());
    log.with_file_name(format!("{stem}-{}.mcap", scheme.name()))
}

/// Attempts at a scheme's run before the experiment keeps one that fell
/// behind real time.
const ATTEMPTS: u32 = 3;
/// A run whose rig published fewer of its 1 kHz truth samples than this
/// share fell behind real time (the machine was busy: on a shared 2-core
/// host the rig has run at 680-930 Hz) and does not show the system.
const REAL_TIME_SHARE: f64 = 0.95;

/// One scheme's run, repeated (up to [`ATTEMPTS`]) while the rig fell
/// behind real time, as a bench operator discards a disturbed run.
fn run_in_real_time(
    live: &LiveArgs,
    scenario: &eval::Scenario,
    duration_s: f64,
) -> Result<(Trace, TruthTally, Option<PathBuf>)> {
    let expected = duration_s * 1e3;
    let mut attempt = 1;
    loop {
        let (trace, mut tally, log) = run_live(live, scenario, duration_s)?;
        tally.attempts = attempt;
        let share = tally.published as f64 / expected;
        if share >= REAL_TIME_SHARE || attempt == ATTEMPTS {
            if share < REAL_TIME_SHARE {
                eprintln!(
                    "warning: {} kept a run whose rig published {:.0} % of its truth samples: the machine did not keep real time",
                    live.scheme,
                    100.0 * share
                );
            }
            return Ok((trace, tally, log));
        }
        eprintln!(
            "{}: the rig published {:.0} % of its truth samples (the machine did not keep real time); running it again",
            live.scheme,
            100.0 * share
        );
        attempt += 1;
    }
}

/// One scheme on a fresh live system: the trace, how much of the truth
/// reached it, and where its log went.
fn run_live(
    live: &LiveArgs,
    scenario: &eval::Scenario,
    duration_s: f64,
) -> Result<(Trace, TruthTally, Option<PathBuf>)> {
    let domain = format!("exp{}{}", std::process::id(), live.scheme.name());
    let run_dir = system::run_dir(&domain);
    let spec = spec(&domain, live, Some(run_dir.join("logs")));
    let node = observer(&domain, "capstan-experiment")?;
    let truth =
        msgs::subscriber::<msgs::Truth>(&node, msgs::service::TRUTH).map_err(anyhow::Error::msg)?;
    let mut system = System::start(&spec)?;
    wait_until_commanding(&mut system, &node)?;
    let now_ns = node::monotonic_ns();
    if now_ns > spec.epoch_ns {
        bail!("the system took longer than {START_MARGIN:?} to start; scenario time 0 has passed");
    }
    eprintln!(
        "live {} run of {duration_s} s in domain {domain}, commanding {:.2} s before time 0 (log {})...",
        live.scheme,
        (spec.epoch_ns - now_ns) as f64 * 1e-9,
        spec.log
            .as_ref()
            .map_or("none".into(), |l| l.display().to_string())
    );
    let (trace, tally) = record(
        &mut system,
        &node,
        &truth,
        scenario,
        live.seed,
        spec.epoch_ns,
        duration_s,
    )?;
    for (name, status) in system.stop() {
        if !status.is_some_and(|s| s.success()) {
            eprintln!("{name} did not stop cleanly: {status:?}");
        }
    }
    Ok((trace, tally, spec.log))
}

/// How much of `truth/state` the recorder saw: `published` counts the
/// rig's samples in the run (by sequence number), `received` those that
/// reached the trace. A loaded machine lowers `published` (the rig runs
/// late cycles long); a stalled recorder opens a gap between the two.
#[derive(Debug, Default, Clone, Copy, serde::Serialize)]
pub struct TruthTally {
    pub published: u64,
    pub received: u64,
    /// The runs it took to get one in real time (see [`ATTEMPTS`]).
    pub attempts: u32,
}

impl TruthTally {
    fn count(&mut self, first_seq: &mut Option<u64>, seq: u64) {
        let first = *first_seq.get_or_insert(seq);
        self.published = seq.saturating_sub(first) + 1;
        self.received += 1;
    }
}

/// Collects `truth/state` from scenario time 0 to `duration_s`.
fn record(
    system: &mut System,
    node: &iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
    truth: &iceoryx2::port::subscriber::Subscriber<
        iceoryx2::service::ipc::Service,
        msgs::Truth,
        (),
    >,
    scenario: &eval::Scenario,
    seed: u64,
    epoch_ns: u64,
    duration_s: f64,
) -> Result<(Trace, TruthTally)> {
    let refs = eval::run::references(scenario, seed);
    let mut trace = Trace::default();
    let (mut tally, mut first_seq) = (TruthTally::default(), None);
    let deadline = Instant::now() + START_MARGIN + Duration::from_secs_f64(duration_s + 10.0);
    loop {
        while let Some(t) = truth
            .receive()
            .map_err(|e| anyhow::anyhow!("truth: {e:?}"))?
        {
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
        if let Some((name, status)) = system.exited() {
            bail!(
                "{name} exited during the run ({status}){}",
                system.last_words(name)
            );
        }
        if Instant::now() > deadline {
            bail!("truth/state stopped before the run's end");
        }
        if node.wait(Duration::from_millis(5)).is_err() {
            bail!("interrupted");
        }
    }
}

/// `capstan switch`: the active controller changes scheme at its next
/// cycle, bumpless; or the named instance takes the lease.
pub fn switch(scheme: Option<Scheme>, instance: Option<&str>, domain: &str) -> Result<()> {
    let target = match instance {
        Some(name) => msgs::InstanceName::parse(name)
            .map_err(anyhow::Error::msg)?
            .id(),
        None if scheme.is_none() => bail!("say what to switch: a SCHEME, or --instance NAME"),
        None => 0,
    };
    let node = observer(domain, "capstan-switch")?;
    let client = msgs::open_request_response::<msgs::SwitchRequest, msgs::SwitchReply>(
        &node,
        msgs::service::CONTROLLER_SWITCH,
    )
    .map_err(anyhow::Error::msg)?
    .client_builder()
    .create()
    .map_err(|e| anyhow::anyhow!("controller/switch client: {e:?}"))?;
    let request = msgs::SwitchRequest {
        instance_id: target,
        scheme: scheme.map_or(msgs::SwitchRequest::KEEP_SCHEME, |s| {
            Scheme::ALL.iter().position(|&x| x == s).unwrap_or(0) as u8
        }),
        take_lease: u8::from(instance.is_some()),
    };
    let pending = client
        .send_copy(request)
        .map_err(|e| anyhow::anyhow!("sending the switch request: {e:?}"))?;
    let who = instance.map_or("the active controller".to_string(), |n| {
        format!("instance {n}")
    });
    let deadline = Instant::now() + Duration::from_secs(2);
    while Instant::now() < deadline {
        if let Ok(Some(reply)) = pending.receive() {
            return match (reply.accepted, reply.reason) {
                (1, _) => {
                    let scheme = scheme.map_or(String::new(), |s| format!(" runs {s}"));
                    let lease = if instance.is_some() {
                        " takes the lease"
                    } else {
                        ""
                    };
                    println!("{who}{lease}{scheme} from its next cycle");
                    Ok(())
                }
                (_, msgs::SwitchReply::NEEDS_SENSING) => bail!(
                    "{} needs ads/shape, which this system does not publish yet",
                    scheme.map_or("the scheme".into(), |s| s.to_string())
                ),
                (_, msgs::SwitchReply::UNSAFE) => bail!(
                    "{who} refused: {} is known to be unsafe on the live system (README, \"The live system\")",
                    scheme.map_or("the scheme".into(), |s| s.to_string())
                ),
                (_, r) => bail!("{who} refused (reason {r})"),
            };
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    bail!("{who} did not answer in domain {domain} within 2 s")
}
