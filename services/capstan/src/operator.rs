//! `capstan experiment --live --operator TRACE`: the live system driven by
//! the simulated master device replaying an operator's trace, for each
//! scheme in turn. Each run is scored against the reference the system
//! published while teleop led it, with its holds, its operating states and
//! each input's way to the wire.

use crate::bench::summary::Summary;
use crate::live::{self, Bench, LiveArgs, Runs};
use crate::master::{Play, SimulatedMaster, Unplug};
use crate::offline::load_scenario;
use crate::output::write_json;
use crate::system::{self, System};
use anyhow::{bail, Context, Result};
use control::Scheme;
use eval::experiment::{table, ExperimentReport};
use eval::pace::{self, Pace};
use eval::session::{Session, SessionLog};
use iceoryx2::service::ipc::Service as Ipc;
use std::path::Path;
use std::time::{Duration, Instant};
use teleop::replay::Replay;
use teleop::OperatingState;

/// What the operator experiment is asked to do besides the schemes.
pub struct OperatorPlan<'a> {
    /// The operator trace (`None`: the shipped one).
    pub trace: Option<&'a Path>,
    /// Seconds of the trace to run (default: all of it).
    pub duration_s: Option<f64>,
    pub unplug: Option<Unplug>,
}

impl OperatorPlan<'_> {
    /// The trace, as messages name it.
    pub fn label(&self) -> String {
        self.trace.map_or("the shipped operator trace".into(), |p| {
            p.display().to_string()
        })
    }
}

/// One scheme's kept run.
pub struct OperatorRun {
    pub scheme: Scheme,
    pub session: Session,
    pub attempts: u32,
    pub pace: Pace,
}

pub fn experiment(
    live: &LiveArgs,
    schemes: &[Scheme],
    plan: &OperatorPlan,
    outputs: &crate::Outputs,
) -> Result<()> {
    outputs.check_writable()?;
    let scenario = load_scenario(live.scenario.as_deref())?;
    let (replay, duration_s) = load_replay(plan)?;
    let runs = sessions(live, schemes, replay, duration_s, plan.unplug)?;
    let onsets: Vec<f64> = scenario
        .change_onsets_s()
        .into_iter()
        .filter(|&t| t < duration_s)
        .collect();
    let scored = runs.iter().map(|r| (r.scheme, &r.session.trace));
    let report = ExperimentReport::scored(scenario.clone(), live.seed, scored, &onsets);
    println!(
        "live, driven by {} for {duration_s} s per scheme:",
        plan.label()
    );
    print!("{}", table(&report));
    for (run, result) in runs.iter().zip(&report.schemes) {
        print_run(run, result.metrics.mse_mm2);
    }
    if let Some(p) = &outputs.json {
        write_json(p, &json(plan, duration_s, &report, &runs))?;
    }
    Ok(())
}

/// The trace as the simulated master plays it, and how much of it runs.
pub fn load_replay(plan: &OperatorPlan) -> Result<(Replay, f64)> {
    let text = match plan.trace {
        Some(path) => std::fs::read_to_string(path)
            .with_context(|| format!("reading the operator trace {}", path.display()))?,
        None => teleop::trace::SHIPPED_CSV.to_string(),
    };
    let trace = teleop::OperatorTrace::parse(&text).with_context(|| plan.label())?;
    // The teleop process reads the gamepad mapping by default.
    let replay = Replay::new(&trace, &teleop::Mapping::generic_gamepad());
    let length_s = replay.duration_s();
    let duration_s = plan.duration_s.unwrap_or(length_s);
    if !(1.0..=length_s).contains(&duration_s) {
        bail!("--duration {duration_s}: expected 1 to {length_s} s (the trace's length)");
    }
    if let Some(u) = plan.unplug {
        let latest_s = duration_s - u.for_s - 1.0;
        if !(0.0..=latest_s).contains(&u.at_s) {
            bail!(
                "--unplug-at {}: expected 0 to {latest_s:.1} s, so the device is back {} s later and 1 s before the run's end",
                u.at_s,
                u.for_s
            );
        }
    }
    Ok((replay, duration_s))
}

