//! The motor board's position servo driving one tendon reel.
//!
//! A second-order position loop (bandwidth set by `natural_hz`) on an
//! equivalent reel inertia, loaded by the tendon tension, with an optional
//! tension feed-forward that cancels the measured load. Commands outside
//! the reel's stroke are clamped: the rig's own hard stops.

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoParams {
    pub natural_hz: f64,
    pub damping: f64,
    /// Static stiffness of the position loop against a load.
    pub stiffness_n_per_m: f64,
    pub stroke_min_m: f64,
    pub stroke_max_m: f64,
}

impl Default for ServoParams {
    fn default() -> Self {
        Self {
            natural_hz: 15.0,
            damping: 0.8,
            stiffness_n_per_m: 2e4,
            stroke_min_m: -2e-3,
            stroke_max_m: 20e-3,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorServo {
    params: ServoParams,
    position_m: f64,
    velocity_m_per_s: f64,
}

impl MotorServo {
    pub fn new(params: ServoParams) -> Self {
        Self {
            params,
            position_m: 0.0,
            velocity_m_per_s: 0.0,
        }
    }

    pub fn position_m(&self) -> f64 {
        self.position_m
    }

    /// Advances by `dt_s` toward `setpoint_m`, with the tendon pulling back
    /// by `load_n - t0_n` (the load above pre-tension) and a feed-forward
    /// force `feedforward_n` (the expected load above pre-tension).
    pub fn step(&mut self, setpoint_m: f64, load_above_t0_n: f64, feedforward_n: f64, dt_s: f64) {
        let p = &self.params;
        let setpoint = setpoint_m.clamp(p.stroke_min_m, p.stroke_max_m);
        let wn = std::f64::consts::TAU * p.natural_hz;
        let mass = p.stiffness_n_per_m / (wn * wn);
        let force = p.stiffness_n_per_m * (setpoint - self.position_m)
            - 2.0 * p.damping * wn * mass * self.velocity_m_per_s
            + feedforward_n
            - load_above_t0_n;
        // Semi-implicit Euler: stable for wn*dt well below 2.
        self.velocity_m_per_s += force / mass * dt_s;
        self.position_m =
            (self.position_m + self.velocity_m_per_s * dt_s).clamp(p.stroke_min_m, p.stroke_max_m);
        if self.position_m == p.stroke_min_m || self.position_m == p.stroke_max_m {
            self.velocity_m_per_s = 0.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settles_on_setpoint_without_load() {
        let mut m = MotorServo::new(ServoParams::default());
        for _ in 0..1000 {
            m.step(5e-3, 0.0, 0.0, 1e-3);
        }
        assert!((m.position_m() - 5e-3).abs() < 1e-7);
    }

    #[test]
    fn load_deflects_and_feedforward_cancels() {
        let p = ServoParams::default();
        let mut m = MotorServo::new(p);
        let mut ff = MotorServo::new(p);
        for _ in 0..2000 {
            m.step(5e-3, 4.0, 0.0, 1e-3);
            ff.step(5e-3, 4.0, 4.0, 1e-3);
        }
        assert!((m.position_m() - (5e-3 - 4.0 / p.stiffness_n_per_m)).abs() < 1e-7);
        assert!((ff.position_m() - 5e-3).abs() < 1e-7);
    }

    #[test]
    fn stroke_is_clamped() {
        let mut m = MotorServo::new(ServoParams::default());
        for _ in 0..2000 {
            m.step(1.0, 0.0, 0.0, 1e-3);
        }
        assert_eq!(m.position_m(), ServoParams::default().stroke_max_m);
    }
}
