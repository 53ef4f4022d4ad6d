//! The simplified Dahl friction model, `dF/dt = sigma0*(dchi/dt - |dchi/dt|*F/Fc)`,
//! with its Coulomb level supplied by the capstan model: for a TSS
//! `Fc = T_in * (1 - exp(-mu*Phi_eff))`, the friction the sheath can hold.

use crate::capstan::{CapstanModel, Direction};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dahl {
    /// Asperity stiffness.
    pub sigma0_n_per_m: f64,
    /// Coulomb friction level.
    pub fc_n: f64,
    force_n: f64,
}

impl Dahl {
    pub fn new(sigma0_n_per_m: f64, fc_n: f64) -> Self {
        Self {
            sigma0_n_per_m,
            fc_n,
            force_n: 0.0,
        }
    }

    /// Coulomb level of a TSS from the discrete static model.
    pub fn coulomb_from_capstan(model: &CapstanModel, t_in_n: f64, phi_l_rad: f64) -> f64 {
        t_in_n * (1.0 - model.transmission_ratio(phi_l_rad, Direction::Pull))
    }

    pub fn force_n(&self) -> f64 {
        self.force_n
    }

    /// Updates the Coulomb level (e.g. after a configuration change).
    pub fn set_coulomb(&mut self, fc_n: f64) {
        self.fc_n = fc_n.max(1e-9);
    }

    /// Advances by a displacement increment (exact over a monotone increment)
    /// and returns `S_out = F`.
    pub fn step(&mut self, d_chi_m: f64) -> f64 {
        if d_chi_m != 0.0 {
            let f_ss = self.fc_n * d_chi_m.signum();
            let decay = (-self.sigma0_n_per_m * d_chi_m.abs() / self.fc_n).exp();
            self.force_n = f_ss + (self.force_n - f_ss) * decay;
        }
        self.force_n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturates_at_coulomb_and_starts_with_asperity_stiffness() {
        let mut d = Dahl::new(1e5, 2.0);
        let f = d.step(1e-8);
        assert!((f / 1e-8 / 1e5 - 1.0).abs() < 1e-3, "initial slope sigma0");
        for _ in 0..1000 {
            d.step(1e-5);
        }
        assert!((d.force_n() - 2.0).abs() < 1e-9);
        for _ in 0..1000 {
            d.step(-1e-5);
        }
        assert!((d.force_n() + 2.0).abs() < 1e-9);
    }

    #[test]
    fn coulomb_level_from_capstan_grows_with_angle() {
        let m = CapstanModel {
            mu: 0.131,
            penalty: Default::default(),
            length_m: 1.0,
            ea_n: 2e3,
            t0_n: 2.0,
            k_distal_n_per_m: 1e3,
        };
        let a = Dahl::coulomb_from_capstan(&m, 10.0, 1.0);
        let b = Dahl::coulomb_from_capstan(&m, 10.0, 3.0);
        assert!(b > a && a > 0.0);
        assert!((a - 10.0 * (1.0 - (-0.131_f64).exp())).abs() < 1e-12);
    }
}