/// Each scheme's session on a live system of our own.
pub fn sessions(
    live: &LiveArgs,
    schemes: &[Scheme],
    replay: Replay,
    duration_s: f64,
    unplug: Option<Unplug>,
) -> Result<Vec<OperatorRun>> {
    let first = *schemes.first().context("no scheme to run")?;
    let name = format!("op{}", std::process::id());
    let args = LiveArgs {
        scheme: first,
        ..live.clone()
    };
    let spec = live::spec(&name, &args, Some(system::run_dir(&name).join("logs")));
    let domain = live::own_domain(&name)?;
    let mut bench = Bench::open(&domain)?;
    let mut teleop = Teleop::open(&bench.node)?;
    let mut system = System::start(&spec)?;
    let master = SimulatedMaster::spawn(spec.master_device(), replay)?;
    live::wait_until_commanding(Some(&mut system), &bench.node)?;
    let mut runs = Runs {
        system: Some(&mut system),
        bench: &mut bench,
        epoch_ns: spec.epoch_ns,
        count: 0,
    };
    teleop.until(&mut runs, "the master device opened", |s| {
        s.state == OperatingState::Disabled.code()
    })?;
    let kept = schemes
        .iter()
        .map(|&scheme| {
            let what = format!("the {scheme} run");
            let kept = pace::repeat_until_kept(&what, live::MAX_RUN_GAP_S, |_| {
                let s = one_run(&mut runs, &mut teleop, &master, scheme, duration_s, unplug)?;
                let pace =
                    Pace::of(s.0.trace.time_s.iter().copied(), duration_s).with_board_timeouts(s.1);
                Ok::<_, anyhow::Error>((s.0, pace))
            })?;
            Ok(OperatorRun {
                scheme,
                session: kept.recording,
                attempts: kept.attempts,
                pace: kept.pace,
            })
        })
        .collect::<Result<Vec<_>>>();
    drop(master);
    for (name, status) in system.stop() {
        if !status.is_some_and(|s| s.success()) {
            eprintln!("{name} did not stop cleanly: {status:?}");
        }
    }
    kept
}

/// One run: `scheme` commanding and teleop leading before time 0, the
/// trace played from it, recorded to `duration_s`, teleop disabled after.
/// Also the board cycles that timed out in it.
fn one_run(
    runs: &mut Runs,
    teleop: &mut Teleop,
    master: &SimulatedMaster,
    scheme: Scheme,
    duration_s: f64,
    unplug: Option<Unplug>,
) -> Result<(Session, u64)> {
    runs.begin(scheme)?;
    teleop.command(runs, msgs::TeleopCommand::ENABLE)?;
    teleop.until(runs, "teleop leading the reference", |s| s.leading == 1)?;
    let now_ns = runs.before_time_0(&format!("teleop led with {scheme}"))?;
    eprintln!(
        "live {scheme} run {} driven by the operator's trace for {duration_s} s, leading {:.2} s before time 0...",
        runs.count + 1,
        (runs.epoch_ns - now_ns) as f64 * 1e-9
    );
    let start = Instant::now() + Duration::from_nanos(runs.epoch_ns - now_ns);
    master.play(Play {
        start,
        until_s: duration_s,
        unplug,
    })?;
    let (mut log, timeouts) = record(runs, teleop, duration_s)?;
    let played = Instant::now() + Duration::from_secs(2);
    let outcome = loop {
        match master.finished() {
            Some(outcome) => break outcome,
            None if Instant::now() > played => bail!("the simulated master did not finish"),
            None => runs.pause()?,
        }
    };
    outcome?;
    teleop.command(runs, msgs::TeleopCommand::DISABLE)?;
    let epoch_ns = runs.epoch_ns;
    runs.count += 1;
    Ok((log.score(epoch_ns, duration_s), timeouts))
}

