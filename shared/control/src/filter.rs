//! The paper's filters: second order `F(s) = 1/(1 + s*Tf + (s*Tf)^2/2)`,
//! discretised by Tustin over each step's own length. Used as the
//! process-output filter `Fp` and the load-disturbance filter `Fd`.
//!
//! Each step says how long it was: a live cycle may run late (the board's
//! clock says by how much), and a filter discretised once at the nominal
//! period would stretch its time constant with the cycle, and the loop it
//! sits in would oscillate.

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SecondOrderFilter {
    /// `2/Tf^2` and `2/Tf`: `y'' = a (u - y) - b y'`; `None` passes through.
    coefficients: Option<(f64, f64)>,
    /// Output and its rate.
    y: f64,
    rate: f64,
    last_input: f64,
}

impl SecondOrderFilter {
    /// A filter with time constant `tf_s`; `tf_s <= 0` (or NaN) passes the
    /// input through.
    pub fn new(tf_s: f64) -> Self {
        let coefficients = (tf_s > 0.0).then(|| (2.0 / (tf_s * tf_s), 2.0 / tf_s));
        Self {
            coefficients,
            y: 0.0,
            rate: 0.0,
            last_input: 0.0,
        }
    }

    /// Sets the state as if the input had been `value` forever.
    pub fn reset(&mut self, value: f64) {
        self.y = value;
        self.rate = 0.0;
        self.last_input = value;
    }

    /// The output after `dt_s` more of `input` (trapezoidal in the input,
    /// so at a constant `dt_s` this is the transfer function's Tustin
    /// recursion); a `dt_s` that is not positive and finite holds the state.
    pub fn step(&mut self, input: f64, dt_s: f64) -> f64 {
        let Some((a, b)) = self.coefficients else {
            self.y = input;
            return input;
        };
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return self.y;
        }
        // v' = (I - A h/2)^-1 ((I + A h/2) v + B h/2 (u_prev + u)),
        // A = [[0, 1], [-a, -b]], B = [0, a].
        let h = 0.5 * dt_s;
        let (y, r) = (self.y, self.rate);
        let n0 = y + h * r;
        let n1 = -a * h * y + (1.0 - b * h) * r + a * h * (self.last_input + input);
        let det = 1.0 + b * h + a * h * h;
        self.y = ((1.0 + b * h) * n0 + h * n1) / det;
        self.rate = (-a * h * n0 + n1) / det;
        self.last_input = input;
        self.y
    }

    pub fn output(&self) -> f64 {
        self.y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_dc_gain_and_attenuates_high_frequency() {
        let dt = 1e-3;
        let mut f = SecondOrderFilter::new(0.01);
        let mut y = 0.0;
        for _ in 0..1000 {
            y = f.step(1.0, dt);
        }
        assert!((y - 1.0).abs() < 1e-9);
        let mut g = SecondOrderFilter::new(0.01);
        let peak = (0..2000)
            .map(|k| g.step((std::f64::consts::TAU * 200.0 * k as f64 * dt).sin(), dt))
            .skip(1000)
            .fold(0.0_f64, |m, v| m.max(v.abs()));
        // |F(j w)| at w*Tf = 12.6 is about 2/(w Tf)^2 = 0.013.
        assert!(peak < 0.03, "{peak}");
    }

    /// At a constant step it is the transfer function's Tustin recursion
    /// (`s = K (1 - q^-1)/(1 + q^-1)`, `K = 2/dt`).
    #[test]
    fn at_a_constant_step_it_is_the_tustin_recursion() {
        let (tf, dt) = (0.03_f64, 1e-3);
        let k = 2.0 / dt;
        let (c1, c2) = (tf * k, 0.5 * (tf * k).powi(2));
        let a0 = 1.0 + c1 + c2;
        let (b, a) = (
            [1.0, 2.0, 1.0].map(|v| v / a0),
            [(2.0 - 2.0 * c2) / a0, (1.0 - c1 + c2) / a0],
        );
        let (mut x, mut yh) = ([0.0; 2], [0.0; 2]);
        let mut f = SecondOrderFilter::new(tf);
        for k in 0..2000 {
            let u = (k as f64 * 0.013).sin() + if k > 500 { 1.0 } else { 0.0 };
            let want = b[0] * u + b[1] * x[0] + b[2] * x[1] - a[0] * yh[0] - a[1] * yh[1];
            (x, yh) = ([u, x[0]], [want, yh[0]]);
            let got = f.step(u, dt);
            assert!((got - want).abs() < 1e-12, "step {k}: {got} vs {want}");
        }
    }

    /// The time constant is the filter's, not the cycle's: a 3 Hz sine
    /// filtered every 4 ms follows the one filtered every 1 ms (at the old
    /// fixed 1 ms discretisation it lagged as a 120 ms filter would).
    #[test]
    fn a_slower_cycle_keeps_the_time_constant() {
        let tf = 0.03;
        let u = |t: f64| (std::f64::consts::TAU * 3.0 * t).sin();
        let (mut fast, mut slow) = (SecondOrderFilter::new(tf), SecondOrderFilter::new(tf));
        for k in 1..=1000 {
            let t = k as f64 * 1e-3;
            let y_fast = fast.step(u(t), 1e-3);
            if k % 4 == 0 {
                let y_slow = slow.step(u(t), 4e-3);
                if t > 0.1 {
                    assert!(
                        (y_slow - y_fast).abs() < 0.01,
                        "at {t} s: {y_slow} vs {y_fast}"
                    );
                }
            }
        }
        // The step response 1 - e^-x (cos x + sin x), x = t/Tf, at 2 Tf
        // (the first step's trapezoid costs it half a step).
        let mut f = SecondOrderFilter::new(tf);
        let y = (0..15).fold(0.0, |_, _| f.step(1.0, 4e-3));
        let want = 1.0 - (-2.0_f64).exp() * (2.0_f64.cos() + 2.0_f64.sin());
        assert!((y - want).abs() < 0.03, "{y} vs {want}");
    }

    #[test]
    fn zero_time_constant_passes_through() {
        let mut f = SecondOrderFilter::new(0.0);
        assert_eq!(f.step(3.5, 1e-3), 3.5);
    }

    #[test]
    fn a_step_of_no_time_holds_the_output() {
        let mut f = SecondOrderFilter::new(0.01);
        f.reset(2.0);
        assert_eq!(f.step(10.0, 0.0), 2.0);
        assert_eq!(f.step(10.0, f64::NAN), 2.0);
    }
}
