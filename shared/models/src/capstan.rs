//! The discrete static (capstan) model of a tendon in a sheath.
//!
//! The tension decays exponentially with the accumulated bend angle where the
//! tendon slides: `T(s) = T_in * exp(-zeta * mu * Phi(s))`. It needs only
//! `Phi_L` (not the shape) and is instantaneous, which is what lets the mixed
//! scheme re-seed its dynamic model the moment the configuration changes.

use serde::{Deserialize, Serialize};

/// Direction of sliding: the paper's direction index `zeta`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Direction {
    /// `zeta = +1`: the proximal end pulls, tension falls distally.
    Pull,
    /// `zeta = -1`: the proximal end releases, tension rises distally.
    Release,
}

impl Direction {
    pub fn zeta(self) -> f64 {
        match self {
            Direction::Pull => 1.0,
            Direction::Release => -1.0,
        }
    }
}

/// Length penalty as an equivalent extra wrap angle, `P(L) = p1*ln(L) + p0`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LengthPenalty {
    pub p1_rad: f64,
    pub p0_rad: f64,
}

impl LengthPenalty {
    pub fn at(&self, length_m: f64) -> f64 {
        self.p1_rad * length_m.ln() + self.p0_rad
    }
}

/// Static model of one TSS with uniform curvature along its length.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CapstanModel {
    /// Friction coefficient between tendon and sheath.
    pub mu: f64,
    pub penalty: LengthPenalty,
    /// Sheath length.
    pub length_m: f64,
    /// Effective axial stiffness of the tendon (with terminations).
    pub ea_n: f64,
    /// Pre-tension, the uniform tension at rest.
    pub t0_n: f64,
    /// Stiffness of the bending section seen by the tendon at the distal end.
    pub k_distal_n_per_m: f64,
}

/// Two branches `chi_in = slope * chi_out + intercept` of the full-sliding
/// relation, and the hysteresis parameters that summarise them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Branches {
    pub pull_slope: f64,
    pub pull_intercept_m: f64,
    pub release_slope: f64,
    pub release_intercept_m: f64,
}

impl CapstanModel {
    /// The wrap angle the friction acts over: `Phi_L + P(L)`, never negative.
    pub fn effective_angle_rad(&self, phi_l_rad: f64) -> f64 {
        (phi_l_rad + self.penalty.at(self.length_m)).max(0.0)
    }

    /// `T_out / T_in` in full sliding.
    pub fn transmission_ratio(&self, phi_l_rad: f64, dir: Direction) -> f64 {
        (-dir.zeta() * self.mu * self.effective_angle_rad(phi_l_rad)).exp()
    }

    /// Tension at accumulated angle `phi_rad` from the proximal end, where the
    /// tendon slides.
    pub fn tension_at(&self, t_in_n: f64, phi_rad: f64, dir: Direction) -> f64 {
        t_in_n * (-dir.zeta() * self.mu * phi_rad).exp()
    }

    /// The input tension needed for a distal tension `t_out_n` in full sliding.
    pub fn required_input_tension(&self, t_out_n: f64, phi_l_rad: f64, dir: Direction) -> f64 {
        t_out_n / self.transmission_ratio(phi_l_rad, dir)
    }

    /// Effective transmission point `Phi0`: how far along the sheath (in
    /// accumulated angle) a change of `T_in` from the uniform `T0` reaches.
    /// Returns 0 when `T_in` moves against the direction.
    pub fn transmission_point_rad(&self, t_in_n: f64, dir: Direction) -> f64 {
        let ratio = t_in_n / self.t0_n;
        if ratio <= 0.0 {
            return 0.0;
        }
        (ratio.ln() / (dir.zeta() * self.mu)).max(0.0)
    }

    /// The band of `T_in` within which the distal end does not move.
    pub fn dead_zone_n(&self, phi_l_rad: f64) -> (f64, f64) {
        let x = self.mu * self.effective_angle_rad(phi_l_rad);
        (self.t0_n * (-x).exp(), self.t0_n * x.exp())
    }

    /// Elongation of the tendon relative to the rest state at `T0`, for a
    /// monotone change of `T_in` from `T0` (uniform curvature).
    pub fn elongation_m(&self, t_in_n: f64, phi_l_rad: f64, dir: Direction) -> f64 {
        let phi_eff = self.effective_angle_rad(phi_l_rad);
        if phi_eff <= 0.0 {
            return self.length_m * (t_in_n - self.t0_n) / self.ea_n;
        }
        let phi0 = self.transmission_point_rad(t_in_n, dir).min(phi_eff);
        let zm = dir.zeta() * self.mu;
        self.length_m / (self.ea_n * phi_eff)
            * (t_in_n * (1.0 - (-zm * phi0).exp()) / zm - self.t0_n * phi0)
    }

    /// Backlash width in input displacement (pull branch minus release branch
    /// at equal `T_out`). It grows with `Phi_L`.
    pub fn backlash_width_m(&self, t_out_n: f64, phi_l_rad: f64) -> f64 {
        let x = self.mu * self.effective_angle_rad(phi_l_rad);
        if x <= 0.0 {
            return 0.0;
        }
        2.0 * self.length_m * t_out_n * (x.cosh() - 1.0) / (self.ea_n * x)
    }

    /// Input displacement (from the rest state at `T0`) that holds the distal
    /// end at `chi_out_m` under distal tension `t_out_n` while the tendon
    /// slides in `dir`: the static model's inverse on one branch.
    pub fn sliding_input_m(
        &self,
        chi_out_m: f64,
        t_out_n: f64,
        phi_l_rad: f64,
        dir: Direction,
    ) -> f64 {
        let x = self.mu * self.effective_angle_rad(phi_l_rad);
        chi_out_m + self.length_m / self.ea_n * (t_out_n * mean_tension_factor(x, dir) - self.t0_n)
    }

