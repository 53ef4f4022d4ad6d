//! Every cell of the study can be rerun alone: its subject written into a
//! scenario file and its seed given to the experiment reproduce its MSE
//! bit for bit.

use control::Scheme;
use eval::experiment::{calibration_for, run_experiment};
use eval::study::{run_study, StudyPlan};
use eval::Scenario;

#[test]
fn a_study_cell_reruns_as_an_experiment() {
    let gains = eval::tune::shipped_gains().unwrap();
    let plan = StudyPlan {
        subjects: 4,
        trials: 1,
    };
    let report = run_study(plan, &gains, &|| {}).unwrap();
    // The last subject is a colonoscope; take its mixed run with the knife.
    let cell = report
        .cells
        .iter()
        .rev()
        .find(|c| c.scheme == Scheme::Mixed)
        .unwrap();
    let text = Scenario::paper().to_commented_toml();
    let text = text
        .replace(
            "\nendoscope = \"gastroscope\"",
            &format!("\nendoscope = \"{}\"", cell.endoscope),
        )
        .replace(
            "\ntool = \"biopsy_forceps\"",
            &format!("\ntool = \"{}\"", cell.tool),
        )
        .replace(
            "\n# batch_seed = 1",
            &format!("\nbatch_seed = {}", cell.batch_seed),
        );
    let scenario = Scenario::from_toml(&text).unwrap();
    assert_eq!(scenario.batch_seed, Some(cell.batch_seed));
    let cal = calibration_for(&scenario).unwrap();
    let (rerun, _) = run_experiment(&scenario, &cal, &gains, cell.seed);
    let mixed = rerun
        .schemes
        .iter()
        .find(|s| s.name == Scheme::Mixed)
        .unwrap();
    assert_eq!(mixed.metrics.mse_mm2, cell.mse_mm2);
    assert_eq!(mixed.metrics.recovery_s, cell.recovery_s);
}
