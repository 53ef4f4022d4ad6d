//! The motor board's position servo as a second-order loop, identified
//! from steps of its set-point, and its settling time.
//!
//! The position loop lets the servo traverse a dead zone at the slew limit
//! and gives it the time its lag takes to decay to arrive once its
//! set-point has; a servo still short after that is held back by the load,
//! which the loop corrects. That time is the board's, so it is identified
//! on the bench, not assumed.

use crate::identify::IdentifyError;
use crate::optimize::{nelder_mead, NelderMeadOptions};

/// Time constants of the servo's slowest mode after which its lag has
/// decayed to 5 % (`exp(-3)`): the usual 5 % settling. (A 1 % band
/// depends on whether the overshoot, 1.5 % at a damping of 0.8, crosses
/// it: the time jumps between 40 and 60 ms for a small change of damping.)
const SETTLED_TIME_CONSTANTS: f64 = 3.0;

/// The servos a fit may find and a calibration file may hold: a board
/// servo a 1 kHz position loop can close around, and a command path of at
/// most 50 ms (or a board that acts within the cycle it samples in).
pub const NATURAL_HZ_RANGE: std::ops::RangeInclusive<f64> = 0.5..=200.0;
pub const DAMPING_RANGE: std::ops::RangeInclusive<f64> = 0.2..=3.0;
pub const DELAY_S_RANGE: std::ops::RangeInclusive<f64> = -2e-3..=50e-3;

/// The integration step of the model: well below the period of any board
/// servo a position loop at 1 kHz can close around.
const MODEL_DT_S: f64 = 1e-4;

/// `x'' = wn^2 * (set-point(t - delay) - load offset - x) - 2 * damping * wn * x'`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoModel {
    pub natural_hz: f64,
    pub damping: f64,
    /// From the set-point's sample to the servo acting on it (the command
    /// path's): negative by up to a board cycle when the board acts on the
    /// set-point it reports with.
    pub delay_s: f64,
}

impl ServoModel {
    fn wn(&self) -> f64 {
        std::f64::consts::TAU * self.natural_hz
    }

    /// From the set-point's arrival until the servo's lag has decayed to
    /// 5 % (the delay included): the time a traverse needs.
    pub fn lag_decay_s(&self) -> f64 {
        let z = self.damping;
        // The slowest pole's decay rate: z*wn while underdamped.
        let rate_per_s = if z <= 1.0 {
            z * self.wn()
        } else {
            (z - (z * z - 1.0).sqrt()) * self.wn()
        };
        SETTLED_TIME_CONSTANTS / rate_per_s + self.delay_s.max(0.0)
    }

    /// One semi-implicit Euler step toward `target`.
    fn advance(&self, x: f64, v: f64, target: f64, dt_s: f64) -> (f64, f64) {
        let wn = self.wn();
        let v = v + (wn * wn * (target - x) - 2.0 * self.damping * wn * v) * dt_s;
        (x + v * dt_s, v)
    }

    /// The model's positions at the record's sample times, starting where
    /// the servo was, at rest. The load holds the servo off its set-point
    /// by what it was off at rest before and after the step, shifting in
    /// proportion to the set-point's progress.
    fn response(&self, r: &StepRecord) -> Vec<f64> {
        let (first, last) = (r.samples[0], r.samples[r.samples.len() - 1]);
        let (offset_before_m, offset_after_m) = (
            first.setpoint_m - first.position_m,
            last.setpoint_m - r.rest_after_m(),
        );
        let span_m = last.setpoint_m - first.setpoint_m;
        let target = |time_s: f64| {
            let sp = r.setpoint_at(time_s - self.delay_s);
            let progress = ((sp - first.setpoint_m) / span_m).clamp(0.0, 1.0);
            sp - offset_before_m - progress * (offset_after_m - offset_before_m)
        };
        let (mut x, mut v, mut t) = (first.position_m, 0.0, first.time_s);
        let mut out = Vec::with_capacity(r.samples.len());
        for s in &r.samples {
            let n = ((s.time_s - t) / MODEL_DT_S).ceil().max(0.0) as usize;
            let dt = if n > 0 {
                (s.time_s - t) / n as f64
            } else {
                0.0
            };
            for _ in 0..n {
                t += dt;
                (x, v) = self.advance(x, v, target(t), dt);
            }
            t = s.time_s;
            out.push(x);
        }
        out
    }
}

