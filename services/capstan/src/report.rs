//! `capstan report`: scores the runs an MCAP log holds as the live
//! experiment scores them, from the logged `truth/state` and `reference`,
//! so a session recorded on the deployed system (or a live experiment's
//! log) can be scored and plotted afterwards. The scheme of each run is the
//! one the active controller reported on `controller/status`.

use crate::live::MAX_RUN_GAP_S;
use crate::offline::load_scenario;
use crate::output::write_json;
use anyhow::{Context, Result};
use control::Scheme;
use eval::metrics::{metrics, Metrics};
use eval::pace::{self, Pace};
use eval::run::Trace;
use eval::session::SessionLog;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A run counts as whole if its samples reach this close to its length.
const END_SLACK_S: f64 = 0.1;
/// The rate `truth/state` is published at, for the share of samples logged.
const TRUTH_RATE_HZ: f64 = 1000.0;

/// One run's samples, in scenario time.
#[derive(Default)]
struct RunSamples {
    truth: Vec<(f64, msgs::Truth)>,
    reference: Vec<(f64, [f64; 2])>,
}

/// What the log holds, gathered message by message.
#[derive(Default)]
struct Gathered {
    runs: BTreeMap<u64, RunSamples>,
    /// Active controllers' reports: monotonic time, scheme code.
    active: Vec<(u64, u8)>,
    /// `motor/state`: monotonic time and the board's flags.
    states: Vec<(u64, u8)>,
    /// Messages of the read topics whose JSON did not parse, per topic.
    unreadable: BTreeMap<String, u64>,
    /// What teleoperated sessions are scored from.
    session: SessionLog,
}

impl Gathered {
    fn add(&mut self, topic: &str, json: &[u8]) {
        use msgs::service::{CONTROLLER_STATUS, MOTOR_STATE, REFERENCE, TELEOP_STATE, TRUTH};
        let ok = if topic == TRUTH.name {
            serde_json::from_slice::<msgs::Truth>(json)
                .map(|t| self.truth(t))
                .is_ok()
        } else if topic == REFERENCE.name {
            serde_json::from_slice::<msgs::Reference>(json)
                .map(|r| self.reference(r))
                .is_ok()
        } else if topic == CONTROLLER_STATUS.name {
            serde_json::from_slice::<msgs::ControllerStatus>(json)
                .map(|s| self.status(s))
                .is_ok()
        } else if topic == MOTOR_STATE.name {
            serde_json::from_slice::<msgs::MotorState>(json)
                .map(|s| {
                    self.states.push((s.header.sample_time_ns, s.board_flags));
                    self.session.motor(&s);
                })
                .is_ok()
        } else if topic == TELEOP_STATE.name {
            serde_json::from_slice::<msgs::TeleopState>(json)
                .map(|s| self.session.teleop(&s))
                .is_ok()
        } else {
            true
        };
        if !ok {
            *self.unreadable.entry(topic.to_owned()).or_default() += 1;
        }
    }

    fn truth(&mut self, t: msgs::Truth) {
        self.session.truth(&t);
        if t.run_epoch_ns == 0 {
            return;
        }
        let time_s = node::scenario_time_s(t.run_epoch_ns, t.header.sample_time_ns);
        if time_s >= 0.0 {
            let run = self.runs.entry(t.run_epoch_ns).or_default();
            run.truth.push((time_s, t));
        }
    }

    fn reference(&mut self, r: msgs::Reference) {
        self.session.reference(&r);
        if r.run_epoch_ns == 0 {
            return;
        }
        let time_s = node::scenario_time_s(r.run_epoch_ns, r.header.sample_time_ns);
        let run = self.runs.entry(r.run_epoch_ns).or_default();
        run.reference.push((time_s, r.chi_ref_m));
    }

    fn status(&mut self, s: msgs::ControllerStatus) {
        if s.active == 1 {
            self.active.push((s.header.sample_time_ns, s.scheme));
        }
    }

