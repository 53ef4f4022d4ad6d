//! What the machine did besides the benchmark. On a virtual machine the
//! hypervisor takes CPU time for other guests ("steal"): a figure measured
//! while it took 40 % is not one of this software, and the reports say
//! how much was taken during each measurement.

/// The aggregate CPU counters of `/proc/stat`, in clock ticks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CpuTimes {
    total: u64,
    steal: u64,
}

impl CpuTimes {
    pub fn now() -> Self {
        std::fs::read_to_string("/proc/stat")
            .ok()
            .and_then(|s| Self::parse(&s))
            .unwrap_or_default()
    }

    /// The `cpu` line: user nice system idle iowait irq softirq steal ...
    fn parse(stat: &str) -> Option<Self> {
        let line = stat.lines().find(|l| l.starts_with("cpu "))?;
        let fields: Vec<u64> = line
            .split_whitespace()
            .skip(1)
            .map(|f| f.parse().ok())
            .collect::<Option<_>>()?;
        // guest and guest_nice (9th, 10th) are already inside user and nice.
        let total = fields.iter().take(8).sum();
        Some(Self {
            total,
            steal: *fields.get(7)?,
        })
    }

    /// The share of all CPU time the hypervisor took since `earlier`, %.
    pub fn steal_percent_since(&self, earlier: &Self) -> Option<f64> {
        let total = self.total.checked_sub(earlier.total)?;
        let steal = self.steal.checked_sub(earlier.steal)?;
        (total > 0).then(|| 100.0 * steal as f64 / total as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steal_is_its_share_of_all_cpu_time() {
        let a = CpuTimes::parse("cpu  100 0 50 800 0 0 0 50 0 0\ncpu0 1 2 3\n").unwrap();
        let b = CpuTimes::parse("cpu  200 0 100 1500 0 0 0 200 0 0\n").unwrap();
        assert_eq!(b.steal_percent_since(&a), Some(15.0));
        assert_eq!(a.steal_percent_since(&b), None);
        assert_eq!(CpuTimes::parse("nothing"), None);
        assert!(CpuTimes::now().total > 0);
    }
}
