//! The reference at a cycle's own time. A cycle happens when the board
//! sampled its frame, which can be tens of milliseconds before the
//! controller runs it (`motor-io` read the frame late, the machine
//! stalled); by then the newest reference sample is that much newer. The
//! last samples are kept so the cycle interpolates at its own time,
//! rather than carrying the newest one far back, which would turn each
//! late frame into a jump through the schemes' rate terms.

use control::Reference;

/// Samples kept: 64 ms at 1 kHz, longer than any late read the lease's
/// hold timeout would let pass.
const KEPT: usize = 64;
/// Extrapolate no further ahead than this: a stale reference is held.
const MAX_AHEAD_S: f64 = 0.02;
/// Nor further back than this before the oldest kept sample.
const MAX_BEHIND_S: f64 = 0.005;

#[derive(Debug, Clone)]
pub struct ReferenceHistory {
    /// Oldest first, in a ring: `samples[(start + k) % KEPT]`.
    samples: [msgs::Reference; KEPT],
    start: usize,
    len: usize,
}

impl Default for ReferenceHistory {
    fn default() -> Self {
        Self {
            samples: [msgs::Reference::default(); KEPT],
            start: 0,
            len: 0,
        }
    }
}

impl ReferenceHistory {
    /// Keeps `r` if it is newer than the newest kept sample.
    pub fn push(&mut self, r: msgs::Reference) {
        if self
            .newest()
            .is_some_and(|n| r.header.sample_time_ns <= n.header.sample_time_ns)
        {
            return;
        }
        if self.len == KEPT {
            self.start = (self.start + 1) % KEPT;
            self.len -= 1;
        }
        self.samples[(self.start + self.len) % KEPT] = r;
        self.len += 1;
    }

    fn get(&self, k: usize) -> &msgs::Reference {
        &self.samples[(self.start + k) % KEPT]
    }

    fn newest(&self) -> Option<&msgs::Reference> {
        self.len.checked_sub(1).map(|k| self.get(k))
    }

    /// The reference at `t_ns`: interpolated between the samples on
    /// either side (so it is monotonic wherever the reference is, which a
    /// sample carried along its rate is not near a reversal, and the
    /// feedforward inverse turns such a wiggle into a jump across its
    /// gap); past the newest, carried along its rate; none before the
    /// first sample.
    pub fn at(&self, t_ns: u64) -> Option<Reference> {
        Some(match self.around(t_ns)? {
            (a, Some(b)) => interpolated(a, b, t_ns),
            (r, None) => carried(r, t_ns),
        })
    }

    /// When the operator input that the reference at `t_ns` follows
    /// arrived (0: none): the newest sample [`ReferenceHistory::at`] reads.
    pub fn input_ns_at(&self, t_ns: u64) -> u64 {
        self.around(t_ns)
            .map_or(0, |(a, b)| b.unwrap_or(a).input_ns)
    }

    /// The samples read at `t_ns`: the newest at or before it and the
    /// next, if kept; the oldest alone before it.
    fn around(&self, t_ns: u64) -> Option<(&msgs::Reference, Option<&msgs::Reference>)> {
        let k = (0..self.len)
            .rev()
            .find(|&k| self.get(k).header.sample_time_ns <= t_ns);
        match k {
            Some(k) if k + 1 < self.len => Some((self.get(k), Some(self.get(k + 1)))),
            Some(k) => Some((self.get(k), None)),
            None => (self.len > 0).then(|| (self.get(0), None)),
        }
    }
}

/// Between `a` and `b`, linearly at `t_ns`.
fn interpolated(a: &msgs::Reference, b: &msgs::Reference, t_ns: u64) -> Reference {
    let span = (b.header.sample_time_ns - a.header.sample_time_ns) as f64;
    let w = (t_ns - a.header.sample_time_ns) as f64 / span;
    let mix = |x: [f64; 2], y: [f64; 2]| [0, 1].map(|d| x[d] + w * (y[d] - x[d]));
    Reference {
        chi_ref_m: mix(a.chi_ref_m, b.chi_ref_m),
        chi_ref_rate_m_per_s: mix(a.chi_ref_rate_m_per_s, b.chi_ref_rate_m_per_s),
    }
}

