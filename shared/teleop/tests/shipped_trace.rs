//! The shipped operator trace (`data/teleop/operator-trace.csv`) through
//! the whole core, as the `teleop` process will run it: its events as bytes
//! through the decoder, the master's state, the motion at 1 kHz. The
//! reference moves, holds still through every deadman release (two of
//! them in a hurry, the stick still deflected) and clutch, and never
//! reaches the workspace's edge.

use teleop::{Command, Hold, JsDecoder, Limits, Mapping, Master, Mode, Motion, OperatorTrace};

#[test]
fn the_shipped_trace_drives_holds_and_stays_inside_the_workspace() {
    let trace = OperatorTrace::parse(teleop::trace::SHIPPED_CSV).unwrap();
    let duration_s = trace.rows.last().unwrap().time_s;
    assert!((55.0..=65.0).contains(&duration_s), "{duration_s} s");
    let mapping = Mapping::generic_gamepad();
    let events = trace.events(&mapping);
    let (lo, hi) = (1.0, 7.0);
    let mut motion = Motion::new(Limits::for_workspace(lo, hi), Mode::Rate, [4.0, 4.0]);
    motion.command(Command::Enable).unwrap();
    let (mut decoder, mut master) = (JsDecoder::default(), Master::default());
    let mut next = 0;
    let mut last: Option<teleop::Step> = None;
    let (mut holds, mut travelled_mm, mut released_moving) = (vec![], 0.0, 0);
    for k in 0..=(duration_s * 1e3) as usize {
        let t = k as f64 * 1e-3;
        while next < events.len() && events[next].0 <= t {
            let bytes = events[next].1.to_bytes();
            decoder.push(&bytes, |e| master.apply(e, &mapping, t));
            next += 1;
        }
        let step = motion.step(t, &master, 1e-3);
        assert!(
            step.reference_mm.iter().all(|x| (lo..=hi).contains(x)),
            "{step:?}"
        );
        if let Some(prev) = last {
            if step.hold.is_some() {
                assert_eq!(step.reference_mm, prev.reference_mm, "held at {t} s");
            }
            if let (Some(hold), None) = (step.hold, prev.hold) {
                holds.push(hold);
                released_moving += usize::from(hold == Hold::Deadman && master.deflected());
            }
            travelled_mm += (0..2)
                .map(|d| (step.reference_mm[d] - prev.reference_mm[d]).abs())
                .sum::<f64>();
        }
        last = Some(step);
    }
    assert_eq!(decoder.skipped_bytes, 0);
    let count = |kind| holds.iter().filter(|h| **h == kind).count();
    assert_eq!(
        (count(Hold::Deadman), count(Hold::Clutch)),
        (4, 2),
        "{holds:?}"
    );
    assert_eq!(count(Hold::Stale), 0, "{holds:?}");
    assert!(
        released_moving >= 2,
        "deadman releases with the stick still deflected: {released_moving}"
    );
    assert!(
        travelled_mm > 15.0,
        "the operator moved the tip {travelled_mm} mm"
    );
}