    /// The board cycles of the run at `epoch_ns` that timed out, by the
    /// live experiment's rule.
    fn board_timeouts(&self, epoch_ns: u64, duration_s: f64) -> u64 {
        let timed_out = |&&(t_ns, flags): &&(u64, u8)| {
            pace::board_timed_out(flags, node::scenario_time_s(epoch_ns, t_ns), duration_s)
        };
        self.states.iter().filter(timed_out).count() as u64
    }

    /// The scheme the active controller reported most often within
    /// `[from_ns, to_ns)`, and whether another one was reported too.
    fn scheme_between(&self, from_ns: u64, to_ns: u64) -> (Option<Scheme>, bool) {
        let mut counts = [0u64; 4];
        for &(t, code) in &self.active {
            if (from_ns..to_ns).contains(&t) {
                if let Some(c) = counts.get_mut(usize::from(code)) {
                    *c += 1;
                }
            }
        }
        let reported = counts.iter().filter(|&&c| c > 0).count();
        let most = (0..4).filter(|&k| counts[k] > 0).max_by_key(|&k| counts[k]);
        (most.map(|k| Scheme::ALL[k]), reported > 1)
    }
}

/// One run of the log and its score.
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    /// 1 for the log's first run.
    pub run: usize,
    pub epoch_ns: u64,
    /// `None` if no active controller reported during the run.
    pub scheme: Option<Scheme>,
    /// Another scheme was active for part of the run too.
    pub switched: bool,
    pub truth_samples: usize,
    /// Share of `truth/state`'s 1 kHz the log holds over the scored span.
    pub truth_share: f64,
    /// Scenario time of the last logged sample, s.
    pub logged_to_s: f64,
    /// Board cycles that timed out during the run (the controller fell
    /// silent): such a run is disturbed, as the live experiment counts it.
    pub board_timeouts: u64,
    /// `None` if the run was cut short or had no reference logged.
    pub metrics: Option<Metrics>,
    #[serde(skip)]
    trace: Trace,
}

/// Scores every run of `g` over `duration_s`, changes at `onsets_s`.
fn score(g: &Gathered, duration_s: f64, onsets_s: &[f64]) -> Vec<RunReport> {
    let to_ns = |epoch: u64, t_s: f64| epoch.saturating_add((t_s * 1e9) as u64);
    g.runs
        .iter()
        .enumerate()
        .map(|(k, (&epoch_ns, samples))| {
            let trace = trace_of(samples, duration_s);
            let logged_to_s = samples.truth.iter().map(|t| t.0).fold(0.0, f64::max);
            let whole = logged_to_s >= duration_s - END_SLACK_S && !trace.time_s.is_empty();
            let (scheme, switched) = g.scheme_between(epoch_ns, to_ns(epoch_ns, duration_s));
            let span_s = logged_to_s.min(duration_s).max(1e-3);
            RunReport {
                run: k + 1,
                epoch_ns,
                scheme,
                switched,
                truth_samples: trace.time_s.len(),
                truth_share: trace.time_s.len() as f64 / (span_s * TRUTH_RATE_HZ),
                logged_to_s,
                board_timeouts: g.board_timeouts(epoch_ns, duration_s),
                metrics: whole.then(|| metrics(&trace, onsets_s)),
                trace,
            }
        })
        .collect()
}

/// The run's truth before `duration_s` in time order (several logs may
/// hold it), each sample with the logged reference interpolated to its
/// time (none where no reference brackets it).
fn trace_of(samples: &RunSamples, duration_s: f64) -> Trace {
    let mut reference = samples.reference.clone();
    reference.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut truth: Vec<_> = samples.truth.iter().filter(|t| t.0 < duration_s).collect();
    truth.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut trace = Trace::default();
    for (time_s, t) in truth {
        if let Some(chi_ref) = interpolate(&reference, *time_s) {
            trace.push(*time_s, chi_ref, t.chi_out_m, t.chi_in_m, t.phi_l_rad);
        }
    }
    trace
}