    /// Full-sliding branches with the distal spring `T_out = T0 + k*chi_out`.
    pub fn branches(&self, phi_l_rad: f64) -> Branches {
        let x = self.mu * self.effective_angle_rad(phi_l_rad);
        let (g_pull, g_release) = (
            mean_tension_factor(x, Direction::Pull),
            mean_tension_factor(x, Direction::Release),
        );
        let compliance = self.length_m / self.ea_n;
        let branch = |g: f64| {
            (
                1.0 + compliance * self.k_distal_n_per_m * g,
                compliance * self.t0_n * (g - 1.0),
            )
        };
        let (pull_slope, pull_intercept_m) = branch(g_pull);
        let (release_slope, release_intercept_m) = branch(g_release);
        Branches {
            pull_slope,
            pull_intercept_m,
            release_slope,
            release_intercept_m,
        }
    }
}

/// Mean tension along a fully sliding tendon over its distal tension, for
/// friction exponent `x = mu*Phi_eff`.
pub fn mean_tension_factor(x: f64, dir: Direction) -> f64 {
    if x < 1e-9 {
        return 1.0;
    }
    match dir {
        Direction::Pull => (x.exp() - 1.0) / x,
        Direction::Release => (1.0 - (-x).exp()) / x,
    }
}

impl Branches {
    /// Distal displacement on the pull and release branch for `chi_in_m`.
    pub fn outputs_m(&self, chi_in_m: f64) -> (f64, f64) {
        (
            (chi_in_m - self.pull_intercept_m) / self.pull_slope,
            (chi_in_m - self.release_intercept_m) / self.release_slope,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> CapstanModel {
        CapstanModel {
            mu: 0.131,
            penalty: LengthPenalty::default(),
            length_m: 1.0,
            ea_n: 2e3,
            t0_n: 2.0,
            k_distal_n_per_m: 1e3,
        }
    }

    #[test]
    fn transmission_is_exponential_in_angle() {
        let m = model();
        let phi = std::f64::consts::PI;
        let r = m.transmission_ratio(phi, Direction::Pull);
        assert!((r - (-0.131 * phi).exp()).abs() < 1e-12);
        let t_in = 10.0;
        let t_out = t_in * r;
        assert!((m.required_input_tension(t_out, phi, Direction::Pull) - t_in).abs() < 1e-9);
        assert!(
            (m.transmission_ratio(phi, Direction::Release) * r - 1.0).abs() < 1e-12,
            "pull and release are reciprocal"
        );
    }

    #[test]
    fn transmission_point_meets_pretension() {
        let m = model();
        let t_in = 5.0;
        let phi0 = m.transmission_point_rad(t_in, Direction::Pull);
        assert!((m.tension_at(t_in, phi0, Direction::Pull) - m.t0_n).abs() < 1e-9);
        let (lo, hi) = m.dead_zone_n(2.0);
        assert!(lo < m.t0_n && hi > m.t0_n);
        // At the edge of the dead zone the transmission point is at the end.
        assert!((m.transmission_point_rad(hi, Direction::Pull) - 2.0).abs() < 1e-9);
    }

    #[test]
    fn elongation_matches_numeric_integral() {
        let m = model();
        let phi_l = 2.5;
        let t_in = 6.0;
        let n = 20_000;
        let ds = m.length_m / n as f64;
        let integral: f64 = (0..n)
            .map(|i| {
                let phi = phi_l * (i as f64 + 0.5) / n as f64;
                (m.tension_at(t_in, phi, Direction::Pull) - m.t0_n).max(0.0) * ds
            })
            .sum();
        let expected = integral / m.ea_n;
        let got = m.elongation_m(t_in, phi_l, Direction::Pull);
        assert!(
            (got - expected).abs() < 1e-6 * expected.abs().max(1e-9),
            "{got} vs {expected}"
        );
    }

    #[test]
    fn sliding_input_inverts_the_branches() {
        let m = model();
        let phi = 2.0;
        let b = m.branches(phi);
        for chi_out in [1e-3, 4e-3, 7e-3] {
            let t_out = m.t0_n + m.k_distal_n_per_m * chi_out;
            let pull = m.sliding_input_m(chi_out, t_out, phi, Direction::Pull);
            let release = m.sliding_input_m(chi_out, t_out, phi, Direction::Release);
            let (o_pull, o_release) = (b.outputs_m(pull).0, b.outputs_m(release).1);
            assert!((o_pull - chi_out).abs() < 1e-12 && (o_release - chi_out).abs() < 1e-12);
            assert!(pull > release, "pulling needs more input than releasing");
        }
    }

    #[test]
    fn backlash_width_grows_with_angle_and_matches_branches() {
        let m = model();
        let mut last = 0.0;
        for deg in [45.0_f64, 90.0, 160.0, 180.0, 450.0] {
            let phi = deg.to_radians();
            let w = m.backlash_width_m(6.0, phi);
            assert!(w > last, "width must grow with Phi_L");
            last = w;
            // Branch gap in chi_in at T_out = 6 N equals the closed-form width.
            let b = m.branches(phi);
            let chi_out = (6.0 - m.t0_n) / m.k_distal_n_per_m;
            let gap = (b.pull_slope - b.release_slope) * chi_out
                + (b.pull_intercept_m - b.release_intercept_m);
            assert!((gap - w).abs() < 1e-12, "{gap} vs {w}");
        }
    }
}
