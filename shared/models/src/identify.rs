//! Identification of the models from calibration sweeps.
//!
//! - [`fit_capstan`]: `mu` and the length penalty `P(L)` from pull-phase
//!   tension pairs over several sheath lengths and angles (linear least
//!   squares on `ln(T_in/T_out) = mu*Phi_L + mu*p1*ln(L) + mu*p0`).
//! - [`fit_compliance`]: the axial stiffness `EA` and pre-tension from
//!   elongation in full sliding (linear least squares).
//! - [`fit_hysteresis`]: the parameters of (2)-(3) from one input/output sweep
//!   at a fixed configuration (separable least squares on the output error).

use crate::capstan::{mean_tension_factor, Direction, LengthPenalty};
use crate::hysteresis::{Hysteresis, HysteresisParams};
use nalgebra::{DMatrix, DVector};
use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub enum IdentifyError {
    /// Fewer samples than unknowns, or samples that do not excite them.
    NotEnoughData {
        what: &'static str,
        needed: usize,
        got: usize,
    },
    /// A sample holds a value outside its physical range.
    BadSample {
        what: &'static str,
        index: usize,
        why: &'static str,
    },
    /// The fit produced parameters outside the physical set.
    Unphysical { what: &'static str },
}

impl fmt::Display for IdentifyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NotEnoughData { what, needed, got } => {
                write!(
                    f,
                    "{what}: need at least {needed} informative samples, got {got}"
                )
            }
            Self::BadSample { what, index, why } => write!(f, "{what}: sample {index}: {why}"),
            Self::Unphysical { what } => write!(f, "{what}: fit gave unphysical parameters"),
        }
    }
}

impl std::error::Error for IdentifyError {}

/// One pull-phase measurement in full sliding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TensionSample {
    pub length_m: f64,
    pub phi_l_rad: f64,
    pub t_in_n: f64,
    pub t_out_n: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CapstanFit {
    pub mu: f64,
    pub penalty: LengthPenalty,
    pub rms_log_ratio: f64,
}

fn least_squares(a: DMatrix<f64>, b: DVector<f64>) -> Option<DVector<f64>> {
    a.svd(true, true).solve(&b, 1e-12).ok()
}

/// Fits `mu` and `P(L) = p1*ln(L) + p0`.
pub fn fit_capstan(samples: &[TensionSample]) -> Result<CapstanFit, IdentifyError> {
    const WHAT: &str = "capstan fit";
    for (index, s) in samples.iter().enumerate() {
        if !(s.t_in_n > 0.0 && s.t_out_n > 0.0 && s.length_m > 0.0 && s.phi_l_rad.is_finite()) {
            return Err(IdentifyError::BadSample {
                what: WHAT,
                index,
                why: "tensions and length must be positive and finite",
            });
        }
    }
    if samples.len() < 3 {
        return Err(IdentifyError::NotEnoughData {
            what: WHAT,
            needed: 3,
            got: samples.len(),
        });
    }
    let a = DMatrix::from_fn(samples.len(), 3, |r, c| match c {
        0 => samples[r].phi_l_rad,
        1 => samples[r].length_m.ln(),
        _ => 1.0,
    });
    let b = DVector::from_iterator(
        samples.len(),
        samples.iter().map(|s| (s.t_in_n / s.t_out_n).ln()),
    );
    let x = least_squares(a.clone(), b.clone()).ok_or(IdentifyError::Unphysical { what: WHAT })?;
    let mu = x[0];
    if !(mu > 0.0 && mu.is_finite()) {
        return Err(IdentifyError::Unphysical { what: WHAT });
    }
    let residual = &a * &x - b;
    Ok(CapstanFit {
        mu,
        penalty: LengthPenalty {
            p1_rad: x[1] / mu,
            p0_rad: x[2] / mu,
        },
        rms_log_ratio: (residual.norm_squared() / samples.len() as f64).sqrt(),
    })
}

/// Least-squares line `y = a + b*x`; returns `(a, b)`.
pub fn fit_line(xs: &[f64], ys: &[f64]) -> Result<(f64, f64), IdentifyError> {
    const WHAT: &str = "line fit";
    if xs.len() != ys.len() || xs.len() < 2 {
        return Err(IdentifyError::NotEnoughData {
            what: WHAT,
            needed: 2,
            got: xs.len().min(ys.len()),
        });
    }
    let n = xs.len() as f64;
    let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
    let sxy: f64 = xs.iter().zip(ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
    if sxx.is_nan() || sxx <= 0.0 || !sxy.is_finite() {
        return Err(IdentifyError::NotEnoughData {
            what: WHAT,
            needed: 2,
            got: 1,
        });
    }
    let b = sxy / sxx;
    Ok((my - b * mx, b))
}

/// One full-sliding elongation measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElongationSample {
    pub direction: Direction,
    /// `mu * Phi_eff` at the sample.
    pub friction_exponent: f64,
    pub t_out_n: f64,
    /// `chi_in - chi_out`.
    pub elongation_m: f64,
}