/// Linear interpolation in time-sorted samples; `None` outside them.
fn interpolate(rows: &[(f64, [f64; 2])], time_s: f64) -> Option<[f64; 2]> {
    let i = rows.partition_point(|r| r.0 <= time_s);
    let (a, b) = (rows.get(i.checked_sub(1)?)?, rows.get(i));
    match b {
        None if a.0 == time_s => Some(a.1),
        None => None,
        Some(b) => {
            let w = (time_s - a.0) / (b.0 - a.0);
            Some([0, 1].map(|d| a.1[d] + w * (b.1[d] - a.1[d])))
        }
    }
}

/// `capstan report LOG..`: prints a table of every run, writes JSON and
/// the figures of each scheme's kept run. Several logs are read as
/// one (a logger restarted mid-session opens a new file).
pub fn report(
    logs: &[PathBuf],
    scenario: Option<&Path>,
    duration_s: Option<f64>,
    json: Option<&Path>,
    plots: Option<&Path>,
) -> Result<()> {
    let scenario = load_scenario(scenario)?;
    let duration_s = duration_s.unwrap_or(scenario.duration_s);
    if !(duration_s > 0.0 && duration_s <= scenario.duration_s) {
        anyhow::bail!(
            "--duration {duration_s}: expected above 0 and at most {} s (the scenario's length)",
            scenario.duration_s
        );
    }
    let mut gathered = Gathered::default();
    let mut files = vec![];
    for log in logs {
        let complete = gather(log, &mut gathered)?;
        files.push(serde_json::json!({ "path": log, "complete": complete }));
    }
    let onsets: Vec<f64> = scenario
        .change_onsets_s()
        .into_iter()
        .filter(|&t| t < duration_s)
        .collect();
    let runs = score(&gathered, duration_s, &onsets);
    if runs.is_empty() {
        anyhow::bail!("{}: no run's truth/state in the log", names(logs));
    }
    print!("{}", runs_text(&runs, duration_s));
    let sessions = teleop_sessions(&mut gathered.session);
    print!("{}", sessions_text(&sessions));
    if let Some(p) = json {
        let value = serde_json::json!({
            "logs": files,
            "duration_s": duration_s,
            "scenario": scenario,
            "runs": runs,
            "teleop_sessions": sessions,
        });
        write_json(p, &value)?;
    }
    if let Some(dir) = plots {
        for p in eval::plots::experiment_figures(dir, &kept_per_scheme(&runs, duration_s))? {
            eprintln!("wrote {}", p.display());
        }
    }
    Ok(())
}

/// A stretch the operator led the reference, scored.
#[derive(Debug, Clone, Serialize)]
pub struct TeleopSession {
    pub session: usize,
    pub from_ns: u64,
    pub duration_s: f64,
    pub truth_samples: usize,
    /// Against the reference the system published; `None` without truth.
    pub rms_mm: Option<f64>,
    pub holds: Vec<eval::session::HoldScore>,
    pub states: Vec<eval::session::StateChange>,
    /// Input event to command frame written, ns.
    pub input_to_wire: Option<crate::bench::summary::Summary>,
}

/// Each stretch `teleop/state` says teleop led the system's reference.
fn teleop_sessions(log: &mut SessionLog) -> Vec<TeleopSession> {
    log.leading_spans()
        .into_iter()
        .enumerate()
        .map(|(k, (from_ns, to_ns))| {
            let duration_s = (to_ns - from_ns) as f64 * 1e-9;
            let s = log.score(from_ns, duration_s);
            TeleopSession {
                session: k + 1,
                from_ns,
                duration_s,
                truth_samples: s.trace.time_s.len(),
                rms_mm: (!s.trace.time_s.is_empty()).then(|| metrics(&s.trace, &[]).mse_mm2.sqrt()),
                holds: s.holds,
                states: s.states,
                input_to_wire: crate::bench::summary::Summary::of(s.input_to_wire_ns),
            }
        })
        .collect()
}

