//! Endoscope types, tools in the working channel and subjects drawn from
//! batch variation.

use crate::chain::ChainParams;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
pub use setup::endoscope::{EndoscopeKind, Tool, MAX_BATCH_SEED};

/// How a tool in the working channel changes the chain and the bending
/// section.
trait ToolPhysics {
    fn mu_factor(self) -> f64;
    fn straight_friction_n_per_m(self) -> f64;
    fn stiffness_factor(self) -> f64;
}

impl ToolPhysics for Tool {
    fn mu_factor(self) -> f64 {
        match self {
            Tool::BiopsyForceps => 1.03,
            Tool::Snare => 1.06,
            Tool::Knife => 1.10,
        }
    }

    fn straight_friction_n_per_m(self) -> f64 {
        match self {
            Tool::BiopsyForceps => 0.2,
            Tool::Snare => 0.4,
            Tool::Knife => 0.6,
        }
    }

    fn stiffness_factor(self) -> f64 {
        match self {
            Tool::BiopsyForceps => 1.05,
            Tool::Snare => 1.12,
            Tool::Knife => 1.20,
        }
    }
}

/// One bending DOF: its tendon-sheath chain and the bending section it pulls.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DofParams {
    pub chain: ChainParams,
    /// Tendon offset from the bending section's neutral axis: `theta = chi_out / r`.
    pub bend_radius_m: f64,
}

/// One physical endoscope with a tool installed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Endoscope {
    pub kind: EndoscopeKind,
    pub tool: Tool,
    pub dofs: [DofParams; 2],
}

/// Nodes in the stick-slip chain.
pub const CHAIN_NODES: usize = 50;

/// Batch-mean tendon of the model, before the tool.
fn nominal_chain(kind: EndoscopeKind) -> ChainParams {
    ChainParams {
        nodes: CHAIN_NODES,
        length_m: kind.length_m(),
        mu: 0.131,
        // Effective: tendon, sheath compression and terminations together.
        ea_n: 2.0e3,
        t0_n: 8.0,
        k_distal_n_per_m: 0.3e3,
        k_contact_n_per_m: 1.0e5,
        f0_n_per_m: 0.3,
    }
}

const NOMINAL_BEND_RADIUS_M: f64 = 3.5e-3;

impl Endoscope {
    /// The batch-mean endoscope: what the calibration rig is built from.
    pub fn nominal(kind: EndoscopeKind, tool: Tool) -> Self {
        let chain = with_tool(nominal_chain(kind), tool);
        let dof = DofParams {
            chain,
            bend_radius_m: NOMINAL_BEND_RADIUS_M,
        };
        Self {
            kind,
            tool,
            dofs: [dof; 2],
        }
    }

    /// An endoscope from a manufacturing batch: `mu`, `EA`, `k_L`, `T0` and
    /// the tendon offset vary by a few to 20 %, per DOF.
    pub fn from_batch(kind: EndoscopeKind, tool: Tool, batch_seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(batch_seed);
        let mut draw = |spread: f64| 1.0 + rng.gen_range(-spread..=spread);
        let batch_mu = draw(0.06);
        let batch_ea = draw(0.15);
        let mut dof = || {
            let base = nominal_chain(kind);
            let chain = ChainParams {
                mu: base.mu * batch_mu * draw(0.02),
                ea_n: base.ea_n * batch_ea * draw(0.05),
                t0_n: base.t0_n * draw(0.10),
                k_distal_n_per_m: base.k_distal_n_per_m * draw(0.10),
                f0_n_per_m: base.f0_n_per_m * draw(0.20),
                ..base
            };
            DofParams {
                chain: with_tool(chain, tool),
                bend_radius_m: NOMINAL_BEND_RADIUS_M * draw(0.03),
            }
        };
        let dofs = [dof(), dof()];
        Self { kind, tool, dofs }
    }

    /// The same endoscope with another sheath length (calibration custom
    /// endoscopes of 0.04-1 m).
    pub fn with_length(mut self, length_m: f64) -> Self {
        for d in &mut self.dofs {
            d.chain.length_m = length_m;
        }
        self
    }
}