/// The run's topics from its time 0 to `duration_s`, enabling teleop
/// again when the device came back after a FAULT (a replug needs an
/// explicit enable, as an operator gives it).
fn record(runs: &mut Runs, teleop: &mut Teleop, duration_s: f64) -> Result<(SessionLog, u64)> {
    let epoch_ns = runs.epoch_ns;
    let mut log = SessionLog::default();
    let (mut timeouts, mut faulted) = (0, false);
    let mut enabling = None;
    let until_start = Duration::from_nanos(epoch_ns.saturating_sub(node::monotonic_ns()));
    let deadline = Instant::now() + until_start + Duration::from_secs_f64(duration_s + 10.0);
    let time_s = |ns| node::scenario_time_s(epoch_ns, ns);
    loop {
        let bench = &mut runs.bench;
        let mut ended = false;
        while let Some(t) = bench
            .truth
            .receive()
            .map_err(|e| anyhow::anyhow!("truth: {e:?}"))?
        {
            ended |= t.run_epoch_ns == epoch_ns && time_s(t.header.sample_time_ns) >= duration_s;
            log.truth(&t);
        }
        while let Ok(Some(r)) = bench.references.receive() {
            log.reference(&r);
        }
        while let Ok(Some(s)) = bench.states.receive() {
            timeouts += u64::from(pace::board_timed_out(
                s.board_flags,
                time_s(s.header.sample_time_ns),
                duration_s,
            ));
            log.motor(&s);
        }
        while let Ok(Some(s)) = teleop.states.receive() {
            log.teleop(&s);
            faulted |= s.state == OperatingState::Fault.code();
            if faulted && s.state == OperatingState::Disabled.code() && enabling.is_none() {
                faulted = false;
                enabling = Some(teleop.send(msgs::TeleopCommand::ENABLE)?);
            }
        }
        if let Some(Ok(Some(reply))) = enabling.as_ref().map(|p| p.receive()) {
            if reply.accepted == 0 {
                bail!("teleop refused to be enabled again after the replug");
            }
            enabling = None;
        }
        if ended {
            return Ok((log, timeouts));
        }
        if Instant::now() > deadline {
            bail!("truth/state stopped before the run's end");
        }
        runs.pause()?;
    }
}

type Pending = iceoryx2::pending_response::PendingResponse<
    Ipc,
    msgs::TeleopCommand,
    (),
    msgs::TeleopReply,
    (),
>;

/// The teleop process as the experiment sees and commands it.
struct Teleop {
    states: iceoryx2::port::subscriber::Subscriber<Ipc, msgs::TeleopState, ()>,
    commands: iceoryx2::port::client::Client<Ipc, msgs::TeleopCommand, (), msgs::TeleopReply, ()>,
}

impl Teleop {
    fn open(node: &iceoryx2::node::Node<Ipc>) -> Result<Self> {
        Ok(Self {
            states: msgs::subscriber(node, msgs::service::TELEOP_STATE)?,
            commands: msgs::client(node, msgs::service::TELEOP_COMMAND)?,
        })
    }

    fn send(&self, command: u8) -> Result<Pending> {
        self.commands
            .send_copy(msgs::TeleopCommand { command })
            .map_err(|e| anyhow::anyhow!("sending teleop command {command}: {e:?}"))
    }

    /// Sends `command` and waits up to 2 s for it to be accepted.
    fn command(&mut self, runs: &mut Runs, command: u8) -> Result<()> {
        let pending = self.send(command)?;
        let deadline = Instant::now() + Duration::from_secs(2);
        loop {
            if let Ok(Some(reply)) = pending.receive() {
                if reply.accepted == 0 {
                    let state = OperatingState::from_code(reply.state).map_or("?", |s| s.crtk());
                    bail!("teleop refused command {command} in {state}");
                }
                return Ok(());
            }
            if Instant::now() > deadline {
                bail!("teleop did not answer command {command} within 2 s");
            }
            runs.pause()?;
        }
    }

