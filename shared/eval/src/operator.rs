//! The operator's trace offline. The teleop core turns the trace into the
//! operator's reference at 1 kHz as the teleop process does (the events
//! through the decoder and the master, the motion in rate mode inside the
//! workspace's limits, enabled from the start and beginning where the
//! generator's reference does, where the live system's teleop takes it
//! over), and each scheme tracks it on the simulated rig through the
//! scenario's configuration changes. Reproducible to the bit, for
//! docs/results.md; `capstan experiment --live --operator` measures the
//! same on the running system.

use crate::experiment::ExperimentReport;
use crate::run::{run_with_reference, Trace};
use crate::session::HoldScore;
use control::{Calibration, Gains, Reference, Scheme, Schemes};
use plant::RigScenario;
use rayon::prelude::*;
use setup::Scenario;
use teleop::holds::Holds;
use teleop::{Command, Hold, JsDecoder, Limits, Mapping, Master, Mode, Motion, OperatorTrace};

/// The operator's reference per control cycle, and the motion's hold.
#[derive(Debug, Clone)]
pub struct OperatorReference {
    pub dt_s: f64,
    pub cycles: Vec<(Reference, Option<Hold>)>,
}

impl OperatorReference {
    /// What the teleop core makes of `trace` on `scenario`'s workspace,
    /// from the generator's start for `seed`.
    pub fn of(trace: &OperatorTrace, scenario: &Scenario, seed: u64) -> Self {
        let dt_s = scenario.control_period_s;
        let mapping = Mapping::generic_gamepad();
        let events = trace.events(&mapping);
        let start_mm = scenario.references(seed).map(|r| r.at(0.0).0 * 1e3);
        let r = &scenario.reference;
        let mut motion = Motion::new(
            Limits::for_workspace(r.min_mm, r.max_mm),
            Mode::Rate,
            start_mm,
        );
        // A fresh core has a device and is DISABLED: enabling cannot fail.
        let _ = motion.command(Command::Enable);
        let (mut decoder, mut master) = (JsDecoder::default(), Master::default());
        let mut next = 0;
        let length_s = events.last().map_or(0.0, |e| e.0);
        let cycles = (0..=(length_s / dt_s).round() as usize)
            .map(|k| {
                let t_s = k as f64 * dt_s;
                while let Some((_, e)) = events.get(next).filter(|e| e.0 <= t_s) {
                    decoder.push(&e.to_bytes(), |e| master.apply(e, &mapping, t_s));
                    next += 1;
                }
                let step = motion.step(t_s, &master, if k == 0 { 0.0 } else { dt_s });
                let reference = Reference {
                    chi_ref_m: step.reference_mm.map(|x| x * 1e-3),
                    chi_ref_rate_m_per_s: step.rate_mm_per_s.map(|v| v * 1e-3),
                };
                (reference, step.hold)
            })
            .collect();
        Self { dt_s, cycles }
    }

    /// The cycle at `t_s` (the last past the end).
    fn at(&self, t_s: f64) -> &(Reference, Option<Hold>) {
        let k = (t_s / self.dt_s).round().max(0.0) as usize;
        &self.cycles[k.min(self.cycles.len() - 1)]
    }

    pub fn duration_s(&self) -> f64 {
        (self.cycles.len() - 1) as f64 * self.dt_s
    }
}

/// The four schemes on the operator's trace.
#[derive(Debug, Clone)]
pub struct OperatorReport {
    /// On the scenario run for the trace's length.
    pub experiment: ExperimentReport,
    /// Per scheme, in the experiment's order: each hold and its drift.
    pub holds: Vec<Vec<HoldScore>>,
}

/// Every scheme on `trace` through `scenario`'s configuration changes, for
/// the trace's length.
pub fn run_operator(
    trace: &OperatorTrace,
    scenario: &Scenario,
    cal: &Calibration,
    gains: &Gains,
    seed: u64,
) -> OperatorReport {
    let mut scenario = scenario.clone();
    let operator = OperatorReference::of(trace, &scenario, seed);
    scenario.duration_s = operator.duration_s();
    let schemes = Schemes {
        cal: cal.clone(),
        gains: *gains,
    };
    let traces: Vec<Trace> = Scheme::ALL
        .par_iter()
        .map(|&s| {
            run_with_reference(
                &scenario,
                scenario.endoscope(),
                &schemes,
                schemes.build(s),
                seed,
                |t| operator.at(t).0,
            )
        })
        .collect();
    let onsets = scenario.change_onsets_s();
    let holds = traces.iter().map(|t| holds_of(t, &operator)).collect();
    let runs = Scheme::ALL.iter().copied().zip(&traces);
    OperatorReport {
        experiment: ExperimentReport::scored(scenario, seed, runs, &onsets),
        holds,
    }
}

fn holds_of(trace: &Trace, operator: &OperatorReference) -> Vec<HoldScore> {
    let mut holds = Holds::default();
    for (t_s, chi_out_m) in trace.time_s.iter().zip(&trace.chi_out_m) {
        holds.observe(*t_s, operator.at(*t_s).1, chi_out_m.map(|x| x * 1e3));
    }
    holds.finish().into_iter().map(HoldScore::from).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_trace_becomes_a_reference_that_holds_where_the_motion_holds() {
        let trace = OperatorTrace::parse(teleop::trace::SHIPPED_CSV).unwrap();
        let scenario = Scenario::paper();
        let op = OperatorReference::of(&trace, &scenario, 1);
        assert!((op.duration_s() - 60.0).abs() < 1e-9);
        let start = scenario.references(1).map(|r| r.at(0.0).0);
        assert_eq!(
            op.cycles[0].0.chi_ref_m, start,
            "from the generator's start"
        );
        let (lo, hi) = (
            scenario.reference.min_mm * 1e-3,
            scenario.reference.max_mm * 1e-3,
        );
        // It starts below the workspace, at the straight tip, and once in
        // it never leaves it.
        let mut inside = [false; 2];
        for w in op.cycles.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            for (d, x) in b.0.chi_ref_m.iter().enumerate() {
                inside[d] |= (lo..=hi).contains(x);
                assert!(*x >= start[d] && *x <= hi && (!inside[d] || *x >= lo));
            }
            if b.1.is_some() {
                assert_eq!(a.0.chi_ref_m, b.0.chi_ref_m, "held");
            }
        }
        let holds = op
            .cycles
            .windows(2)
            .filter(|w| w[0].1.is_none() && w[1].1.is_some());
        // Held from the start until the first grasp; then four deadman
        // releases and two clutches.
        assert_eq!(holds.count(), 6);
        assert_eq!(inside, [true; 2], "the operator moved the tip in");
    }
}
