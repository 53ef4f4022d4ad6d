use eval::experiment::*;
use eval::Scenario;
fn main() {
    let s = Scenario::tuning();
    let cal = calibration_for(&s).unwrap();
    let t = std::time::Instant::now();
    let (g, tuned) = eval::tune::tune_all(&s, &cal);
    for x in &tuned {
        eprintln!(
            "{} mse {:.4} evals {} {:?}",
            x.scheme, x.cost, x.evals, x.gains
        );
    }
    eprintln!("tune {:?}", t.elapsed());
    std::fs::write("data/gains.toml", g.to_toml()).unwrap();
}