/// `r` carried along its rate to `t_ns`, within the bounds.
fn carried(r: &msgs::Reference, t_ns: u64) -> Reference {
    let ahead_s = ((i128::from(t_ns) - i128::from(r.header.sample_time_ns)) as f64 * 1e-9)
        .clamp(-MAX_BEHIND_S, MAX_AHEAD_S);
    Reference {
        chi_ref_m: [0, 1].map(|d| r.chi_ref_m[d] + r.chi_ref_rate_m_per_s[d] * ahead_s),
        chi_ref_rate_m_per_s: r.chi_ref_rate_m_per_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ramp at 3 mm/s on DOF 1 sampled at `t_ns`.
    fn ramp(t_ns: u64) -> msgs::Reference {
        let t_s = t_ns as f64 * 1e-9;
        msgs::Reference {
            header: msgs::Header {
                seq: 0,
                sample_time_ns: t_ns,
            },
            chi_ref_m: [3e-3 * t_s, 0.0],
            chi_ref_rate_m_per_s: [3e-3, 0.0],
            run_epoch_ns: 0,
            input_ns: t_ns / 2,
            leader_id: 0,
        }
    }

    #[test]
    fn a_cycle_read_late_takes_the_reference_at_its_own_time() {
        let mut h = ReferenceHistory::default();
        for k in 0..100u64 {
            h.push(ramp(1_000_000_000 + k * 1_000_000));
        }
        // The newest sample is at 1.099 s; a frame the board sampled at
        // 1.0625 s and motor-io read 36 ms late.
        let got = h.at(1_062_500_000).unwrap().chi_ref_m[0];
        assert!((got - 3e-3 * 1.0625).abs() < 1e-12, "{got}");
        // It follows the input of the sample after: the newest it reads.
        assert_eq!(h.input_ns_at(1_062_500_000), 1_063_000_000 / 2);
        assert_eq!(h.input_ns_at(2_000_000_000), 1_099_000_000 / 2);
        assert_eq!(ReferenceHistory::default().input_ns_at(5), 0);
    }

    #[test]
    fn near_a_reversal_the_cycles_see_a_monotonic_reference() {
        // A parabola turning at 1.05 s, sampled at 1 kHz with jitter.
        let sample = |t_ns: u64| {
            let t_s = t_ns as f64 * 1e-9 - 1.05;
            msgs::Reference {
                header: msgs::Header {
                    seq: 0,
                    sample_time_ns: t_ns,
                },
                chi_ref_m: [-2.0 * t_s * t_s, 0.0],
                chi_ref_rate_m_per_s: [-4.0 * t_s, 0.0],
                run_epoch_ns: 0,
                input_ns: 0,
                leader_id: 0,
            }
        };
        let mut h = ReferenceHistory::default();
        for k in 0..100u64 {
            h.push(sample(
                1_000_000_000 + k * 1_000_000 + (k * 7919 % 700) * 1000,
            ));
        }
        let values: Vec<f64> = (0..400u64)
            .map(|k| h.at(1_010_000_000 + k * 200_000).unwrap().chi_ref_m[0])
            .collect();
        let turn = values
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap()
            .0;
        assert!(values[..=turn].windows(2).all(|w| w[1] >= w[0]), "rising");
        assert!(values[turn..].windows(2).all(|w| w[1] <= w[0]), "falling");
    }

    #[test]
    fn ahead_of_the_newest_it_extrapolates_then_holds_and_keeps_only_newer_samples() {
        let mut h = ReferenceHistory::default();
        assert!(h.at(5).is_none());
        h.push(ramp(1_000_000_000));
        h.push(ramp(999_000_000)); // older: ignored
        let at = |t_ns: u64| h.at(t_ns).unwrap().chi_ref_m[0];
        assert!((at(1_010_000_000) - 3e-3 * 1.010).abs() < 1e-12);
        assert!((at(1_500_000_000) - 3e-3 * 1.020).abs() < 1e-12, "held");
        // Before the oldest kept sample: carried back at most 5 ms.
        assert!((at(900_000_000) - 3e-3 * 0.995).abs() < 1e-12);
    }
}
