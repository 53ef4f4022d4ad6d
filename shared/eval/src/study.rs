//! The paper's full evaluation: subjects x tools x schemes x trials, both
//! DOFs at once, with a two-way mixed ANOVA per tool.

use crate::anova::{mixed_anova, AnovaError, Effect};
use crate::calibrate::CalibrationError;
use crate::experiment::calibration_for;
use crate::metrics::metrics;
use crate::run::run_scheme;
use crate::scenario::Scenario;
use control::{Calibration, Gains, Scheme};
use plant::{EndoscopeKind, Subject, Tool};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;

/// Seed of the study's cohort of subjects.
pub const COHORT_SEED: u64 = 2017;

#[derive(Debug, Clone, Copy)]
pub struct StudyPlan {
    pub subjects: u32,
    pub trials: u32,
}

impl Default for StudyPlan {
    /// The paper's design: 20 subjects (10 + 10), 3 trials.
    fn default() -> Self {
        Self {
            subjects: 20,
            trials: 3,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Cell {
    pub subject: u32,
    pub endoscope: EndoscopeKind,
    /// The subject's batch and the run's seed: with the endoscope and the
    /// tool in a scenario (`batch_seed`), `capstan experiment --seed`
    /// reruns this cell alone.
    pub batch_seed: u64,
    pub seed: u64,
    pub tool: Tool,
    pub scheme: Scheme,
    pub trial: u32,
    pub mse_mm2: f64,
    /// One per period between changes, as in the experiment's metrics.
    pub period_mse_mm2: Vec<f64>,
    /// One per configuration change, as in the experiment's metrics.
    pub recovery_s: Vec<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ToolAnova {
    pub tool: Tool,
    pub effects: Vec<Effect>,
}

#[derive(Debug, Clone, Serialize)]
pub struct GroupMean {
    pub tool: Tool,
    pub endoscope: EndoscopeKind,
    pub scheme: Scheme,
    pub mean_mse_mm2: f64,
}

/// One scheme in one period between changes, over every run of the study:
/// the paper's claims on periods (feedforward best before the first change)
/// and recoveries (adaptive needs seconds, mixed much less) judged on the
/// whole cohort rather than one trial.
#[derive(Debug, Clone, Serialize)]
pub struct PeriodSummary {
    pub scheme: Scheme,
    /// Index of the period (0 = before the first change).
    pub period: usize,
    pub mean_mse_mm2: f64,
    /// Less swayed than the mean by the few subjects far from the
    /// calibrated endoscope.
    pub median_mse_mm2: f64,
    /// After the change that opens the period; none for the first.
    pub recovery: Option<RecoverySummary>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RecoverySummary {
    pub median_s: f64,
    /// 90th percentile.
    pub p90_s: f64,
    /// Share of runs that took longer than [`MULTI_SECOND_S`].
    pub share_multi_second: f64,
}

/// What counts as a multi-second recovery.
pub const MULTI_SECOND_S: f64 = 2.0;

#[derive(Debug, Clone, Serialize)]
pub struct StudyReport {
    pub subjects: u32,
    pub trials: u32,
    pub cells: Vec<Cell>,
    pub anova: Vec<ToolAnova>,
    pub means: Vec<GroupMean>,
    pub periods: Vec<PeriodSummary>,
}

#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    #[error("study: {0}")]
    Anova(#[from] AnovaError),
}

/// The study's scenario for one subject, tool and trial: the paper's
/// protocol on that subject's endoscope.
fn scenario_for(subject: &Subject, tool: Tool) -> Scenario {
    let mut s = Scenario::paper();
    s.endoscope = subject.kind;
    s.tool = tool;
    s.batch_seed = Some(subject.batch_seed);
    s
}

fn trial_seed(subject: &Subject, tool: Tool, trial: u32) -> u64 {
    let t = Tool::ALL.iter().position(|&x| x == tool).unwrap_or(0) as u64;
    (u64::from(subject.id) << 32) ^ (t << 16) ^ u64::from(trial) ^ 0x57d1
}

/// One run of the study: a subject with a tool under a scheme, one trial.
#[derive(Debug, Clone, Copy)]
struct Job {
    subject: Subject,
    tool: Tool,
    scheme: Scheme,
    trial: u32,
}

/// Runs the study; `progress` is called once per finished run.
pub fn run_study(
    plan: StudyPlan,
    gains: &Gains,
    progress: &(dyn Fn() + Sync),
) -> Result<StudyReport, StudyError> {
    let cohort = Subject::cohort(plan.subjects, COHORT_SEED);
    let calibrations = calibrations()?;
    let cal_of = |kind, tool| &calibrations[&(kind, tool)];
    let jobs: Vec<Job> = cohort
        .iter()
        .flat_map(|&subject| {
            Tool::ALL.iter().flat_map(move |&tool| {
                Scheme::ALL.iter().flat_map(move |&scheme| {
                    (0..plan.trials).map(move |trial| Job {
                        subject,
                        tool,
                        scheme,
                        trial,
                    })
                })
            })
        })
        .collect();
    let cells: Vec<Cell> = jobs
        .par_iter()
        .map(|job| {
            let cell = run_cell(job, cal_of(job.subject.kind, job.tool), gains);
            progress();
            cell
        })
        .collect();
    let anova = Tool::ALL
        .iter()
        .map(|&tool| {
            let groups = design(&cohort, &cells, tool);
            Ok(ToolAnova {
                tool,
                effects: mixed_anova(&groups)?.to_vec(),
            })
        })
        .collect::<Result<_, AnovaError>>()?;
    let means = group_means(&cells);
    let periods = period_summaries(&cells);
    Ok(StudyReport {
        subjects: plan.subjects,
        trials: plan.trials,
        cells,
        anova,
        means,
        periods,
    })
}

/// The calibration of each endoscope type with each tool, made on the
/// batch-mean endoscope as the experiment's is.
fn calibrations() -> Result<BTreeMap<(EndoscopeKind, Tool), Calibration>, CalibrationError> {
    let combos: Vec<(EndoscopeKind, Tool)> = EndoscopeKind::ALL
        .iter()
        .flat_map(|&k| Tool::ALL.iter().map(move |&t| (k, t)))
        .collect();
    combos
        .par_iter()
        .map(|&(kind, tool)| {
            let mut s = Scenario::paper();
            s.endoscope = kind;
            s.tool = tool;
            Ok(((kind, tool), calibration_for(&s)?))
        })
        .collect()
}

fn run_cell(job: &Job, cal: &Calibration, gains: &Gains) -> Cell {
    let Job {
        subject,
        tool,
        scheme,
        trial,
    } = *job;
    let scenario = scenario_for(&subject, tool);
    let seed = trial_seed(&subject, tool, trial);
    let trace = run_scheme(&scenario, subject.endoscope(tool), cal, gains, scheme, seed);
    let m = metrics(&trace, &scenario.change_onsets_s());
    Cell {
        subject: subject.id,
        endoscope: subject.kind,
        batch_seed: subject.batch_seed,
        seed,
        tool,
        scheme,
        trial,
        mse_mm2: m.mse_mm2,
        period_mse_mm2: m.period_mse_mm2,
        recovery_s: m.recovery_s,
    }
}

/// `groups[kind][subject][scheme]`: MSE averaged over trials.
fn design(cohort: &[Subject], cells: &[Cell], tool: Tool) -> Vec<Vec<Vec<f64>>> {
    EndoscopeKind::ALL
        .iter()
        .map(|&kind| {
            cohort
                .iter()
                .filter(|s| s.kind == kind)
                .map(|s| {
                    Scheme::ALL
                        .iter()
                        .map(|&scheme| {
                            let v: Vec<f64> = cells
                                .iter()
                                .filter(|c| {
                                    c.subject == s.id && c.tool == tool && c.scheme == scheme
                                })
                                .map(|c| c.mse_mm2)
                                .collect();
                            v.iter().sum::<f64>() / v.len().max(1) as f64
                        })
                        .collect()
                })
                .collect()
        })
        .collect()
}

fn group_means(cells: &[Cell]) -> Vec<GroupMean> {
    let mut sums: BTreeMap<(Tool, EndoscopeKind, Scheme), (f64, usize)> = BTreeMap::new();
    for c in cells {
        let e = sums.entry((c.tool, c.endoscope, c.scheme)).or_default();
        e.0 += c.mse_mm2;
        e.1 += 1;
    }
    sums.into_iter()
        .map(|((tool, endoscope, scheme), (s, n))| GroupMean {
            tool,
            endoscope,
            scheme,
            mean_mse_mm2: s / n as f64,
        })
        .collect()
}

/// The value below which a share `q` of the sorted `v` lies (nearest rank).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

fn recovery_summary(mut recovery_s: Vec<f64>) -> RecoverySummary {
    recovery_s.sort_by(f64::total_cmp);
    let long = recovery_s.iter().filter(|&&r| r > MULTI_SECOND_S).count();
    RecoverySummary {
        median_s: quantile(&recovery_s, 0.5),
        p90_s: quantile(&recovery_s, 0.9),
        share_multi_second: long as f64 / recovery_s.len().max(1) as f64,
    }
}

fn period_summaries(cells: &[Cell]) -> Vec<PeriodSummary> {
    let periods = cells
        .iter()
        .map(|c| c.period_mse_mm2.len())
        .max()
        .unwrap_or(0);
    Scheme::ALL
        .iter()
        .flat_map(|&scheme| (0..periods).map(move |period| (scheme, period)))
        .map(|(scheme, period)| {
            let runs: Vec<&Cell> = cells.iter().filter(|c| c.scheme == scheme).collect();
            let mut mse: Vec<f64> = runs
                .iter()
                .filter_map(|c| c.period_mse_mm2.get(period).copied())
                .collect();
            mse.sort_by(f64::total_cmp);
            let recovery = period.checked_sub(1).map(|change| {
                recovery_summary(
                    runs.iter()
                        .filter_map(|c| c.recovery_s.get(change).copied())
                        .collect(),
                )
            });
            PeriodSummary {
                scheme,
                period,
                mean_mse_mm2: mse.iter().sum::<f64>() / mse.len().max(1) as f64,
                median_mse_mm2: quantile(&mse, 0.5),
                recovery,
            }
        })
        .collect()
}

/// The study as text: mean MSE per tool, endoscope and scheme, then ANOVA.
pub fn table(report: &StudyReport) -> String {
    let mut out = format!("{:<16} {:<12}", "tool", "endoscope");
    for s in Scheme::ALL {
        out.push_str(&format!(" {:>12}", s.name()));
    }
    out.push_str("   (mean MSE, mm^2)\n");
    for tool in Tool::ALL {
        for kind in EndoscopeKind::ALL {
            out.push_str(&format!(
                "{:<16} {:<12}",
                tool.to_string(),
                kind.to_string()
            ));
            for scheme in Scheme::ALL {
                let m = report
                    .means
                    .iter()
                    .find(|m| m.tool == tool && m.endoscope == kind && m.scheme == scheme)
                    .map_or(f64::NAN, |m| m.mean_mse_mm2);
                out.push_str(&format!(" {m:>12.4}"));
            }
            out.push('\n');
        }
    }
    out.push_str(&period_tables(report));
    out.push_str("\ntwo-way mixed ANOVA (controller within, endoscope between), per tool\n");
    for a in &report.anova {
        for e in &a.effects {
            out.push_str(&format!(
                "{:<16} {:<12} F({:.0}, {:.0}) = {:>10.2}   p = {:.3e}\n",
                a.tool.to_string(),
                e.effect,
                e.df_effect,
                e.df_error,
                e.f,
                e.p
            ));
        }
    }
    out
}

/// Two tables over every run: MSE per period (mean / median), and the
/// recovery after each change (median / 90th percentile, share over
/// [`MULTI_SECOND_S`]).
fn period_tables(report: &StudyReport) -> String {
    let periods = report
        .periods
        .iter()
        .map(|p| p.period + 1)
        .max()
        .unwrap_or(0);
    let header = |title: &str, from: usize, label: &str| {
        let mut h = format!("\n{title}\n{:<16}", "scheme");
        for k in from..=periods {
            h.push_str(&format!(" {:>20}", format!("{label}{}", k - from + 1)));
        }
        h + "\n"
    };
    let rows = |cell: &dyn Fn(&PeriodSummary) -> Option<String>| {
        let mut out = String::new();
        for scheme in Scheme::ALL {
            out.push_str(&format!("{:<16}", scheme.name()));
            for p in report.periods.iter().filter(|p| p.scheme == scheme) {
                if let Some(c) = cell(p) {
                    out.push_str(&format!(" {c:>20}"));
                }
            }
            out.push('\n');
        }
        out
    };
    let mut out = header(
        "MSE per period over every run: mean / median (mm^2)",
        1,
        "P",
    );
    out += &rows(&|p| Some(format!("{:.4} / {:.4}", p.mean_mse_mm2, p.median_mse_mm2)));
    out += &header(
        &format!(
            "recovery after each change over every run: median / 90th percentile (s), share over {MULTI_SECOND_S} s"
        ),
        2,
        "change ",
    );
    out += &rows(&|p| {
        p.recovery.as_ref().map(|r| {
            format!(
                "{:.2} / {:.2} {:>3.0} %",
                r.median_s,
                r.p90_s,
                100.0 * r.share_multi_second
            )
        })
    });
    out
}

/// Box plots of the study's MSE per tool and endoscope type (figure 16).
pub fn box_plots(
    dir: &std::path::Path,
    report: &StudyReport,
) -> Result<std::path::PathBuf, crate::plots::PlotError> {
    std::fs::create_dir_all(dir).map_err(|e| crate::plots::plot_err(dir, e))?;
    let path = dir.join("fig16_study_boxplots.png");
    let mut groups = vec![];
    for tool in Tool::ALL {
        for kind in EndoscopeKind::ALL {
            groups.push(crate::plots::BoxGroup {
                label: format!("{tool} / {kind}"),
                values: Scheme::ALL
                    .iter()
                    .map(|&s| {
                        let v = report
                            .cells
                            .iter()
                            .filter(|c| c.tool == tool && c.endoscope == kind && c.scheme == s)
                            .map(|c| c.mse_mm2)
                            .collect();
                        (s, v)
                    })
                    .collect(),
            });
        }
    }
    crate::plots::boxes(
        &path,
        "Tracking MSE of the study, per tool and endoscope type",
        &groups,
    )?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell(scheme: Scheme, period_mse_mm2: Vec<f64>, recovery_s: Vec<f64>) -> Cell {
        Cell {
            subject: 0,
            endoscope: EndoscopeKind::Gastroscope,
            batch_seed: 0,
            seed: 0,
            tool: Tool::BiopsyForceps,
            scheme,
            trial: 0,
            mse_mm2: 0.0,
            period_mse_mm2,
            recovery_s,
        }
    }

    #[test]
    fn quantile_is_the_nearest_rank() {
        let v: Vec<f64> = (1..=10).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.5), 5.0);
        assert_eq!(quantile(&v, 0.9), 9.0);
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 10.0);
        assert!(quantile(&[], 0.5).is_nan());
    }

    #[test]
    fn periods_are_summarised_per_scheme() {
        let cells: Vec<Cell> = (0..10)
            .map(|k| {
                let k = f64::from(k);
                cell(Scheme::Adaptive, vec![k, 1.0, 2.0], vec![k, 0.5])
            })
            .chain((0..10).map(|_| cell(Scheme::Mixed, vec![0.0; 3], vec![0.0; 2])))
            .collect();
        let p = period_summaries(&cells);
        assert_eq!(p.len(), Scheme::ALL.len() * 3);
        let of = |scheme, period| {
            p.iter()
                .find(|x| x.scheme == scheme && x.period == period)
                .unwrap()
        };
        let first = of(Scheme::Adaptive, 0);
        assert_eq!(first.mean_mse_mm2, 4.5);
        assert_eq!(first.median_mse_mm2, 4.0);
        assert!(first.recovery.is_none(), "no change opens the first period");
        let after_first = of(Scheme::Adaptive, 1);
        assert_eq!(after_first.mean_mse_mm2, 1.0);
        let r = after_first.recovery.as_ref().unwrap();
        assert_eq!((r.median_s, r.p90_s), (4.0, 8.0));
        // 3, 4, ..., 9 s are over MULTI_SECOND_S = 2 s.
        assert!((r.share_multi_second - 0.7).abs() < 1e-12);
        let after_second = of(Scheme::Adaptive, 2).recovery.as_ref().unwrap();
        assert_eq!(after_second.share_multi_second, 0.0);
        assert_eq!(
            of(Scheme::Mixed, 1).recovery.as_ref().unwrap().median_s,
            0.0
        );
        // A scheme without runs has no numbers rather than zeros.
        let none = of(Scheme::Feedback, 1).recovery.as_ref().unwrap();
        assert!(none.median_s.is_nan());
    }
}
