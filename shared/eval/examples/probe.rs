use control::Gains;
use eval::experiment::*;
use eval::Scenario;
fn main() {
    let s = Scenario::paper();
    let t = std::time::Instant::now();
    let cal = calibration_for(&s).unwrap();
    eprintln!("calibration {:?}", t.elapsed());
    for d in &cal.dofs {
        eprintln!(
            "{:?}\n ff {:?} hg {:.3}mm\n ad {:?} hg {:.3}mm",
            d.capstan,
            d.feedforward,
            d.feedforward.half_gap_m() * 1e3,
            d.adaptive_start,
            d.adaptive_start.half_gap_m() * 1e3
        );
    }
    let t = std::time::Instant::now();
    let (r, tr) = run_experiment(&s, &cal, &Gains::untuned(), 1);
    let pairs: Vec<_> = control::Scheme::ALL
        .iter()
        .copied()
        .zip(tr.iter())
        .collect();
    eval::plots::experiment_figures(std::path::Path::new("/tmp/plots"), &pairs).unwrap();
    eprintln!("runs {:?}", t.elapsed());
    println!("{}", table(&r));
}