fn sessions_text(sessions: &[TeleopSession]) -> String {
    let mut out = String::new();
    for s in sessions {
        let rms = s
            .rms_mm
            .map_or("no truth logged".into(), |r| format!("RMS {r:.3} mm"));
        let drift = s.holds.iter().map(|h| h.drift_mm).fold(0.0, f64::max);
        let wire = s.input_to_wire.map_or(String::new(), |w| {
            format!(
                "; input to wire p50 {:.2} ms, p99 {:.2} ms",
                w.p50_ns as f64 * 1e-6,
                w.p99_ns as f64 * 1e-6
            )
        });
        out.push_str(&format!(
            "teleop session {} ({:.1} s): {rms}; {} holds, the largest drift {drift:.3} mm{wire}\n",
            s.session,
            s.duration_s,
            s.holds.len()
        ));
    }
    out
}

/// Reads `log` into `g`; returns whether it ended cleanly. Says what it
/// could not read.
fn gather(log: &Path, g: &mut Gathered) -> Result<bool> {
    let bytes = std::fs::read(log).with_context(|| format!("reading {}", log.display()))?;
    let complete = mcap_log::visit(&bytes, |m| g.add(m.topic, m.json))
        .map_err(|e| anyhow::anyhow!("{}: not a readable MCAP log: {e}", log.display()))?;
    if !complete {
        eprintln!(
            "{}: cut short (no footer); reading what it holds",
            log.display()
        );
    }
    for (topic, n) in std::mem::take(&mut g.unreadable) {
        eprintln!(
            "{}: {n} {topic} messages did not parse; skipped",
            log.display()
        );
    }
    Ok(complete)
}

fn names(logs: &[PathBuf]) -> String {
    let names: Vec<_> = logs.iter().map(|l| l.display().to_string()).collect();
    names.join(", ")
}

/// A line per run, then the table of the whole ones.
fn runs_text(runs: &[RunReport], duration_s: f64) -> String {
    let mut out = String::new();
    for r in runs {
        let scheme = r.scheme.map_or("no active controller", Scheme::name);
        let switched = if r.switched {
            ", switched during it"
        } else {
            ""
        };
        let state = if r.metrics.is_some() {
            "scored".to_owned()
        } else if r.truth_samples == 0 {
            "not scored: no reference logged with it".to_owned()
        } else {
            format!(
                "not scored: logged to {:.1} s of {duration_s} s",
                r.logged_to_s
            )
        };
        out.push_str(&format!(
            "run {} ({scheme}{switched}): {} truth samples, {:.0} % of 1 kHz, {state}\n",
            r.run,
            r.truth_samples,
            100.0 * r.truth_share
        ));
    }
    let labels: Vec<String> = runs
        .iter()
        .map(|r| format!("{} {}", r.run, r.scheme.map_or("?", Scheme::name)))
        .collect();
    let rows: Vec<(&str, &Metrics)> = runs
        .iter()
        .zip(&labels)
        .filter_map(|(r, l)| Some((l.as_str(), r.metrics.as_ref()?)))
        .collect();
    if !rows.is_empty() {
        out.push_str(&eval::experiment::metrics_table(&rows));
    }
    out
}

