//! The paper's filters: second order `F(s) = 1/(1 + s*Tf + (s*Tf)^2/2)`,
//! discretised by Tustin. Used as the process-output filter `Fp` and the
//! load-disturbance filter `Fd`.

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SecondOrderFilter {
    b: [f64; 3],
    a: [f64; 2],
    x: [f64; 2],
    y: [f64; 2],
}

impl SecondOrderFilter {
    /// A filter with time constant `tf_s` at sample period `dt_s`; `tf_s <= 0`
    /// passes the input through.
    pub fn new(tf_s: f64, dt_s: f64) -> Self {
        if tf_s.is_nan() || tf_s <= 0.0 {
            return Self {
                b: [1.0, 0.0, 0.0],
                a: [0.0, 0.0],
                x: [0.0; 2],
                y: [0.0; 2],
            };
        }
        // s = K (1 - q^-1)/(1 + q^-1), K = 2/dt.
        let k = 2.0 / dt_s;
        let (c1, c2) = (tf_s * k, 0.5 * (tf_s * k).powi(2));
        let a0 = 1.0 + c1 + c2;
        Self {
            b: [1.0 / a0, 2.0 / a0, 1.0 / a0],
            a: [(2.0 - 2.0 * c2) / a0, (1.0 - c1 + c2) / a0],
            x: [0.0; 2],
            y: [0.0; 2],
        }
    }

    /// Sets the state as if the input had been `value` forever.
    pub fn reset(&mut self, value: f64) {
        self.x = [value; 2];
        self.y = [value; 2];
    }

    pub fn step(&mut self, input: f64) -> f64 {
        let y = self.b[0] * input + self.b[1] * self.x[0] + self.b[2] * self.x[1]
            - self.a[0] * self.y[0]
            - self.a[1] * self.y[1];
        self.x = [input, self.x[0]];
        self.y = [y, self.y[0]];
        y
    }

    pub fn output(&self) -> f64 {
        self.y[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_dc_gain_and_attenuates_high_frequency() {
        let dt = 1e-3;
        let mut f = SecondOrderFilter::new(0.01, dt);
        let mut y = 0.0;
        for _ in 0..1000 {
            y = f.step(1.0);
        }
        assert!((y - 1.0).abs() < 1e-9);
        let mut g = SecondOrderFilter::new(0.01, dt);
        let peak = (0..2000)
            .map(|k| g.step((std::f64::consts::TAU * 200.0 * k as f64 * dt).sin()))
            .skip(1000)
            .fold(0.0_f64, |m, v| m.max(v.abs()));
        // |F(j w)| at w*Tf = 12.6 is about 2/(w Tf)^2 = 0.013.
        assert!(peak < 0.03, "{peak}");
    }

    #[test]
    fn zero_time_constant_passes_through() {
        let mut f = SecondOrderFilter::new(0.0, 1e-3);
        assert_eq!(f.step(3.5), 3.5);
    }
}
