//! Distribution summaries for the benchmarks: what a latency or jitter
//! figure is reported as.

use serde::Serialize;

/// p50, p99, p99.9 and the max of a set of samples, in nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    pub samples: usize,
    pub p50_ns: u64,
    pub p99_ns: u64,
    pub p999_ns: u64,
    pub max_ns: u64,
    pub mean_ns: f64,
}

impl Summary {
    /// `None` for no samples: a figure that was not measured is not 0.
    pub fn of(mut ns: Vec<u64>) -> Option<Self> {
        if ns.is_empty() {
            return None;
        }
        ns.sort_unstable();
        let at = |q: f64| ns[((q * ns.len() as f64).ceil() as usize).clamp(1, ns.len()) - 1];
        Some(Self {
            samples: ns.len(),
            p50_ns: at(0.50),
            p99_ns: at(0.99),
            p999_ns: at(0.999),
            max_ns: ns[ns.len() - 1],
            mean_ns: ns.iter().map(|&x| x as f64).sum::<f64>() / ns.len() as f64,
        })
    }

    /// One line for the terminal, in microseconds.
    pub fn line(&self) -> String {
        let us = |ns: u64| ns as f64 * 1e-3;
        format!(
            "p50 {:8.2} us  p99 {:8.2} us  p99.9 {:8.2} us  max {:9.2} us  ({} samples)",
            us(self.p50_ns),
            us(self.p99_ns),
            us(self.p999_ns),
            us(self.max_ns),
            self.samples
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank() {
        let s = Summary::of((1..=1000).collect()).unwrap();
        assert_eq!(
            (s.p50_ns, s.p99_ns, s.p999_ns, s.max_ns),
            (500, 990, 999, 1000)
        );
        assert_eq!(s.samples, 1000);
        assert!((s.mean_ns - 500.5).abs() < 1e-9);
        let one = Summary::of(vec![7]).unwrap();
        assert_eq!((one.p50_ns, one.p999_ns, one.max_ns), (7, 7, 7));
        assert_eq!(Summary::of(vec![]), None);
    }
}
