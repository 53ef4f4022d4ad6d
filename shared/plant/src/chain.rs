//! Quasi-static stick-slip chain: the physics of one tendon in its sheath.
//!
//! `N` lumped nodes along the sheath (node 0 is the proximal end, driven by
//! the motor; node `N` is the distal end, loaded by the bending section).
//! Every interior node carries a Maxwell-slip friction element whose capacity
//! follows the local wrap angle and tension, so the exponential tension
//! profile, the dead zone and the backlash emerge from the physics rather
//! than from the controllers' models. Each step assembles a tridiagonal
//! system, solves it with the Thomas algorithm and flips nodes between stick
//! and slip until consistent: rate independent, unconditionally stable, O(N).

/// Physical parameters of one tendon-sheath chain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainParams {
    pub nodes: usize,
    pub length_m: f64,
    pub mu: f64,
    pub ea_n: f64,
    pub t0_n: f64,
    /// Stiffness of the bending section seen at the distal end.
    pub k_distal_n_per_m: f64,
    /// Pre-sliding stiffness of one friction element.
    pub k_contact_n_per_m: f64,
    /// Friction per metre of straight sheath (tools, tube contact).
    pub f0_n_per_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Contact {
    Stick,
    Slip(i8),
}

/// State of the chain; `u[i]` is the displacement of node `i` (+ = pulled).
#[derive(Debug, Clone)]
pub struct SheathChain {
    params: ChainParams,
    u: Vec<f64>,
    anchor: Vec<f64>,
    contact: Vec<Contact>,
    // Scratch for the tridiagonal solve, kept to avoid allocating per step.
    diag: Vec<f64>,
    rhs: Vec<f64>,
    c_prime: Vec<f64>,
    trial: Vec<f64>,
    capacity: Vec<f64>,
}

/// Maximum stick/slip sweeps per step; consistency is usually reached in 2-6.
const MAX_SWEEPS: usize = 24;

impl SheathChain {
    /// A chain at rest with uniform tension `T0`.
    pub fn new(params: ChainParams) -> Self {
        let n = params.nodes.max(2);
        let params = ChainParams { nodes: n, ..params };
        Self {
            params,
            u: vec![0.0; n + 1],
            anchor: vec![0.0; n + 1],
            contact: vec![Contact::Stick; n + 1],
            diag: vec![0.0; n + 1],
            rhs: vec![0.0; n + 1],
            c_prime: vec![0.0; n + 1],
            trial: vec![0.0; n + 1],
            capacity: vec![0.0; n + 1],
        }
    }

    pub fn params(&self) -> &ChainParams {
        &self.params
    }

    fn k_element(&self) -> f64 {
        self.params.ea_n * self.params.nodes as f64 / self.params.length_m
    }

    /// Tension of element `e` (between nodes `e-1` and `e`), `e` in `1..=N`.
    pub fn element_tension_n(&self, e: usize) -> f64 {
        (self.params.t0_n + self.k_element() * (self.u[e - 1] - self.u[e])).max(0.0)
    }

    pub fn chi_in_m(&self) -> f64 {
        self.u[0]
    }

    pub fn chi_out_m(&self) -> f64 {
        self.u[self.params.nodes]
    }

    /// Proximal tension, what the motor feels.
    pub fn t_in_n(&self) -> f64 {
        self.element_tension_n(1)
    }

    /// Distal tension, what the bending section feels.
    pub fn t_out_n(&self) -> f64 {
        self.params.t0_n + self.params.k_distal_n_per_m * self.chi_out_m()
    }

    /// Moves the proximal end to `chi_in_m` with the sheath's wrap angle per
    /// interior node given by `dphi_rad(i)` (`i` in `1..N`).
    pub fn step(&mut self, chi_in_m: f64, dphi_rad: impl Fn(usize) -> f64) {
        let n = self.params.nodes;
        self.u[0] = chi_in_m;
        self.trial.copy_from_slice(&self.u);
        for _ in 0..MAX_SWEEPS {
            self.update_capacity(&dphi_rad);
            self.solve();
            if !self.flip_contacts() {
                break;
            }
        }
        for i in 1..n {
            if let Contact::Slip(s) = self.contact[i] {
                self.anchor[i] =
                    self.trial[i] - f64::from(s) * self.capacity[i] / self.params.k_contact_n_per_m;
            }
        }
        self.u.copy_from_slice(&self.trial);
    }

    fn update_capacity(&mut self, dphi_rad: &impl Fn(usize) -> f64) {
        let n = self.params.nodes;
        let k = self.k_element();
        let ds = self.params.length_m / n as f64;
        let t = |e: usize, u: &[f64]| (self.params.t0_n + k * (u[e - 1] - u[e])).max(0.0);
        for i in 1..n {
            let mean_tension = 0.5 * (t(i, &self.trial) + t(i + 1, &self.trial));
            self.capacity[i] =
                self.params.mu * dphi_rad(i).abs() * mean_tension + self.params.f0_n_per_m * ds;
        }
    }