/// Fits `EA` and `T0` from `chi_in - chi_out = (L/EA)*(T_out*g - T0)`, where
/// `g` is the branch's mean tension factor.
pub fn fit_compliance(
    length_m: f64,
    samples: &[ElongationSample],
) -> Result<(f64, f64), IdentifyError> {
    const WHAT: &str = "compliance fit";
    if samples.len() < 2 {
        return Err(IdentifyError::NotEnoughData {
            what: WHAT,
            needed: 2,
            got: samples.len(),
        });
    }
    let g = |s: &ElongationSample| mean_tension_factor(s.friction_exponent, s.direction);
    let a = DMatrix::from_fn(samples.len(), 2, |r, c| {
        if c == 0 {
            samples[r].t_out_n * g(&samples[r])
        } else {
            -1.0
        }
    });
    let b = DVector::from_iterator(samples.len(), samples.iter().map(|s| s.elongation_m));
    let x = least_squares(a, b).ok_or(IdentifyError::Unphysical { what: WHAT })?;
    let (compliance, c_t0) = (x[0], x[1]);
    if !(compliance > 0.0 && compliance.is_finite()) {
        return Err(IdentifyError::Unphysical { what: WHAT });
    }
    Ok((length_m / compliance, c_t0 / compliance))
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HysteresisFit {
    pub params: HysteresisParams,
    pub rms_error_m: f64,
}

/// Fits (2)-(3) to a sweep. The first `warmup` samples drive the model but
/// are not scored, so the unknown initial `z` does not bias the fit.
///
/// Separable least squares: with `z = h*zn`, the normalised loop state `zn`
/// depends on `alpha` and the transition exponent alone, and the output
/// `c*chi_in + h*zn + offset` is linear in `(c, h, offset)`. So for each
/// exponent on a grid, `alpha` is searched on a log grid refined by golden
/// section, each candidate solved exactly by linear least squares.
pub fn fit_hysteresis(
    chi_in_m: &[f64],
    chi_out_m: &[f64],
    warmup: usize,
) -> Result<HysteresisFit, IdentifyError> {
    fit_hysteresis_among(chi_in_m, chi_out_m, warmup, &TRANSITION_EXPONENTS)
}

/// [`fit_hysteresis`] with the transition exponent chosen among
/// `exponents` (`&[1.0]` fits (2) itself).
pub fn fit_hysteresis_among(
    chi_in_m: &[f64],
    chi_out_m: &[f64],
    warmup: usize,
    exponents: &[f64],
) -> Result<HysteresisFit, IdentifyError> {
    const WHAT: &str = "hysteresis fit";
    if chi_in_m.len() != chi_out_m.len() || chi_in_m.len() < warmup + 10 {
        return Err(IdentifyError::NotEnoughData {
            what: WHAT,
            needed: warmup + 10,
            got: chi_in_m.len().min(chi_out_m.len()),
        });
    }
    if let Some(index) = chi_in_m
        .iter()
        .chain(chi_out_m)
        .position(|v| !v.is_finite())
    {
        return Err(IdentifyError::BadSample {
            what: WHAT,
            index: index % chi_in_m.len(),
            why: "non-finite displacement",
        });
    }
    let (params, mse) = exponents
        .iter()
        .filter_map(|&p| best_alpha(chi_in_m, chi_out_m, warmup, p))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or(IdentifyError::NotEnoughData {
            what: WHAT,
            needed: 3,
            got: 0,
        })?;
    if !params.is_valid() {
        return Err(IdentifyError::Unphysical { what: WHAT });
    }
    Ok(HysteresisFit {
        params,
        rms_error_m: mse.sqrt(),
    })
}

/// Transition exponents tried, from the sharp backlash corner (0) to the
/// exponential of (2) (1).
const TRANSITION_EXPONENTS: [f64; 6] = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0];

