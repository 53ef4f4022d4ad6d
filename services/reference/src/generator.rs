//! The reference generator's core: the run's time in, the reference out;
//! between two runs, back to the trajectory's start.

use std::time::Duration;

/// Where the reference comes from.
pub enum Source {
    Random([control::reference::RandomSmoothReference; 2]),
    Csv(control::reference::CsvTrajectory),
}

impl Source {
    fn at(&self, t_s: f64) -> [(f64, f64); 2] {
        match self {
            Self::Random(refs) => refs.each_ref().map(|r| r.at(t_s)),
            Self::Csv(trajectory) => trajectory.at(t_s),
        }
    }
}

/// The reference's rate.
pub const PERIOD: Duration = Duration::from_millis(1);
/// How long the reference takes back to its start between two runs: about
/// the trajectory's own slowest segment, well within its rates.
const RETURN_S: f64 = 1.5;

/// The way back to the trajectory's start before a run that follows
/// another: from where the last run left the reference, at rest at both ends.
#[derive(Debug, Clone, Copy)]
struct Return {
    from_m: [f64; 2],
    start_ns: u64,
    duration_s: f64,
}

/// The reference at `now_ns` of the run that starts at `epoch_ns`.
fn reference_at(
    source: &Source,
    back: Option<Return>,
    epoch_ns: u64,
    now_ns: u64,
) -> [(f64, f64); 2] {
    let t = node::scenario_time_s(epoch_ns, now_ns);
    match back {
        Some(b) if t < 0.0 => {
            let elapsed_s = node::scenario_time_s(b.start_ns, now_ns);
            let start = source.at(0.0);
            [0, 1].map(|d| {
                control::reference::raised_cosine(b.from_m[d], start[d].0, elapsed_s, b.duration_s)
            })
        }
        _ => source.at(t.max(0.0)),
    }
}

/// The reference of the run it follows, sample by sample.
pub struct Generator {
    source: Source,
    /// Time 0 of the run followed, CLOCK_MONOTONIC ns.
    epoch_ns: u64,
    back: Option<Return>,
    last_m: [f64; 2],
    seq: u64,
}

impl Generator {
    pub fn new(source: Source, epoch_ns: u64) -> Self {
        Self {
            source,
            epoch_ns,
            back: None,
            last_m: [0.0; 2],
            seq: 0,
        }
    }
}

/// A later run's time 0, when `experiment/run` announced one.
pub type Inputs = Option<u64>;

impl node::Core for Generator {
    type Inputs = Inputs;
    type Outputs = msgs::Reference;

    fn step(&mut self, now_ns: u64, next_run: &Inputs, out: &mut msgs::Reference) {
        if let Some(epoch_ns) = *next_run {
            let until_s = -node::scenario_time_s(epoch_ns, now_ns);
            self.back = Some(Return {
                from_m: self.last_m,
                start_ns: now_ns,
                duration_s: RETURN_S.min(until_s.max(0.0)),
            });
            self.epoch_ns = epoch_ns;
            tracing::info!(until_s, "the next run: the reference returns to its start");
        }
        let r = reference_at(&self.source, self.back, self.epoch_ns, now_ns);
        self.last_m = r.map(|x| x.0);
        self.seq += 1;
        *out = msgs::Reference {
            header: msgs::Header {
                seq: self.seq,
                sample_time_ns: now_ns,
            },
            chi_ref_m: self.last_m,
            chi_ref_rate_m_per_s: r.map(|x| x.1),
            run_epoch_ns: self.epoch_ns,
            input_ns: 0,
            leader_id: 0,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn between_runs_the_reference_returns_smoothly_then_holds_the_start() {
        let scenario = setup::Scenario::paper();
        let source = Source::Random(scenario.references(1));
        let s = 1_000_000_000u64;
        let epoch_ns = 10 * s;
        let back = Some(Return {
            from_m: [5e-3, 2e-3],
            start_ns: 7 * s,
            duration_s: 1.5,
        });
        let at = |t_ns: u64| reference_at(&source, back, epoch_ns, t_ns);
        let start = source.at(0.0);
        assert_eq!(at(7 * s)[0], (5e-3, 0.0), "from where the last run left it");
        let mid = at(7 * s + 750_000_000);
        assert!(
            (mid[1].0 - (2e-3 + start[1].0) / 2.0).abs() < 1e-12,
            "half way"
        );
        assert!(mid[0].1 < 0.0, "moving back");
        assert_eq!(at(9 * s), start, "held at the start");
        assert_eq!(at(epoch_ns + s), source.at(1.0), "then the run itself");
        assert_eq!(reference_at(&source, None, epoch_ns, 5 * s), start);
    }
}
