//! Exploration: quick tuning of adaptive and mixed under one ADS setting.
use control::{Gains, Scheme};
use eval::experiment::*;
use eval::Scenario;
use rayon::prelude::*;
fn main() {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .map(|x| x.parse().unwrap())
        .collect();
    let (rate, delay, noise) = (a[0], a[1], a[2]);
    let mut s = Scenario::tuning();
    s.ads.rate_hz = rate;
    s.ads.delay_s = delay;
    s.ads.theta_noise_deg = noise;
    let cal = calibration_for(&s).unwrap();
    let tuned: Vec<_> = [Scheme::Feedforward, Scheme::Adaptive, Scheme::Mixed]
        .par_iter()
        .map(|&k| eval::tune::tune_scheme(&s, &cal, k))
        .collect();
    let g = tuned
        .iter()
        .fold(Gains::untuned(), |g, t| g.with_vector(t.scheme, &t.gains));
    for t in &tuned {
        eprintln!(
            "{} tune-mse {:.4} {:?}",
            t.scheme,
            t.cost,
            t.gains
                .iter()
                .map(|v| format!("{v:.4}"))
                .collect::<Vec<_>>()
        );
    }
    let mut p = Scenario::paper();
    p.ads = s.ads;
    let calp = calibration_for(&p).unwrap();
    let (r, tr) = run_experiment(&p, &calp, &g, 1);
    println!("{}", table(&r));
    let pairs: Vec<_> = Scheme::ALL.iter().copied().zip(tr.iter()).collect();
    eval::plots::experiment_figures(std::path::Path::new("/tmp/plots"), &pairs).unwrap();
}