/// For one transition exponent, `alpha` on a log grid refined by golden
/// section, each candidate solved by [`linear_part`].
fn best_alpha(
    chi_in_m: &[f64],
    chi_out_m: &[f64],
    warmup: usize,
    transition_exponent: f64,
) -> Option<(HysteresisParams, f64)> {
    let solve = |ln_alpha: f64| {
        let shape = HysteresisParams {
            c: 1.0,
            alpha_per_m: ln_alpha.exp(),
            beta: -ln_alpha.exp(),
            offset_m: 0.0,
            transition_exponent,
        };
        linear_part(chi_in_m, chi_out_m, warmup, shape)
    };
    let cost = |ln_alpha: f64| solve(ln_alpha).map_or(f64::INFINITY, |(_, mse)| mse);
    let (lo, hi) = (10.0_f64.ln(), 1e5_f64.ln());
    let grid = 40;
    let at = |i: usize| lo + (hi - lo) * i as f64 / grid as f64;
    let best_i = (0..=grid)
        .min_by(|&a, &b| cost(at(a)).total_cmp(&cost(at(b))))
        .unwrap_or(0);
    let ln_alpha = golden_section(
        cost,
        at(best_i.saturating_sub(1)),
        at((best_i + 1).min(grid)),
    );
    solve(ln_alpha)
}

/// For the transition of `shape` (its `alpha` and exponent), the
/// least-squares `(c, h, offset)` and its mean squared error; `h` is
/// clamped to the physical set.
fn linear_part(
    chi_in_m: &[f64],
    chi_out_m: &[f64],
    warmup: usize,
    shape: HysteresisParams,
) -> Option<(HysteresisParams, f64)> {
    let unit_loop = shape.unit_loop();
    let mut zn = 0.0;
    let mut rows = Vec::with_capacity(chi_in_m.len());
    for (k, &u) in chi_in_m.iter().enumerate() {
        if k > 0 {
            zn = unit_loop.advance_z(zn, u - chi_in_m[k - 1]);
        }
        if k >= warmup {
            rows.push((u, zn));
        }
    }
    let n = rows.len();
    let a = DMatrix::from_fn(n, 3, |r, c| match c {
        0 => rows[r].0,
        1 => rows[r].1,
        _ => 1.0,
    });
    let b = DVector::from_column_slice(&chi_out_m[warmup..]);
    let x = least_squares(a, b.clone())?;
    let (mut c, mut h, mut offset_m) = (x[0], x[1].max(0.0), x[2]);
    // The widest gap per unit slope: a full dead zone.
    let full_dead_zone = unit_loop.max_half_gap_m(1.0);
    if h > c * full_dead_zone {
        // The gap would make the tendon move backwards after a reversal:
        // solve on the boundary h = c*full_dead_zone, linear in (c, offset).
        let a = DMatrix::from_fn(n, 2, |r, col| {
            if col == 0 {
                rows[r].0 + rows[r].1 * full_dead_zone
            } else {
                1.0
            }
        });
        let x = least_squares(a, b)?;
        (c, offset_m) = (x[0], x[1]);
        h = c * full_dead_zone;
    }
    if c.is_nan() || c <= 0.0 {
        return None;
    }
    let params = HysteresisParams {
        c,
        alpha_per_m: shape.alpha_per_m,
        beta: -shape.alpha_per_m * h.min(c * full_dead_zone),
        offset_m,
        transition_exponent: shape.transition_exponent,
    };
    let mut model = Hysteresis::new(params, chi_in_m[0]);
    let mut sum = 0.0;
    for (k, (&u, &y)) in chi_in_m.iter().zip(chi_out_m).enumerate() {
        let yh = model.step(u);
        if k >= warmup {
            sum += (yh - y).powi(2);
        }
    }
    Some((params, sum / n as f64))
}

