//! What the modules learnt, in a form that outlives the process: a
//! restarted `ads` service starts each module's gyro bias estimate where
//! its last run left it (the modules stayed powered, so their biases moved
//! only by their slow walk) instead of from zero. A fresh estimate learns
//! only while its module turns slowly; with the tip moving, the bending
//! angles were up to a degree off for tens of seconds after a restart.

use crate::fusion::{BiasKalmanParams, LearntBias};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// The modules' names in the file, in pipeline order.
const NAMES: [&str; 3] = ["tip", "base", "proximal"];
/// Older than this, what a module learnt is not resumed: it may have warmed
/// or cooled since (the MPU-9250's gyro offset moves by about 0.2 deg/s per
/// degree C).
pub const MAX_AGE_S: f64 = 600.0;
/// A larger bias or uncertainty than this is no learnt estimate (the
/// part's offset is within 5 deg/s, 0.09 rad/s).
const MAX_RAD_PER_S: f64 = 0.5;

/// One module's learnt gyro bias and when (CLOCK_MONOTONIC) it was so.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Saved {
    pub saved_monotonic_ns: u64,
    pub bias: LearntBias,
}

/// The newest learnt gyro bias of each module.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LearntState {
    pub modules: [Option<Saved>; 3],
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    tip: Option<Entry>,
    base: Option<Entry>,
    proximal: Option<Entry>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    saved_monotonic_ns: u64,
    gyro_bias_rad_per_s: [f64; 3],
    sigma_rad_per_s: [f64; 3],
}

impl LearntState {
    /// With what the modules have learnt by `now_ns`; a module that has
    /// nothing now (warming up, away) keeps its last entry.
    pub fn updated(mut self, now_ns: u64, learnt: [Option<LearntBias>; 3]) -> Self {
        for (slot, bias) in self.modules.iter_mut().zip(learnt) {
            if let Some(bias) = bias {
                *slot = Some(Saved {
                    saved_monotonic_ns: now_ns,
                    bias,
                });
            }
        }
        self
    }

    pub fn to_toml(&self) -> String {
        let entry = |m: &Option<Saved>| {
            m.map(|m| Entry {
                saved_monotonic_ns: m.saved_monotonic_ns,
                gyro_bias_rad_per_s: m.bias.bias_rad_per_s.into(),
                sigma_rad_per_s: m.bias.sigma_rad_per_s.into(),
            })
        };
        let [tip, base, proximal] = self.modules.each_ref().map(entry);
        let body = toml::to_string(&File {
            tip,
            base,
            proximal,
        })
        .unwrap_or_default();
        format!(
            "# Written by `ads` every second: each module's gyro bias estimate (rad/s,\n\
             # body axes) and when it was so, resumed at its next start.\n{body}"
        )
    }

    /// Parses and checks a state file; the error names what is wrong.
    pub fn from_toml(text: &str) -> Result<Self, LearntError> {
        let file: File =
            toml::from_str(text).map_err(|e| LearntError::Parse(e.message().to_string()))?;
        let mut modules = [None; 3];
        let entries = [file.tip, file.base, file.proximal];
        for ((slot, entry), name) in modules.iter_mut().zip(entries).zip(NAMES) {
            *slot = entry.map(|e| checked(name, &e)).transpose()?;
        }
        Ok(Self { modules })
    }

    /// The biases to resume at `now_ns`, each aged by the time since it
    /// was saved, and why any was not (too old, or saved in the future: on
    /// another boot's clock).
    pub fn resumable(
        &self,
        now_ns: u64,
        p: &BiasKalmanParams,
    ) -> ([Option<LearntBias>; 3], Vec<String>) {
        let mut refused = vec![];
        let mut biases = [None; 3];
        for ((bias, saved), name) in biases.iter_mut().zip(&self.modules).zip(NAMES) {
            let Some(saved) = saved else { continue };
            match now_ns.checked_sub(saved.saved_monotonic_ns) {
                None => refused.push(format!("{name}: saved after now, on another boot's clock")),
                Some(age_ns) if age_ns as f64 * 1e-9 > MAX_AGE_S => refused.push(format!(
                    "{name}: saved {:.0} s ago, more than {MAX_AGE_S:.0} s",
                    age_ns as f64 * 1e-9
                )),
                Some(age_ns) => *bias = Some(saved.bias.aged(p, age_ns as f64 * 1e-9)),
            }
        }
        (biases, refused)
    }
}