    /// Assembles and solves the tridiagonal equilibrium for the current
    /// contact states (Thomas algorithm; off-diagonals are all `k`).
    fn solve(&mut self) {
        let n = self.params.nodes;
        let k = self.k_element();
        let kc = self.params.k_contact_n_per_m;
        for i in 1..n {
            match self.contact[i] {
                Contact::Stick => {
                    self.diag[i] = -(2.0 * k + kc);
                    self.rhs[i] = -kc * self.anchor[i];
                }
                Contact::Slip(s) => {
                    self.diag[i] = -2.0 * k;
                    self.rhs[i] = f64::from(s) * self.capacity[i];
                }
            }
        }
        self.diag[n] = -(k + self.params.k_distal_n_per_m);
        self.rhs[n] = 0.0;
        self.rhs[1] -= k * self.u[0];
        // Forward sweep.
        self.c_prime[1] = k / self.diag[1];
        self.trial[1] = self.rhs[1] / self.diag[1];
        for i in 2..=n {
            let m = self.diag[i] - k * self.c_prime[i - 1];
            self.c_prime[i] = k / m;
            self.trial[i] = (self.rhs[i] - k * self.trial[i - 1]) / m;
        }
        // Back substitution.
        for i in (1..n).rev() {
            self.trial[i] -= self.c_prime[i] * self.trial[i + 1];
        }
        self.trial[0] = self.u[0];
    }

    /// Sticks nodes whose slip would reverse, slips nodes whose friction
    /// exceeds capacity. Returns whether anything changed.
    fn flip_contacts(&mut self) -> bool {
        let kc = self.params.k_contact_n_per_m;
        let mut changed = false;
        for i in 1..self.params.nodes {
            let next = match self.contact[i] {
                Contact::Stick => {
                    let f = kc * (self.trial[i] - self.anchor[i]);
                    if f.abs() > self.capacity[i] * (1.0 + 1e-9) {
                        Contact::Slip(if f > 0.0 { 1 } else { -1 })
                    } else {
                        Contact::Stick
                    }
                }
                Contact::Slip(s) => {
                    let new_anchor = self.trial[i] - f64::from(s) * self.capacity[i] / kc;
                    if f64::from(s) * (new_anchor - self.anchor[i]) < 0.0 {
                        Contact::Stick
                    } else {
                        Contact::Slip(s)
                    }
                }
            };
            changed |= next != self.contact[i];
            self.contact[i] = next;
        }
        changed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> ChainParams {
        ChainParams {
            nodes: 50,
            length_m: 1.0,
            mu: 0.131,
            ea_n: 2e3,
            t0_n: 2.0,
            k_distal_n_per_m: 1e3,
            k_contact_n_per_m: 1e5,
            f0_n_per_m: 0.0,
        }
    }

    fn uniform(phi_l: f64, n: usize) -> impl Fn(usize) -> f64 {
        move |_| phi_l / (n - 1) as f64
    }

    #[test]
    fn reproduces_capstan_transmission_within_one_percent() {
        for deg in [45.0_f64, 90.0, 180.0, 450.0] {
            let phi = deg.to_radians();
            let mut c = SheathChain::new(params());
            for k in 1..=4000 {
                c.step(k as f64 * 5e-6, uniform(phi, 50));
            }
            let ratio = c.t_out_n() / c.t_in_n();
            let expected = (-0.131 * phi).exp();
            assert!(
                (ratio / expected - 1.0).abs() < 0.01,
                "{deg} deg: {ratio} vs {expected}"
            );
        }
    }

    #[test]
    fn distal_end_stays_in_dead_zone_after_reversal() {
        let phi = 160.0_f64.to_radians();
        let mut c = SheathChain::new(params());
        for k in 1..=2000 {
            c.step(k as f64 * 5e-6, uniform(phi, 50));
        }
        let out_at_top = c.chi_out_m();
        // Release a little: the distal end must not follow at once.
        for k in 1..=40 {
            c.step(10e-3 - k as f64 * 5e-6, uniform(phi, 50));
        }
        assert!(
            (c.chi_out_m() - out_at_top).abs() < 2e-5,
            "moved {}",
            c.chi_out_m() - out_at_top
        );
    }

    #[test]
    fn lost_motion_grows_with_angle() {
        let lost = |deg: f64| {
            let phi = deg.to_radians();
            let mut c = SheathChain::new(params());
            for k in 1..=2000 {
                c.step(k as f64 * 5e-6, uniform(phi, 50));
            }
            let top = c.chi_out_m();
            let mut k = 0;
            while c.chi_out_m() > top - 1e-6 && k < 20_000 {
                k += 1;
                c.step(10e-3 - k as f64 * 1e-6, uniform(phi, 50));
            }
            k as f64 * 1e-6
        };
        let (a, b, c) = (lost(45.0), lost(160.0), lost(450.0));
        assert!(a < b && b < c, "{a} {b} {c}");
        assert!(b > 0.5e-3 && b < 3e-3, "lost motion at 160 deg {b}");
    }

    #[test]
    fn straight_frictionless_chain_is_a_spring_series() {
        let mut c = SheathChain::new(ChainParams {
            mu: 0.0,
            ..params()
        });
        c.step(5e-3, |_| 0.0);
        // Series of EA/L and k_L.
        let expected = 5e-3 * 2e3 / (2e3 + 1e3);
        assert!((c.chi_out_m() - expected).abs() < 1e-9);
    }
}