fn golden_section(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let r = (5.0_f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - r * (b - a), a + r * (b - a));
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..40 {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - r * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + r * (b - a);
            fd = f(d);
        }
    }
    0.5 * (a + b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capstan::CapstanModel;
    use rand::{Rng, SeedableRng};

    #[test]
    fn capstan_fit_recovers_mu_and_penalty() {
        let truth = CapstanModel {
            mu: 0.131,
            penalty: LengthPenalty {
                p1_rad: 0.08,
                p0_rad: 0.3,
            },
            length_m: 1.0,
            ea_n: 2e3,
            t0_n: 2.0,
            k_distal_n_per_m: 1e3,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut samples = vec![];
        for l in [0.04, 0.25, 0.5, 0.75, 1.0] {
            for deg in [48.0_f64, 90.0, 180.0, 450.0] {
                for t_in in [4.0, 8.0, 12.0] {
                    let m = CapstanModel {
                        length_m: l,
                        ..truth
                    };
                    let ratio = m.transmission_ratio(deg.to_radians(), Direction::Pull);
                    samples.push(TensionSample {
                        length_m: l,
                        phi_l_rad: deg.to_radians(),
                        t_in_n: t_in,
                        t_out_n: t_in * ratio * (1.0 + rng.gen_range(-0.002..0.002)),
                    });
                }
            }
        }
        let fit = fit_capstan(&samples).unwrap();
        assert!((fit.mu - 0.131).abs() < 0.002, "mu {}", fit.mu);
        assert!(
            (fit.penalty.p1_rad - 0.08).abs() < 0.02,
            "{:?}",
            fit.penalty
        );
        assert!((fit.penalty.p0_rad - 0.3).abs() < 0.03, "{:?}", fit.penalty);
    }

    #[test]
    fn capstan_fit_rejects_bad_samples() {
        let bad = [TensionSample {
            length_m: 1.0,
            phi_l_rad: 1.0,
            t_in_n: -1.0,
            t_out_n: 1.0,
        }; 4];
        let err = fit_capstan(&bad).unwrap_err();
        assert!(err.to_string().contains("sample 0"), "{err}");
        assert!(matches!(
            fit_capstan(&bad[..0]),
            Err(IdentifyError::NotEnoughData { .. })
        ));
    }

    #[test]
    fn compliance_fit_recovers_stiffness() {
        let (l, ea, t0) = (1.0, 2.5e3, 2.0);
        let x: f64 = 0.131 * 3.0;
        let samples: Vec<_> = [Direction::Pull, Direction::Release]
            .iter()
            .flat_map(|&d| {
                (1..10).map(move |i| {
                    let t_out = 2.0 + i as f64;
                    let g = match d {
                        Direction::Pull => (x.exp() - 1.0) / x,
                        Direction::Release => (1.0 - (-x).exp()) / x,
                    };
                    ElongationSample {
                        direction: d,
                        friction_exponent: x,
                        t_out_n: t_out,
                        elongation_m: l / ea * (t_out * g - t0),
                    }
                })
            })
            .collect();
        let (ea_fit, t0_fit) = fit_compliance(l, &samples).unwrap();
        assert!((ea_fit - ea).abs() < 1e-6 * ea && (t0_fit - t0).abs() < 1e-9);
    }

    #[test]
    fn hysteresis_fit_recovers_known_parameters() {
        recovers(HysteresisParams::from_shape(0.85, 0.7e-3, 0.8, 1.0, 0.2e-3));
    }

    #[test]
    fn hysteresis_fit_recovers_a_full_dead_zone() {
        // On the boundary of a full dead zone the fit is constrained, not
        // clipped.
        recovers(HysteresisParams::from_shape(0.8, 0.9e-3, 1.0, 1.0, -0.3e-3));
    }

    #[test]
    fn hysteresis_fit_recovers_a_sharp_backlash() {
        recovers(HysteresisParams::from_shape(0.8, 0.9e-3, 1.0, 0.0, -0.3e-3));
    }

    #[test]
    fn hysteresis_fit_recovers_an_intermediate_transition() {
        recovers(HysteresisParams::from_shape(0.85, 0.7e-3, 0.9, 0.6, 0.2e-3));
    }

    fn recovers(truth: HysteresisParams) {
        let mut model = Hysteresis::new(truth, 4e-3);
        let (mut xs, mut ys) = (vec![], vec![]);
        for k in 0..8000 {
            let t = k as f64 * 2e-3;
            let u = 4e-3 + 3e-3 * (0.9 * t).sin() * (1.0 + 0.3 * (0.23 * t).sin());
            xs.push(u);
            ys.push(model.step(u));
        }
        let fit = fit_hysteresis(&xs, &ys, 500).unwrap();
        let p = fit.params;
        assert!((p.c - truth.c).abs() < 0.01 * truth.c, "{p:?}");
        assert!(
            (p.half_gap_m() - truth.half_gap_m()).abs() < 0.03 * truth.half_gap_m(),
            "{p:?}"
        );
        assert!((p.offset_m - truth.offset_m).abs() < 2e-5, "{p:?}");
        assert_eq!(p.transition_exponent, truth.transition_exponent, "{p:?}");
        assert!(fit.rms_error_m < 2e-5, "rms {}", fit.rms_error_m);
    }
}
