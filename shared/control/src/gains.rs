//! Gains of every scheme. They are not typed in by hand: `capstan tune`
//! finds them with one automatic procedure for all schemes and writes the
//! file the schemes load.

use crate::Scheme;
use serde::{Deserialize, Serialize};

/// The motor position loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopGains {
    pub kp: f64,
    pub ki_per_s: f64,
    /// Velocity lead that compensates the servo lag.
    pub lead_s: f64,
    /// Time constant of the process-output filter `Fp`.
    pub output_filter_s: f64,
}

/// The adaptive law and its position loop (adaptive scheme).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveGains {
    #[serde(rename = "loop")]
    pub position: LoopGains,
    /// Weight of the error's integral in the sliding variable `s`.
    pub lambda_per_s: f64,
    /// Feedback on the sliding variable.
    pub k_per_s: f64,
    /// Width of the robust term's boundary layer.
    pub eps_mm: f64,
    /// Adaptation rate of the inverse gain `phi = 1/c`.
    pub gamma_phi: f64,
    /// Adaptation rate of the disturbance bound `D`.
    pub gamma_d: f64,
}

/// The mixed scheme's refinement law and its position loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MixedGains {
    #[serde(rename = "loop")]
    pub position: LoopGains,
    /// Adaptation rate of the static model's compliance scale.
    pub gamma_compliance: f64,
    /// Adaptation rate of the static model's input offset.
    pub gamma_offset: f64,
    /// Integral action on the distal tracking error.
    pub k_track_per_s: f64,
    /// Time constant of the load-disturbance filter `Fd`.
    pub load_filter_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    pub feedback: LoopGains,
    pub feedforward: LoopGains,
    pub adaptive: AdaptiveGains,
    pub mixed: MixedGains,
}

/// A tunable gain: its name and its admissible range.
#[derive(Debug, Clone, Copy)]
pub struct Bound {
    pub name: &'static str,
    pub min: f64,
    pub max: f64,
}

const LOOP_BOUNDS: [Bound; 4] = [
    Bound {
        name: "kp",
        min: 0.0,
        max: 5.0,
    },
    Bound {
        name: "ki_per_s",
        min: 0.0,
        max: 60.0,
    },
    Bound {
        name: "lead_s",
        min: 0.0,
        max: 0.2,
    },
    Bound {
        name: "output_filter_s",
        min: 0.0,
        max: 0.03,
    },
];

const ADAPTIVE_BOUNDS: [Bound; 5] = [
    Bound {
        name: "lambda_per_s",
        min: 0.0,
        max: 20.0,
    },
    Bound {
        name: "k_per_s",
        min: 0.0,
        max: 60.0,
    },
    Bound {
        name: "eps_mm",
        min: 0.01,
        max: 5.0,
    },
    Bound {
        name: "gamma_phi",
        min: 0.0,
        max: 5.0,
    },
    Bound {
        name: "gamma_d",
        min: 0.0,
        max: 20.0,
    },
];

const MIXED_BOUNDS: [Bound; 4] = [
    Bound {
        name: "gamma_compliance",
        min: 0.0,
        max: 1.5,
    },
    Bound {
        name: "gamma_offset",
        min: 0.0,
        max: 1.5,
    },
    Bound {
        name: "k_track_per_s",
        min: 0.0,
        max: 20.0,
    },
    Bound {
        name: "load_filter_s",
        min: 0.0,
        max: 0.2,
    },
];

impl LoopGains {
    fn to_vec(self) -> Vec<f64> {
        vec![self.kp, self.ki_per_s, self.lead_s, self.output_filter_s]
    }

    fn from_slice(x: &[f64]) -> Self {
        Self {
            kp: x[0],
            ki_per_s: x[1],
            lead_s: x[2],
            output_filter_s: x[3],
        }
    }
}

impl AdaptiveGains {
    fn to_vec(self) -> Vec<f64> {
        let mut v = self.position.to_vec();
        v.extend([
            self.lambda_per_s,
            self.k_per_s,
            self.eps_mm,
            self.gamma_phi,
            self.gamma_d,
        ]);
        v
    }

    fn from_slice(x: &[f64]) -> Self {
        Self {
            position: LoopGains::from_slice(&x[..4]),
            lambda_per_s: x[4],
            k_per_s: x[5],
            eps_mm: x[6],
            gamma_phi: x[7],
            gamma_d: x[8],
        }
    }
}