/// One board cycle of a servo step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoSample {
    pub time_s: f64,
    pub setpoint_m: f64,
    pub position_m: f64,
}

/// A step of the set-point, recorded from rest before it to rest after it
/// (the last quarter of the record).
#[derive(Debug, Clone, PartialEq)]
pub struct StepRecord {
    pub samples: Vec<ServoSample>,
}

impl StepRecord {
    /// The set-point at `time_s`, linear between samples, held before the
    /// first and after the last.
    fn setpoint_at(&self, time_s: f64) -> f64 {
        let s = &self.samples;
        let after = s.partition_point(|x| x.time_s < time_s);
        if after == 0 {
            return s[0].setpoint_m;
        }
        if after == s.len() {
            return s[s.len() - 1].setpoint_m;
        }
        let (a, b) = (s[after - 1], s[after]);
        a.setpoint_m + (b.setpoint_m - a.setpoint_m) * (time_s - a.time_s) / (b.time_s - a.time_s)
    }

    fn rest_after_m(&self) -> f64 {
        let n = self.samples.len();
        let rest = &self.samples[n - n / 4..];
        rest.iter().map(|s| s.position_m).sum::<f64>() / rest.len() as f64
    }

    fn check(&self) -> Result<(), IdentifyError> {
        const MIN_SAMPLES: usize = 40;
        let n = self.samples.len();
        if n < MIN_SAMPLES {
            return Err(IdentifyError::NotEnoughData {
                what: WHAT,
                needed: MIN_SAMPLES,
                got: n,
            });
        }
        let bad = |(i, s): (usize, &ServoSample)| {
            let finite =
                s.time_s.is_finite() && s.setpoint_m.is_finite() && s.position_m.is_finite();
            let ordered = i == 0 || s.time_s > self.samples[i - 1].time_s;
            !(finite && ordered)
        };
        if let Some(index) = self.samples.iter().enumerate().position(bad) {
            return Err(IdentifyError::BadSample {
                what: WHAT,
                index,
                why: "not a finite time, set-point and position after the one before",
            });
        }
        if self.samples[n - 1].setpoint_m == self.samples[0].setpoint_m {
            return Err(IdentifyError::BadSample {
                what: WHAT,
                index: 0,
                why: "the set-point did not step",
            });
        }
        Ok(())
    }
}

const WHAT: &str = "servo step";

