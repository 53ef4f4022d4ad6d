//! The paper's findings, as the offline experiment and the study reproduce
//! them (issue 2's Done-when), and `docs/results.md`, which must be what
//! `capstan results` prints: a change that moves a number fails here until
//! the file is written again (`capstan results > docs/results.md`) and the
//! README's tables, copied from it, agree.

use control::Scheme;
use eval::experiment::ExperimentReport;
use eval::metrics::Metrics;
use eval::results::Results;
use eval::study::StudyReport;
use std::sync::OnceLock;

const RESULTS: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../docs/results.md"
));
const README: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../README.md"));

/// The experiments on seeds 1-6 and the full study (the paper's 20 x 3 x 4
/// x 3), run once for the tests that read them.
fn results() -> &'static Results {
    static RESULTS: OnceLock<Results> = OnceLock::new();
    RESULTS.get_or_init(|| eval::results::gather(&|| {}).expect("the runs run"))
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
    assert_eq!(eval::results::SEEDS, 1..=6);
    for report in &results().paper {
        let seed = report.seed;
        let [feedback, feedforward, adaptive, mixed] = Scheme::ALL.map(|s| of(report, s));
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
        // (docs/paper.md, "What does not, and why"): that is not asserted here.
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

fn study() -> &'static StudyReport {
    &results().study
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

/// The rows of the first table after `marker` in `doc`, cell by cell.
fn table_rows(doc: &str, marker: &str) -> Vec<Vec<String>> {
    let start = doc
        .find(marker)
        .unwrap_or_else(|| panic!("docs/results.md has no {marker:?}"));
    doc[start..]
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

fn assert_results_table(marker: &str, measured: Vec<Vec<String>>) {
    let written = table_rows(RESULTS, marker);
    assert_eq!(
        written.len(),
        measured.len(),
        "docs/results.md's table after {marker:?}: {written:?}"
    );
    for (written, measured) in written.into_iter().zip(measured) {
        assert_eq!(
            written, measured,
            "docs/results.md's table after {marker:?} says {written:?}, the code gives \
             {measured:?}: run `capstan results > docs/results.md`"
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
fn the_results_experiment_tables_are_what_the_experiment_gives() {
    let seed_1 = results().paper.iter().find(|r| r.seed == 1).unwrap();
    // What `capstan experiment` prints is what the file says.
    assert_eq!(
        experiment_rows(seed_1),
        eval::results::experiment_rows(seed_1)
    );
    assert_results_table("## The paper's experiment", experiment_rows(seed_1));
    assert_results_table(
        "## A faster angle-detecting system",
        experiment_rows(&results().ads_100hz),
    );
}

#[test]
fn the_results_study_tables_are_what_the_study_gives() {
    let report = study();
    assert_results_table("Mean MSE per cell", eval::results::study_means_rows(report));
    assert_results_table(
        "## Two-way mixed ANOVA per tool",
        eval::results::anova_rows(report),
    );
    assert_results_table("## MSE per period", eval::results::periods_rows(report));
    assert_results_table(
        "## Recovery after each change",
        eval::results::recovery_rows(report),
    );
}

#[test]
fn docs_results_md_is_what_capstan_results_prints() {
    let printed = eval::results::markdown(results());
    if printed != RESULTS {
        let first = printed
            .lines()
            .zip(RESULTS.lines())
            .position(|(a, b)| a != b)
            .unwrap_or(printed.lines().count().min(RESULTS.lines().count()));
        panic!(
            "docs/results.md differs from what `capstan results` prints from line {}: \
             {:?} against {:?}; run `capstan results > docs/results.md`",
            first + 1,
            RESULTS.lines().nth(first),
            printed.lines().nth(first)
        );
    }
}

/// The table after `marker` in `doc`, as written.
fn table_text<'a>(doc: &'a str, marker: &str) -> Vec<&'a str> {
    let start = doc
        .find(marker)
        .unwrap_or_else(|| panic!("no {marker:?} in {}", &doc[..doc.len().min(40)]));
    doc[start..]
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .collect()
}

#[test]
fn the_readme_s_result_tables_are_those_of_docs_results_md() {
    for (readme, results) in [
        ("### The paper's experiment", "## The paper's experiment"),
        ("### The full study", "Mean MSE per cell"),
        ("### Teleoperation", "| scheme | RMS (mm) | holds"),
    ] {
        assert_eq!(
            table_text(README, readme),
            table_text(RESULTS, results),
            "the README's table after {readme:?} is not docs/results.md's"
        );
    }
}