/// What is wrong with a state file, by field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LearntError {
    /// TOML's message (it names an unknown field).
    #[error("{0}")]
    Parse(String),
    #[error("{module}.gyro_bias_rad_per_s = {values:?}: expected finite values within +-{MAX_RAD_PER_S} rad/s")]
    Bias {
        module: &'static str,
        values: [f64; 3],
    },
    #[error("{module}.sigma_rad_per_s = {values:?}: expected finite values from 0 to {MAX_RAD_PER_S} rad/s")]
    Sigma {
        module: &'static str,
        values: [f64; 3],
    },
}

fn checked(module: &'static str, e: &Entry) -> Result<Saved, LearntError> {
    let plausible = |v: &[f64; 3]| v.iter().all(|x| x.is_finite() && x.abs() <= MAX_RAD_PER_S);
    if !plausible(&e.gyro_bias_rad_per_s) {
        return Err(LearntError::Bias {
            module,
            values: e.gyro_bias_rad_per_s,
        });
    }
    if !plausible(&e.sigma_rad_per_s) || e.sigma_rad_per_s.iter().any(|s| *s < 0.0) {
        return Err(LearntError::Sigma {
            module,
            values: e.sigma_rad_per_s,
        });
    }
    Ok(Saved {
        saved_monotonic_ns: e.saved_monotonic_ns,
        bias: LearntBias {
            bias_rad_per_s: Vector3::from(e.gyro_bias_rad_per_s),
            sigma_rad_per_s: Vector3::from(e.sigma_rad_per_s),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAVED_NS: u64 = 5_000_000_000;

    fn bias(b: [f64; 3], sigma: [f64; 3]) -> LearntBias {
        LearntBias {
            bias_rad_per_s: Vector3::from(b),
            sigma_rad_per_s: Vector3::from(sigma),
        }
    }

    fn state() -> LearntState {
        LearntState::default().updated(
            SAVED_NS,
            [
                Some(bias([0.01, -0.0042, 0.003], [0.001, 0.002, 0.0015])),
                None,
                Some(bias([-0.007, 0.0, 1e-5], [0.003; 3])),
            ],
        )
    }

    #[test]
    fn a_state_round_trips_through_its_file() {
        let s = state();
        assert_eq!(LearntState::from_toml(&s.to_toml()), Ok(s));
    }

    #[test]
    fn a_module_with_nothing_new_keeps_its_last_entry() {
        let newer = bias([0.02, 0.0, 0.0], [0.001; 3]);
        let s = state().updated(SAVED_NS + 1_000, [None, Some(newer), None]);
        assert_eq!(s.modules[0], state().modules[0]);
        assert_eq!(
            s.modules[1],
            Some(Saved {
                saved_monotonic_ns: SAVED_NS + 1_000,
                bias: newer
            })
        );
    }

    #[test]
    fn a_resumed_bias_is_less_sure_the_older_it_is_and_never_less_than_fresh() {
        let p = BiasKalmanParams::default();
        let s = state();
        let at = |age_s: f64| s.resumable(SAVED_NS + (age_s * 1e9) as u64, &p);
        let sigma = |age_s: f64| at(age_s).0[0].unwrap().sigma_rad_per_s.x;
        assert!(sigma(1.0) >= 0.001 && sigma(1.0) < sigma(500.0));
        assert!(sigma(500.0) <= p.initial_sigma);
        let (resumed, refused) = at(1.0);
        assert_eq!(
            resumed[0].unwrap().bias_rad_per_s,
            state().modules[0].unwrap().bias.bias_rad_per_s
        );
        assert!(resumed[1].is_none() && refused.is_empty());
        let (resumed, refused) = at(MAX_AGE_S + 1.0);
        assert!(resumed.iter().all(Option::is_none));
        assert!(refused[0].contains("tip: saved 601 s ago"), "{refused:?}");
        let (_, refused) = s.resumable(1, &p);
        assert!(refused[0].contains("another boot"), "{refused:?}");
    }

    #[test]
    fn a_bad_file_is_an_error_that_names_the_field() {
        let text = state().to_toml();
        let cases = [
            (text.replace("0.01,", "nan,"), "tip.gyro_bias_rad_per_s"),
            (text.replace("0.01,", "3.0,"), "tip.gyro_bias_rad_per_s"),
            (text.replace("0.001,", "-0.001,"), "tip.sigma_rad_per_s"),
            (text.replace("[tip]", "[middle]"), "middle"),
            (
                text.replacen("saved_monotonic_ns", "saved_ns", 1),
                "saved_ns",
            ),
            ("not toml at all".to_string(), ""),
        ];
        for (bad, field) in cases {
            let e = LearntState::from_toml(&bad).unwrap_err().to_string();
            assert!(e.contains(field), "{field}: {e}");
        }
    }
}