/// Natural frequency and damping that best reproduce the recorded steps
/// (least squares on the position, Nelder-Mead).
pub fn fit_servo(records: &[StepRecord]) -> Result<ServoModel, IdentifyError> {
    if records.is_empty() {
        return Err(IdentifyError::NotEnoughData {
            what: WHAT,
            needed: 1,
            got: 0,
        });
    }
    records.iter().try_for_each(StepRecord::check)?;
    let model = |x: &[f64]| ServoModel {
        natural_hz: x[0].exp(),
        damping: x[1],
        delay_s: x[2] * 1e-3,
    };
    let cost = |x: &[f64]| {
        let m = model(x);
        let physical = DAMPING_RANGE.contains(&m.damping)
            && NATURAL_HZ_RANGE.contains(&m.natural_hz)
            && DELAY_S_RANGE.contains(&m.delay_s);
        if !physical {
            return f64::INFINITY;
        }
        records
            .iter()
            .map(|r| {
                let fitted = m.response(r);
                r.samples
                    .iter()
                    .zip(fitted)
                    .map(|(s, x)| (s.position_m - x).powi(2))
                    .sum::<f64>()
            })
            .sum()
    };
    let best = nelder_mead(
        cost,
        &[10.0_f64.ln(), 0.7, 1.0],
        &[0.5, 0.2, 2.0],
        NelderMeadOptions {
            max_evals: 600,
            f_tol: 1e-18,
        },
    );
    let fit = model(&best.x);
    if !best.cost.is_finite() {
        return Err(IdentifyError::Unphysical { what: WHAT });
    }
    Ok(fit)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `model` driven from rest at 2 mm toward a set-point moved to 5 mm at
    /// 0.1 m/s, held `load_m` off it at the end, sampled at 1 kHz and
    /// quantised like the board's encoder (7.7 um).
    fn record(model: ServoModel, load_m: f64) -> StepRecord {
        let (dt, quantum_m) = (1e-3, 7.67e-6);
        let setpoint = |t: f64| (2e-3 + 0.1 * t.max(0.0)).min(5e-3);
        let (mut x, mut v) = (2e-3_f64, 0.0);
        let samples = (0..600)
            .map(|k| {
                let time_s = k as f64 * dt;
                for j in 0..10 {
                    let sp = setpoint(time_s - dt + j as f64 * dt / 10.0 - model.delay_s);
                    let held = load_m * (sp - 2e-3) / 3e-3;
                    (x, v) = model.advance(x, v, sp - held, dt / 10.0);
                }
                ServoSample {
                    time_s,
                    setpoint_m: setpoint(time_s),
                    position_m: (x / quantum_m).round() * quantum_m,
                }
            })
            .collect();
        StepRecord { samples }
    }

    #[test]
    fn the_lag_decays_in_three_time_constants_of_the_slowest_mode() {
        let m = ServoModel {
            natural_hz: 15.0,
            damping: 0.8,
            delay_s: 0.0,
        };
        let wn = m.wn();
        assert!((m.lag_decay_s() - 3.0 / (0.8 * wn)).abs() < 1e-12);
        // Overdamped: the slow pole of (s + 2*wn)(s + wn/2), damping 1.25.
        let slow = ServoModel { damping: 1.25, ..m };
        assert!((slow.lag_decay_s() - 3.0 / (0.5 * wn)).abs() < 1e-12);
        let late = ServoModel { delay_s: 2e-3, ..m };
        assert!((late.lag_decay_s() - m.lag_decay_s() - 2e-3).abs() < 1e-12);
        // A servo that acts within the cycle waits no less.
        let early = ServoModel {
            delay_s: -1e-3,
            ..m
        };
        assert_eq!(early.lag_decay_s(), m.lag_decay_s());
        // Its lag after a 3 mm move at 0.1 m/s has fallen to 5 % by then.
        let (mut x, mut v, mut t) = (0.0, 0.0, 0.0_f64);
        while t < 0.03 {
            t += 1e-5;
            (x, v) = m.advance(x, v, (0.1 * t).min(3e-3), 1e-5);
        }
        let lag_at_arrival = 3e-3 - x;
        for _ in 0..(m.lag_decay_s() / 1e-5) as usize {
            (x, v) = m.advance(x, v, 3e-3, 1e-5);
        }
        assert!(
            (3e-3 - x).abs() < 0.05 * lag_at_arrival,
            "{x} {lag_at_arrival}"
        );
    }

    #[test]
    fn the_fit_recovers_the_servo_from_loaded_quantised_steps() {
        // The record's servo acts on a set-point a cycle after its sample.
        let truth = ServoModel {
            natural_hz: 15.0,
            damping: 0.8,
            delay_s: 1e-3,
        };
        let records = [record(truth, 0.0), record(truth, 80e-6)];
        let fit = fit_servo(&records).unwrap();
        assert!((fit.natural_hz - 15.0).abs() < 0.3, "{fit:?}");
        assert!((fit.damping - 0.8).abs() < 0.03, "{fit:?}");
        assert!((fit.delay_s - 1e-3).abs() < 0.7e-3, "{fit:?}");
        let decay = (fit.lag_decay_s(), truth.lag_decay_s());
        assert!((decay.0 - decay.1).abs() < 2e-3, "{decay:?}");
    }

    #[test]
    fn bad_records_are_named() {
        assert!(fit_servo(&[]).is_err());
        let mut r = record(
            ServoModel {
                natural_hz: 15.0,
                damping: 0.8,
                delay_s: 1e-3,
            },
            0.0,
        );
        r.samples[9].position_m = f64::NAN;
        let err = fit_servo(&[r.clone()]).unwrap_err().to_string();
        assert!(
            err.contains("servo step") && err.contains("sample 9"),
            "{err}"
        );
        r.samples.truncate(10);
        assert!(fit_servo(&[r]).is_err());
        let flat = StepRecord {
            samples: (0..100)
                .map(|k| ServoSample {
                    time_s: k as f64 * 1e-3,
                    setpoint_m: 1e-3,
                    position_m: 1e-3,
                })
                .collect(),
        };
        let err = fit_servo(&[flat]).unwrap_err().to_string();
        assert!(err.contains("did not step"), "{err}");
    }
}
