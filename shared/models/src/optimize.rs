//! Derivative-free minimisation (Nelder-Mead), used for identification and
//! for the automatic gain tuning of every control scheme alike.

use nalgebra::DVector;

#[derive(Debug, Clone, Copy)]
pub struct NelderMeadOptions {
    pub max_evals: usize,
    /// Stop when the simplex's spread of cost values falls below this.
    pub f_tol: f64,
}

impl Default for NelderMeadOptions {
    fn default() -> Self {
        Self {
            max_evals: 2000,
            f_tol: 1e-12,
        }
    }
}

#[derive(Debug, Clone)]
pub struct Minimum {
    pub x: Vec<f64>,
    pub cost: f64,
    pub evals: usize,
}

/// Minimises `cost` from `x0`, with an initial simplex of `steps` along each
/// axis. A non-finite cost counts as +infinity, so constraints can be
/// expressed by returning `f64::INFINITY`.
pub fn nelder_mead(
    mut cost: impl FnMut(&[f64]) -> f64,
    x0: &[f64],
    steps: &[f64],
    opts: NelderMeadOptions,
) -> Minimum {
    assert_eq!(x0.len(), steps.len(), "one step per parameter");
    let n = x0.len();
    let evals = std::cell::Cell::new(0usize);
    let mut eval = |x: &DVector<f64>| {
        evals.set(evals.get() + 1);
        let c = cost(x.as_slice());
        if c.is_finite() {
            c
        } else {
            f64::INFINITY
        }
    };
    let start = DVector::from_column_slice(x0);
    let mut simplex: Vec<(DVector<f64>, f64)> = Vec::with_capacity(n + 1);
    let f0 = eval(&start);
    simplex.push((start.clone(), f0));
    for i in 0..n {
        let mut x = start.clone();
        x[i] += steps[i];
        let f = eval(&x);
        simplex.push((x, f));
    }
    let (alpha, gamma, rho, sigma) = (1.0, 2.0, 0.5, 0.5);
    loop {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let (best, worst) = (simplex[0].1, simplex[n].1);
        if evals.get() >= opts.max_evals || (worst - best).abs() <= opts.f_tol {
            break;
        }
        let centroid = simplex[..n]
            .iter()
            .fold(DVector::zeros(n), |acc, (x, _)| acc + x)
            / n as f64;
        let worst_x = simplex[n].0.clone();
        let reflected = &centroid + (&centroid - &worst_x) * alpha;
        let f_r = eval(&reflected);
        if f_r < simplex[0].1 {
            let expanded = &centroid + (&reflected - &centroid) * gamma;
            let f_e = eval(&expanded);
            simplex[n] = if f_e < f_r {
                (expanded, f_e)
            } else {
                (reflected, f_r)
            };
        } else if f_r < simplex[n - 1].1 {
            simplex[n] = (reflected, f_r);
        } else {
            let contracted = &centroid + (&worst_x - &centroid) * rho;
            let f_c = eval(&contracted);
            if f_c < simplex[n].1 {
                simplex[n] = (contracted, f_c);
            } else {
                let best_x = simplex[0].0.clone();
                for entry in simplex.iter_mut().skip(1) {
                    let x = &best_x + (&entry.0 - &best_x) * sigma;
                    let f = eval(&x);
                    *entry = (x, f);
                }
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    let (x, cost) = simplex.swap_remove(0);
    Minimum {
        x: x.as_slice().to_vec(),
        cost,
        evals: evals.get(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_rosenbrock_minimum() {
        let rosen = |x: &[f64]| (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2);
        let m = nelder_mead(
            rosen,
            &[-1.2, 1.0],
            &[0.5, 0.5],
            NelderMeadOptions::default(),
        );
        assert!(
            (m.x[0] - 1.0).abs() < 1e-4 && (m.x[1] - 1.0).abs() < 1e-4,
            "{:?}",
            m.x
        );
    }

    #[test]
    fn infinite_cost_acts_as_a_wall() {
        let f = |x: &[f64]| {
            if x[0] < 0.5 {
                f64::NAN
            } else {
                (x[0] - 0.2).powi(2)
            }
        };
        let m = nelder_mead(f, &[2.0], &[0.5], NelderMeadOptions::default());
        assert!(m.x[0] >= 0.5 && m.x[0] < 0.51, "{:?}", m.x);
    }
}