    /// Waits up to 10 s until a `teleop/state` sample is `done`.
    fn until(
        &mut self,
        runs: &mut Runs,
        what: &str,
        done: impl Fn(&msgs::TeleopState) -> bool,
    ) -> Result<()> {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            while let Ok(Some(s)) = self.states.receive() {
                if done(&s) {
                    return Ok(());
                }
            }
            if Instant::now() > deadline {
                bail!("{what}: not within 10 s");
            }
            runs.pause()?;
        }
    }
}

fn print_run(run: &OperatorRun, mse_mm2: f64) {
    let s = &run.session;
    let worst = s
        .holds
        .iter()
        .max_by(|a, b| a.drift_mm.total_cmp(&b.drift_mm));
    let drift = worst.map_or("no holds".into(), |h| {
        format!(
            "{} holds, the largest drift {:.3} mm ({} at {:.2} s)",
            s.holds.len(),
            h.drift_mm,
            h.kind,
            h.at_s
        )
    });
    let wire = Summary::of(s.input_to_wire_ns.clone()).map_or("no inputs timed".into(), |w| {
        format!(
            "input to wire p50 {:.2} ms, p99 {:.2} ms",
            w.p50_ns as f64 * 1e-6,
            w.p99_ns as f64 * 1e-6
        )
    });
    println!(
        "{}: RMS {:.3} mm; {drift}; {wire}",
        run.scheme,
        mse_mm2.sqrt()
    );
}

fn json(
    plan: &OperatorPlan,
    duration_s: f64,
    report: &ExperimentReport,
    runs: &[OperatorRun],
) -> serde_json::Value {
    let wire = |ns: Vec<u64>| {
        Summary::of(ns).map(|w| {
            serde_json::json!({
                "samples": w.samples,
                "p50_us": w.p50_ns as f64 * 1e-3,
                "p99_us": w.p99_ns as f64 * 1e-3,
                "max_us": w.max_ns as f64 * 1e-3,
            })
        })
    };
    let tagged = |scheme: Scheme, v: serde_json::Value| {
        let mut v = v;
        v["scheme"] = serde_json::json!(scheme);
        v
    };
    let mut holds = vec![];
    let mut states = vec![];
    let mut by_scheme = serde_json::Map::new();
    for r in runs {
        let s = &r.session;
        holds.extend(
            s.holds
                .iter()
                .map(|h| tagged(r.scheme, serde_json::json!(h))),
        );
        states.extend(
            s.states
                .iter()
                .map(|c| tagged(r.scheme, serde_json::json!(c))),
        );
        by_scheme.insert(
            r.scheme.to_string(),
            serde_json::json!({
                "rms_mm": report.schemes.iter().find(|x| x.name == r.scheme).map(|x| x.metrics.mse_mm2.sqrt()),
                "holds": s.holds,
                "states": s.states,
                "input_to_wire": wire(s.input_to_wire_ns.clone()),
                "unknown_state_codes": s.unknown_codes,
                "attempts": r.attempts,
                "pace": r.pace,
            }),
        );
    }
    let all: Vec<u64> = runs
        .iter()
        .flat_map(|r| r.session.input_to_wire_ns.iter().copied())
        .collect();
    serde_json::json!({
        "mode": "live-operator",
        "trace": plan.label(),
        "duration_s": duration_s,
        "unplug": plan.unplug.map(|u| serde_json::json!({"at_s": u.at_s, "for_s": u.for_s})),
        "scenario": report.scenario,
        "seed": report.seed,
        "schemes": report.schemes,
        "teleop": {
            "holds": holds,
            "states": states,
            "input_to_wire": wire(all),
            "by_scheme": by_scheme,
        },
    })
}
