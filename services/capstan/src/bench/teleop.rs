//! `capstan bench teleop`: an operator input's way to the motors. The
//! live system is driven through teleop by the simulated master device
//! replaying the shipped trace; each input event is timed from its
//! arrival in the teleop process to the first command frame `motor-io`
//! writes that follows it (through `reference` and the controller).

use super::summary::Summary;
use crate::live::LiveArgs;
use crate::operator::{self, OperatorPlan};
use anyhow::Result;
use std::path::PathBuf;

/// The figure's target: the operator feels no lag at this.
const TARGET_P99_NS: u64 = 2_000_000;

#[derive(clap::Args, Debug)]
pub struct TeleopArgs {
    /// Seconds of the trace to play.
    #[arg(long, default_value_t = 30.0)]
    pub seconds: f64,
    /// The operator trace (default: the shipped one,
    /// `data/teleop/operator-trace.csv`).
    #[arg(long)]
    pub trace: Option<PathBuf>,
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(args: &TeleopArgs) -> Result<()> {
    if let Some(path) = &args.json {
        crate::output::check_writable(path)?;
    }
    let plan = OperatorPlan {
        trace: args.trace.as_deref(),
        duration_s: Some(args.seconds),
        unplug: None,
    };
    let (replay, duration_s) = operator::load_replay(&plan)?;
    let live = LiveArgs::with_scheme(control::Scheme::Mixed);
    let runs = operator::sessions(&live, &[live.scheme], replay, duration_s, None)?;
    let ns: Vec<u64> = runs
        .iter()
        .flat_map(|r| r.session.input_to_wire_ns.iter().copied())
        .collect();
    let summary = Summary::of(ns);
    match &summary {
        Some(s) => println!("input event -> command frame written: {}", s.line()),
        None => println!("no input event reached the wire"),
    }
    let met = summary.map(|s| s.p99_ns < TARGET_P99_NS);
    println!(
        "target p99 < {} ms: {}",
        TARGET_P99_NS as f64 * 1e-6,
        match met {
            Some(true) => "met",
            Some(false) => "not met",
            None => "not measured",
        }
    );
    if let Some(path) = &args.json {
        let value = serde_json::json!({
            "bench": "teleop",
            "trace": plan.label(),
            "seconds": duration_s,
            "scheme": live.scheme,
            "input_to_wire": summary,
            "target_p99_ns": TARGET_P99_NS,
            "target_met": met,
            "pace": runs.first().map(|r| r.pace),
            "machine": super::machine(),
        });
        crate::output::write_json(path, &value)?;
    }
    Ok(())
}
