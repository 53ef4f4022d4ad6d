//! The paper's findings, as the offline experiment and the study reproduce
//! them (issue 2's Done-when), and the README's experiment tables, which
//! must be the numbers the code gives: a change that moves them fails here
//! until they are measured again and the README says so.

use control::{Gains, Scheme};
use eval::experiment::{calibration_for, run_experiment, ExperimentReport};
use eval::metrics::Metrics;
use eval::study::{run_study, StudyPlan};
use eval::Scenario;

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
    for seed in 1..=6 {
        let report = experiment(&Scenario::paper(), &gains, seed);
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

#[test]
fn a_small_study_finds_the_controller_effect_and_mixed_best_in_every_group() {
    // Three subjects per endoscope type, one trial: 72 runs, the full
    // study's design at a tenth of its cost.
    let gains = eval::tune::shipped_gains().unwrap();
    let plan = StudyPlan {
        subjects: 6,
        trials: 1,
    };
    let report = run_study(plan, &gains, &|| {}).expect("the study runs");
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

/// The four scheme rows of the first table after `marker`, cell by cell.
fn readme_rows(marker: &str) -> Vec<Vec<String>> {
    let start = README
        .find(marker)
        .unwrap_or_else(|| panic!("the README has no {marker:?}"));
    let rows: Vec<Vec<String>> = README[start..]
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
        .collect();
    assert_eq!(rows.len(), 4, "the table after {marker:?}: {rows:?}");
    rows
}

/// A scheme's row as the README's tables and `capstan experiment` print it.
fn row(scheme: Scheme, m: &Metrics) -> Vec<String> {
    let mut cells = vec![
        scheme.name().to_string(),
        format!("{:.4}", m.mse_mm2),
        format!("{:.3}", m.max_abs_error_mm),
    ];
    cells.extend(m.period_mse_mm2.iter().map(|p| format!("{p:.4}")));
    cells.extend(m.recovery_s.iter().map(|r| format!("{r:.2}")));
    cells
}

fn assert_readme_table(marker: &str, report: &ExperimentReport) {
    for (readme, scheme) in readme_rows(marker).into_iter().zip(Scheme::ALL) {
        let measured = row(scheme, of(report, scheme));
        assert_eq!(
            readme, measured,
            "the README's table after {marker:?} says {readme:?} of {scheme}, the \
             experiment gives {measured:?}: measure again and update the README"
        );
    }
}

#[test]
fn the_readme_s_experiment_tables_are_what_the_experiment_gives() {
    let shipped = eval::tune::shipped_gains().unwrap();
    assert_readme_table(
        "### The paper's experiment",
        &experiment(&Scenario::paper(), &shipped, 1),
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
        &experiment(&scenario, &gains, 1),
    );
}
