//! The paper's findings, as the offline experiment and the study reproduce
//! them (issue 2's Done-when), and the README's experiment and study
//! tables, which must be the numbers the code gives: a change that moves
//! them fails here until they are measured again and the README says so.

use control::{Gains, Scheme};
use eval::experiment::{calibration_for, run_experiment, ExperimentReport};
use eval::metrics::Metrics;
use eval::study::{run_study, PeriodSummary, StudyPlan, StudyReport};
use eval::Scenario;
use plant::{EndoscopeKind, Tool};
use std::sync::OnceLock;

const README: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../README.md"));

fn experiment(scenario: &Scenario, gains: &Gains, seed: u64) -> ExperimentReport {
    let cal = calibration_for(scenario).expect("the offline calibration");
    run_experiment(scenario, &cal, gains, seed).0
}

fn of(report: &ExperimentReport, scheme: Scheme) -> &Metrics {
    &report
        .schemes
        .iter()
        .find(|s| s.name == scheme)
        .expect("every scheme runs")
        .metrics
}

#[test]
fn the_experiment_orders_the_schemes_as_the_paper_does_on_every_seed() {
    let gains = eval::tune::shipped_gains().unwrap();
    let scenario = Scenario::paper();
    // One calibration serves every seed: it has a seed of its own.
    let cal = calibration_for(&scenario).expect("the offline calibration");
    for seed in 1..=6 {
        let report = run_experiment(&scenario, &cal, &gains, seed).0;
        let [feedback, feedforward, adaptive, mixed] = Scheme::ALL.map(|s| of(&report, s));
        for (scheme, other) in [
            (Scheme::Feedback, feedback),
            (Scheme::Feedforward, feedforward),
            (Scheme::Adaptive, adaptive),
        ] {
            assert!(
                mixed.mse_mm2 <= 0.5 * other.mse_mm2,
                "seed {seed}: mixed {} mm^2 is not 50 % below {scheme} ({})",
                mixed.mse_mm2,
                other.mse_mm2
            );
        }
        assert!(
            mixed.max_abs_error_mm < 1.0,
            "seed {seed}: mixed max error {} mm",
            mixed.max_abs_error_mm
        );
        let p1 = |m: &Metrics| m.period_mse_mm2[0];
        assert!(
            p1(feedforward) < p1(adaptive) && p1(feedforward) < p1(feedback),
            "seed {seed}: feedforward is not the best baseline before the first change: \
             {} against adaptive {} and feedback {}",
            p1(feedforward),
            p1(adaptive),
            p1(feedback)
        );
        for (k, later) in feedforward.period_mse_mm2.iter().enumerate().skip(1) {
            assert!(
                *later > 2.0 * p1(feedforward),
                "seed {seed}: feedforward does not degrade in P{}: {later} against {} in P1",
                k + 1,
                p1(feedforward)
            );
        }
        // Mixed never leaves the 0.5 mm band long. Adaptive's seconds after
        // a change come only after 45 -> 180 deg, and not on every seed
        // (README, "What does not, and why"): that is not asserted here.
        let longest = |m: &Metrics| m.recovery_s.iter().copied().fold(0.0, f64::max);
        assert!(
            longest(mixed) <= 0.1,
            "seed {seed}: mixed recoveries {:?} s",
            mixed.recovery_s
        );
        assert!(
            longest(mixed) <= longest(adaptive),
            "seed {seed}: mixed {:?} s against adaptive {:?}",
            mixed.recovery_s,
            adaptive.recovery_s
        );
    }
}

/// The full study (the paper's 20 x 3 x 4 x 3), run once for the tests
/// that read it.
fn study() -> &'static StudyReport {
    static STUDY: OnceLock<StudyReport> = OnceLock::new();
    STUDY.get_or_init(|| {
        let gains = eval::tune::shipped_gains().unwrap();
        let plan = StudyPlan {
            subjects: 20,
            trials: 3,
        };
        run_study(plan, &gains, &|| {}).expect("the study runs")
    })
}

#[test]
fn the_study_finds_the_controller_effect_and_mixed_best_in_every_group() {
    let report = study();
    for tool in &report.anova {
        let controller = tool
            .effects
            .iter()
            .find(|e| e.effect == "controller")
            .expect("a controller effect");
        assert!(
            controller.p < 1e-3,
            "{:?}: controller effect p = {}",
            tool.tool,
            controller.p
        );
    }
    for group in report.means.iter().filter(|g| g.scheme == Scheme::Mixed) {
        for other in report.means.iter().filter(|g| {
            (g.tool, g.endoscope) == (group.tool, group.endoscope) && g.scheme != Scheme::Mixed
        }) {
            assert!(
                group.mean_mse_mm2 < other.mean_mse_mm2,
                "{:?} on the {:?}: mixed {} mm^2 against {} {}",
                group.tool,
                group.endoscope,
                group.mean_mse_mm2,
                other.scheme,
                other.mean_mse_mm2
            );
        }
    }
}