fn with_tool(chain: ChainParams, tool: Tool) -> ChainParams {
    ChainParams {
        mu: chain.mu * tool.mu_factor(),
        f0_n_per_m: chain.f0_n_per_m + tool.straight_friction_n_per_m(),
        k_distal_n_per_m: chain.k_distal_n_per_m * tool.stiffness_factor(),
        ..chain
    }
}

/// One subject of the study: an endoscope from its own batch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Subject {
    pub id: u32,
    pub kind: EndoscopeKind,
    pub batch_seed: u64,
}

impl Subject {
    /// `count` subjects, the first half gastroscopes and the rest colonoscopes,
    /// each from its own batch, reproducibly from `seed`.
    pub fn cohort(count: u32, seed: u64) -> Vec<Subject> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x005e_edc0_4e11);
        (0..count)
            .map(|id| Subject {
                id,
                kind: if id < count.div_ceil(2) {
                    EndoscopeKind::Gastroscope
                } else {
                    EndoscopeKind::Colonoscope
                },
                batch_seed: rng.gen_range(0..=MAX_BATCH_SEED),
            })
            .collect()
    }

    pub fn endoscope(&self, tool: Tool) -> Endoscope {
        Endoscope::from_batch(self.kind, tool, self.batch_seed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cohort_is_reproducible_and_split_by_kind() {
        let a = Subject::cohort(20, 7);
        assert_eq!(a, Subject::cohort(20, 7));
        assert_ne!(a, Subject::cohort(20, 8));
        assert_eq!(
            a.iter()
                .filter(|s| s.kind == EndoscopeKind::Gastroscope)
                .count(),
            10
        );
    }

    #[test]
    fn batch_variation_stays_within_twenty_percent() {
        let nominal = Endoscope::nominal(EndoscopeKind::Gastroscope, Tool::Snare);
        for s in Subject::cohort(20, 1) {
            let e = s.endoscope(Tool::Snare);
            let n = Endoscope::nominal(s.kind, Tool::Snare).dofs[0].chain;
            for d in e.dofs {
                let rel = |a: f64, b: f64| (a / b - 1.0).abs();
                assert!(rel(d.chain.mu, n.mu) < 0.09);
                assert!(rel(d.chain.ea_n, n.ea_n) < 0.21);
                assert!(rel(d.chain.k_distal_n_per_m, n.k_distal_n_per_m) < 0.11);
            }
        }
        assert!(nominal.dofs[0].chain.mu > 0.131, "tools add friction");
    }
}

#[cfg(test)]
mod calibration_tests {
    use super::*;
    use crate::chain::SheathChain;

    /// Input travel after a reversal at 4 mm of distal displacement before
    /// the distal end moves back by 1 um: the lost motion.
    fn lost_motion_m(phi_l_deg: f64) -> f64 {
        let chain =
            Endoscope::nominal(EndoscopeKind::Gastroscope, Tool::BiopsyForceps).dofs[0].chain;
        let dphi = phi_l_deg.to_radians() / (chain.nodes - 1) as f64;
        let mut c = SheathChain::new(chain);
        let mut x = 0.0;
        while c.chi_out_m() < 4e-3 {
            x += 2e-6;
            c.step(x, |_| dphi);
        }
        let top = c.chi_out_m();
        let start = x;
        while c.chi_out_m() > top - 1e-6 && start - x < 20e-3 {
            x -= 2e-6;
            c.step(x, |_| dphi);
        }
        start - x
    }

    #[test]
    fn nominal_lost_motion_has_the_documented_magnitudes() {
        // docs/architecture.md, "The plant": about 0.7 mm at 45 deg, 2 mm at 160 deg, 5.5 mm at 450 deg.
        let (a, b, c) = (
            lost_motion_m(45.0),
            lost_motion_m(160.0),
            lost_motion_m(450.0),
        );
        assert!((0.5e-3..1.0e-3).contains(&a), "45 deg: {a}");
        assert!((1.6e-3..2.5e-3).contains(&b), "160 deg: {b}");
        assert!((4.5e-3..7.0e-3).contains(&c), "450 deg: {c}");
    }
}
