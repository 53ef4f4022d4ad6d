//! A minimal configuration-change monitor on the measured `Phi_L`, so the
//! mixed scheme can react at once. It averages a few ADS samples (noise) and
//! reports when the average leaves the last seeded value by more than a
//! threshold far above the averaged noise.

/// Samples averaged.
const WINDOW: usize = 4;

#[derive(Debug, Clone, Copy)]
pub struct PhiMonitor {
    threshold_rad: f64,
    window: [f64; WINDOW],
    filled: usize,
    next: usize,
    seeded_rad: Option<f64>,
}

/// A re-seed request: the configuration moved from `from_rad` to `to_rad`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moved {
    pub from_rad: Option<f64>,
    pub to_rad: f64,
}

impl PhiMonitor {
    pub fn new(threshold_rad: f64) -> Self {
        Self {
            threshold_rad,
            window: [0.0; WINDOW],
            filled: 0,
            next: 0,
            seeded_rad: None,
        }
    }

    pub fn update(&mut self, phi_l_rad: f64) -> Option<Moved> {
        if !phi_l_rad.is_finite() {
            return None;
        }
        self.window[self.next] = phi_l_rad;
        self.next = (self.next + 1) % WINDOW;
        self.filled = (self.filled + 1).min(WINDOW);
        if self.filled < WINDOW {
            return None;
        }
        let mean = self.window.iter().sum::<f64>() / WINDOW as f64;
        match self.seeded_rad {
            Some(s) if (mean - s).abs() <= self.threshold_rad => None,
            from_rad => {
                self.seeded_rad = Some(mean);
                Some(Moved {
                    from_rad,
                    to_rad: mean,
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reports_first_value_then_only_real_moves() {
        let mut m = PhiMonitor::new(5f64.to_radians());
        let events: Vec<_> = (0..40)
            .filter_map(|k| {
                let wobble: f64 = if k % 2 == 0 { 1.0 } else { -1.0 };
                let deg = if k < 20 { 160.0 } else { 90.0 };
                m.update((deg + wobble).to_radians())
            })
            .collect();
        assert!(events[0].from_rad.is_none());
        assert!(events.len() >= 2, "must see the change");
        assert!((events.last().unwrap().to_rad.to_degrees() - 90.0).abs() < 1.0);
        assert!(events.iter().skip(1).all(|e| e.from_rad.is_some()));
    }
}