/// Each scheme's whole run the live experiment kept, in the schemes' order
/// (it repeats a run that fell behind; [`pace::kept_index`] picks).
fn kept_per_scheme(runs: &[RunReport], duration_s: f64) -> Vec<(Scheme, &Trace)> {
    Scheme::ALL
        .iter()
        .filter_map(|&s| {
            let whole: Vec<_> = runs
                .iter()
                .filter(|r| r.scheme == Some(s) && r.metrics.is_some())
                .collect();
            let paces = whole.iter().map(|r| {
                Pace::of(r.trace.time_s.iter().copied(), duration_s)
                    .with_board_timeouts(r.board_timeouts)
            });
            let kept = pace::kept_index(paces, MAX_RUN_GAP_S)?;
            Some((s, &whole[kept].trace))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const EPOCH_NS: u64 = 5_000_000_000;

    fn at_ns(t_s: f64) -> u64 {
        (EPOCH_NS as f64 + t_s * 1e9) as u64
    }

    fn header(t_s: f64) -> msgs::Header {
        msgs::Header {
            seq: 1,
            sample_time_ns: at_ns(t_s),
        }
    }

    fn truth(t_s: f64, out_m: f64) -> String {
        let t = msgs::Truth {
            header: header(t_s),
            run_epoch_ns: EPOCH_NS,
            phi_l_rad: 1.0,
            chi_out_m: [out_m; 2],
            ..Default::default()
        };
        serde_json::to_string(&t).unwrap()
    }

    fn reference(t_s: f64, m: f64) -> String {
        let r = msgs::Reference {
            header: header(t_s),
            chi_ref_m: [m; 2],
            run_epoch_ns: EPOCH_NS,
            ..Default::default()
        };
        serde_json::to_string(&r).unwrap()
    }

    fn status(t_s: f64, scheme: u8) -> String {
        let s = msgs::ControllerStatus {
            header: header(t_s),
            scheme,
            active: 1,
            ..Default::default()
        };
        serde_json::to_string(&s).unwrap()
    }

    /// A run of `len_s` at 1 kHz: reference a ramp of 1 mm/s, sampled at
    /// 10 Hz; output 0.1 mm below it; the mixed scheme active.
    fn run(len_s: f64) -> Gathered {
        let mut g = Gathered::default();
        for k in 0..=(len_s * 10.0) as usize + 1 {
            let t = k as f64 * 0.1;
            g.add(
                msgs::service::REFERENCE.name,
                reference(t, t * 1e-3).as_bytes(),
            );
            g.add(
                msgs::service::CONTROLLER_STATUS.name,
                status(t, 3).as_bytes(),
            );
        }
        for k in 0..(len_s * 1000.0) as usize {
            let t = k as f64 * 1e-3;
            g.add(
                msgs::service::TRUTH.name,
                truth(t, t * 1e-3 - 1e-4).as_bytes(),
            );
        }
        g
    }

    #[test]
    fn a_whole_run_is_scored_against_the_interpolated_reference() {
        let runs = score(&run(2.0), 2.0, &[1.0]);
        assert_eq!(runs.len(), 1);
        let r = &runs[0];
        assert_eq!((r.scheme, r.switched), (Some(Scheme::Mixed), false));
        let m = r.metrics.as_ref().expect("scored");
        // 0.1 mm off everywhere: the reference between its 10 Hz samples
        // is interpolated, not held.
        assert!((m.mse_mm2 - 0.01).abs() < 1e-9, "{m:?}");
        assert!((m.max_abs_error_mm - 0.1).abs() < 1e-9);
        assert_eq!(m.period_mse_mm2.len(), 2);
        assert!((r.truth_share - 1.0).abs() < 0.01, "{}", r.truth_share);
    }

    /// A whole mixed run whose trace holds `times_s`.
    fn whole_run(number: usize, times_s: Vec<f64>) -> RunReport {
        let mut r = score(&run(2.0), 2.0, &[]).remove(0);
        r.run = number;
        r.trace.time_s = times_s;
        r
    }

    #[test]
    fn the_kept_run_is_the_last_in_real_time_else_the_least_disturbed() {
        // Every `every`-th of 2 s of 1 kHz samples lost (`usize::MAX`: none).
        let thinned = |every: usize| {
            (1..=2000)
                .filter(|k| k % every != 0)
                .map(|k| k as f64 * 1e-3)
                .collect::<Vec<_>>()
        };
        let steady = || thinned(usize::MAX);
        let kept_run = |runs: &[RunReport]| {
            let kept = kept_per_scheme(runs, 2.0);
            assert_eq!(kept.len(), 1);
            let trace = kept[0].1 as *const Trace;
            runs.iter()
                .find(|r| std::ptr::eq(&r.trace, trace))
                .unwrap()
                .run
        };
        // Two in real time: the later (a repeat that kept it).
        let runs = [whole_run(1, steady()), whole_run(2, steady())];
        assert_eq!(kept_run(&runs), 2);
        // None in real time (every 5th, every 10th, every 4th sample
        // lost): the most samples.
        let runs = [
            whole_run(1, thinned(5)),
            whole_run(2, thinned(10)),
            whole_run(3, thinned(4)),
        ];
        assert_eq!(kept_run(&runs), 2);
    }

    #[test]
    fn a_run_with_board_timeouts_is_not_kept_as_the_live_experiment_would_not() {
        let state = |t_s: f64, flags: u8| {
            let s = msgs::MotorState {
                header: header(t_s),
                board_flags: flags,
                ..Default::default()
            };
            serde_json::to_string(&s).unwrap()
        };
        // Board cycles timed out in the run (a commander silent), and one
        // before its time 0, which is no part of it.
        let mut g = run(2.0);
        for k in 0..40 {
            let flags = board::BoardFlags::HEARTBEAT_TIMEOUT;
            g.add(
                msgs::service::MOTOR_STATE.name,
                state(0.5 + k as f64 * 1e-3, flags).as_bytes(),
            );
        }
        g.add(
            msgs::service::MOTOR_STATE.name,
            state(-0.5, board::BoardFlags::HEARTBEAT_TIMEOUT).as_bytes(),
        );
        let disturbed = score(&g, 2.0, &[]).remove(0);
        assert_eq!(disturbed.board_timeouts, 40);
        // Both in real time by their samples; the later one timed out, so
        // the earlier is the last undisturbed run, the one kept.
        let calm = whole_run(1, disturbed.trace.time_s.clone());
        let runs = [
            calm,
            RunReport {
                run: 2,
                ..disturbed
            },
        ];
        let kept = kept_per_scheme(&runs, 2.0);
        let trace = kept[0].1 as *const Trace;
        let run = runs.iter().find(|r| std::ptr::eq(&r.trace, trace)).unwrap();
        assert_eq!(run.run, 1, "kept the run whose board timed out");
    }

    #[test]
    fn a_run_cut_short_is_listed_not_scored() {
        let runs = score(&run(1.5), 2.0, &[]);
        assert!(runs[0].metrics.is_none());
        let text = runs_text(&runs, 2.0);
        assert!(
            text.contains("not scored: logged to 1.5 s of 2 s"),
            "{text}"
        );
    }

    #[test]
    fn a_switch_during_the_run_is_reported() {
        let mut g = run(2.0);
        g.add(
            msgs::service::CONTROLLER_STATUS.name,
            status(0.55, 0).as_bytes(),
        );
        let r = &score(&g, 2.0, &[])[0];
        assert_eq!((r.scheme, r.switched), (Some(Scheme::Mixed), true));
    }

    #[test]
    fn unparsable_messages_are_counted_per_topic_and_skipped() {
        let mut g = run(2.0);
        g.add(msgs::service::TRUTH.name, b"{\"header\":");
        g.add(
            msgs::service::TRUTH.name,
            truth(0.5, f64::NAN).replace("NaN", "x").as_bytes(),
        );
        g.add(msgs::service::ADS_IMU.name, b"not json, not read");
        assert_eq!(g.unreadable.get(msgs::service::TRUTH.name), Some(&2));
        assert_eq!(g.unreadable.len(), 1);
        assert!(score(&g, 2.0, &[])[0].metrics.is_some());
    }

    #[test]
    fn interpolation_is_none_outside_the_samples() {
        let rows = [(0.0, [0.0, 0.0]), (1.0, [2.0, 4.0])];
        assert_eq!(interpolate(&rows, 0.5), Some([1.0, 2.0]));
        assert_eq!(interpolate(&rows, 1.0), Some([2.0, 4.0]));
        assert_eq!(interpolate(&rows, -0.1), None);
        assert_eq!(interpolate(&rows, 1.1), None);
    }
}