impl MixedGains {
    fn to_vec(self) -> Vec<f64> {
        let mut v = self.position.to_vec();
        v.extend([
            self.gamma_compliance,
            self.gamma_offset,
            self.k_track_per_s,
            self.load_filter_s,
        ]);
        v
    }

    fn from_slice(x: &[f64]) -> Self {
        Self {
            position: LoopGains::from_slice(&x[..4]),
            gamma_compliance: x[4],
            gamma_offset: x[5],
            k_track_per_s: x[6],
            load_filter_s: x[7],
        }
    }
}

impl Gains {
    /// Starting point of the tuning search, the same for every scheme.
    pub fn untuned() -> Self {
        let position = LoopGains {
            kp: 0.5,
            ki_per_s: 5.0,
            lead_s: 0.02,
            output_filter_s: 0.005,
        };
        Self {
            feedback: position,
            feedforward: position,
            adaptive: AdaptiveGains {
                position,
                lambda_per_s: 1.0,
                k_per_s: 1.0,
                eps_mm: 0.2,
                gamma_phi: 0.05,
                gamma_d: 0.5,
            },
            mixed: MixedGains {
                position,
                gamma_compliance: 0.02,
                gamma_offset: 0.05,
                k_track_per_s: 1.0,
                load_filter_s: 0.02,
            },
        }
    }

    /// The tunable gains of one scheme, with their ranges.
    pub fn bounds(scheme: Scheme) -> Vec<Bound> {
        match scheme {
            Scheme::Feedback | Scheme::Feedforward => LOOP_BOUNDS.to_vec(),
            Scheme::Adaptive => LOOP_BOUNDS
                .iter()
                .chain(&ADAPTIVE_BOUNDS)
                .copied()
                .collect(),
            Scheme::Mixed => LOOP_BOUNDS.iter().chain(&MIXED_BOUNDS).copied().collect(),
        }
    }

    pub fn vector(&self, scheme: Scheme) -> Vec<f64> {
        match scheme {
            Scheme::Feedback => self.feedback.to_vec(),
            Scheme::Feedforward => self.feedforward.to_vec(),
            Scheme::Adaptive => self.adaptive.to_vec(),
            Scheme::Mixed => self.mixed.to_vec(),
        }
    }

    /// These gains with one scheme's replaced by `x` (in [`Gains::bounds`] order).
    pub fn with_vector(mut self, scheme: Scheme, x: &[f64]) -> Self {
        match scheme {
            Scheme::Feedback => self.feedback = LoopGains::from_slice(x),
            Scheme::Feedforward => self.feedforward = LoopGains::from_slice(x),
            Scheme::Adaptive => self.adaptive = AdaptiveGains::from_slice(x),
            Scheme::Mixed => self.mixed = MixedGains::from_slice(x),
        }
        self
    }

    /// Checks every gain against its range; the error names the gain.
    pub fn validate(&self) -> Result<(), crate::FieldError> {
        for scheme in Scheme::ALL {
            for (b, v) in Self::bounds(scheme).iter().zip(self.vector(scheme)) {
                crate::check_range(&format!("{scheme}.{}", b.name), v, b.min..=b.max)
                    .map_err(|e| e.within("gains"))?;
            }
        }
        Ok(())
    }

    pub fn from_toml(text: &str) -> Result<Self, crate::FieldError> {
        let g: Gains = toml::from_str(text)
            .map_err(|e| crate::FieldError::Parse(e.to_string()).within("gains"))?;
        g.validate()?;
        Ok(g)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("gains always serialise")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_through_toml_and_vectors() {
        let g = Gains::untuned();
        assert_eq!(Gains::from_toml(&g.to_toml()).unwrap(), g);
        for s in Scheme::ALL {
            assert_eq!(g.with_vector(s, &g.vector(s)), g);
            assert_eq!(Gains::bounds(s).len(), g.vector(s).len());
        }
    }

    #[test]
    fn out_of_range_gain_is_named() {
        let g = Gains::untuned().with_vector(
            Scheme::Mixed,
            &[0.5, 5.0, 0.02, 0.005, 9.0, 0.0, 0.0, 1.0, 0.0],
        );
        let err = g.validate().unwrap_err().to_string();
        assert!(err.contains("mixed.gamma_c"), "{err}");
        let err = Gains::from_toml("[feedback]\nkp = 1.0\nbogus = 2.0\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("bogus") || err.contains("unknown"), "{err}");
    }
}
