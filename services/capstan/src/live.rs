//! The commands that run or steer the live system: `up`, `experiment
//! --live` and `switch`.

use crate::offline::{load_gains, load_scenario, write_json};
use crate::system::{self, Spec, System};
use anyhow::{bail, Result};
use control::Scheme;
use eval::experiment::{calibration_for, table, ExperimentReport, SchemeResult};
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
    /// The MCAP log (default: `logs/<domain>.mcap`).
    #[arg(long)]
    pub log: Option<PathBuf>,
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
                .unwrap_or_else(|| PathBuf::from(format!("logs/{domain}.mcap"))),
        ),
        service_logs,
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

/// `capstan experiment --live`: the scenario on a fresh live system in its
/// own domain, scored on `truth/state` exactly like the offline run, which
/// it also runs for comparison.
pub fn experiment(live: &LiveArgs, duration_s: f64, json: Option<&std::path::Path>) -> Result<()> {
    let scenario = load_scenario(live.scenario.as_deref())?;
    if !(1.0..=scenario.duration_s).contains(&duration_s) {
        bail!(
            "--duration {duration_s}: expected 1 to {} s (the scenario's length)",
            scenario.duration_s
        );
    }
    let domain = format!("exp{}", std::process::id());
    let run_dir = system::run_dir(&domain);
    let spec = spec(&domain, live, Some(run_dir.join("logs")));
    let node = observer(&domain, "capstan-experiment")?;
    let truth =
        msgs::subscriber::<msgs::Truth>(&node, msgs::service::TRUTH).map_err(anyhow::Error::msg)?;
    let mut system = System::start(&spec)?;
    wait_until_commanding(&mut system, &node)?;
    if node::monotonic_ns() > spec.epoch_ns {
        bail!("the system took longer than {START_MARGIN:?} to start; scenario time 0 has passed");
    }
    eprintln!(
        "live {} run of {duration_s} s in domain {domain}...",
        live.scheme
    );
    let trace = record(
        &mut system,
        &node,
        &truth,
        &scenario,
        live.seed,
        spec.epoch_ns,
        duration_s,
    )?;
    for (name, status) in system.stop() {
        if !status.is_some_and(|s| s.success()) {
            eprintln!("{name} did not stop cleanly: {status:?}");
        }
    }
    let onsets: Vec<f64> = scenario
        .change_onsets_s()
        .into_iter()
        .filter(|&t| t < duration_s)
        .collect();
    let report = |trace: &Trace| ExperimentReport {
        scenario: scenario.clone(),
        seed: live.seed,
        schemes: vec![SchemeResult {
            name: live.scheme,
            metrics: metrics(trace, &onsets),
        }],
    };
    let live_report = report(&trace);
    let gains = load_gains(None)?;
    let cal = calibration_for(&scenario)?;
    let endoscope = eval::run::endoscope_of(&scenario);
    let offline = eval::run::run_scheme(&scenario, endoscope, &cal, &gains, live.scheme, live.seed);
    let offline_report = report(&offline.truncated(duration_s));
    println!("live ({} samples of truth/state):", trace.time_s.len());
    print!("{}", table(&live_report));
    println!("offline, same scenario, seed and duration:");
    print!("{}", table(&offline_report));
    if let Some(p) = json {
        let value = serde_json::json!({
            "mode": "live",
            "duration_s": duration_s,
            "scenario": live_report.scenario,
            "seed": live_report.seed,
            "schemes": live_report.schemes,
            "offline": { "schemes": offline_report.schemes },
            "truth_samples": trace.time_s.len(),
            "log": spec.log,
        });
        write_json(p, &value)?;
    }
    Ok(())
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
) -> Result<Trace> {
    let refs = eval::run::references(scenario, seed);
    let mut trace = Trace::default();
    let deadline = Instant::now() + START_MARGIN + Duration::from_secs_f64(duration_s + 10.0);
    loop {
        while let Some(t) = truth
            .receive()
            .map_err(|e| anyhow::anyhow!("truth: {e:?}"))?
        {
            let time_s = node::scenario_time_s(epoch_ns, t.header.sample_time_ns);
            if time_s >= duration_s {
                return Ok(trace);
            }
            if time_s >= 0.0 {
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