/// The rows of the first table after `marker`, cell by cell.
fn readme_rows(marker: &str) -> Vec<Vec<String>> {
    let start = README
        .find(marker)
        .unwrap_or_else(|| panic!("the README has no {marker:?}"));
    README[start..]
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .skip(2)
        .map(|l| {
            l.trim_matches('|')
                .split('|')
                .map(|c| c.trim().to_string())
                .collect()
        })
        .collect()
}

fn assert_readme_table(marker: &str, measured: Vec<Vec<String>>) {
    let readme = readme_rows(marker);
    assert_eq!(
        readme.len(),
        measured.len(),
        "the README's table after {marker:?}: {readme:?}"
    );
    for (readme, measured) in readme.into_iter().zip(measured) {
        assert_eq!(
            readme, measured,
            "the README's table after {marker:?} says {readme:?}, the code gives \
             {measured:?}: measure again and update the README"
        );
    }
}

/// The rows of the table `capstan experiment` prints, cell by cell.
fn experiment_rows(report: &ExperimentReport) -> Vec<Vec<String>> {
    eval::experiment::table(report)
        .lines()
        .skip(1)
        .map(|l| l.split_whitespace().map(str::to_string).collect())
        .collect()
}

#[test]
fn the_readme_s_experiment_tables_are_what_the_experiment_gives() {
    let shipped = eval::tune::shipped_gains().unwrap();
    assert_readme_table(
        "### The paper's experiment",
        experiment_rows(&experiment(&Scenario::paper(), &shipped, 1)),
    );
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../");
    let scenario =
        Scenario::load(Some(format!("{root}scenarios/ads-100hz.toml").as_ref())).unwrap();
    let gains = Gains::from_toml(
        &std::fs::read_to_string(format!("{root}data/gains-ads-100hz.toml")).unwrap(),
    )
    .unwrap();
    assert_readme_table(
        "--scenario scenarios/ads-100hz.toml --gains data/gains-ads-100hz.toml",
        experiment_rows(&experiment(&scenario, &gains, 1)),
    );
}

/// `p` as the README writes it: two digits, a two-digit exponent.
fn p_value(p: f64) -> String {
    let s = format!("{p:.1e}");
    match s.split_once('e') {
        Some((mantissa, exp)) => {
            let (sign, digits) = exp.strip_prefix('-').map_or(("", exp), |d| ("-", d));
            format!("{mantissa}e{sign}{digits:0>2}")
        }
        None => s,
    }
}

#[test]
fn the_readme_s_study_tables_are_what_the_study_gives() {
    let report = study();
    let mean = |tool, kind, scheme| {
        report
            .means
            .iter()
            .find(|m| (m.tool, m.endoscope, m.scheme) == (tool, kind, scheme))
            .expect("every group has a mean")
            .mean_mse_mm2
    };
    let mut means = vec![];
    for tool in Tool::ALL {
        for kind in EndoscopeKind::ALL {
            let mut cells = vec![tool.to_string(), kind.to_string()];
            cells.extend(Scheme::ALL.map(|s| format!("{:.4}", mean(tool, kind, s))));
            let against = mean(tool, kind, Scheme::Mixed) / mean(tool, kind, Scheme::Adaptive);
            cells.push(format!("{:.0} %", 100.0 * (against - 1.0)));
            means.push(cells);
        }
    }
    assert_readme_table("Mean MSE per cell", means);
    let anova = report
        .anova
        .iter()
        .flat_map(|a| {
            a.effects.iter().map(|e| {
                vec![
                    a.tool.to_string(),
                    e.effect.to_string(),
                    format!("F({:.0}, {:.0}) = {:.1}", e.df_effect, e.df_error, e.f),
                    p_value(e.p),
                ]
            })
        })
        .collect();
    assert_readme_table("Two-way mixed ANOVA per tool", anova);
    let per_period = |cell: &dyn Fn(&PeriodSummary) -> Option<String>| {
        Scheme::ALL
            .map(|scheme| {
                let mut cells = vec![scheme.name().to_string()];
                cells.extend(
                    report
                        .periods
                        .iter()
                        .filter(|p| p.scheme == scheme)
                        .filter_map(cell),
                );
                cells
            })
            .to_vec()
    };
    assert_readme_table(
        "MSE per period, mean / median in mm^2",
        per_period(&|p| Some(format!("{:.4} / {:.4}", p.mean_mse_mm2, p.median_mse_mm2))),
    );
    assert_readme_table(
        "and the share of runs that took more than 2 s:",
        per_period(&|p| {
            p.recovery.as_ref().map(|r| {
                format!(
                    "{:.2} / {:.2}, {:.0} %",
                    r.median_s,
                    r.p90_s,
                    100.0 * r.share_multi_second
                )
            })
        }),
    );
}
