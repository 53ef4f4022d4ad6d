//! The holds of a teleoperated session and how still the tip kept through
//! each: what `capstan report` and the operator experiment score. A hold
//! is a stretch of cycles the motion held (a deadman release, a clutch, a
//! stale pause, a lost device); its drift is the tip's largest distance,
//! either DOF, from where it was when the hold began.

use crate::motion::Hold;

/// One hold, scored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldStretch {
    pub kind: Hold,
    pub at_s: f64,
    pub until_s: f64,
    pub drift_mm: f64,
}

/// Holds as a session's samples arrive.
#[derive(Debug, Default)]
pub struct Holds {
    open: Option<(HeldStretch, [f64; 2])>,
    done: Vec<HeldStretch>,
}

impl Holds {
    /// Takes the sample at `time_s`: the motion's hold then (`None` while
    /// the tip may move) and where the tip was. A hold of another kind
    /// straight after one (a clutch let go with the deadman released) is a
    /// hold of its own, from where the tip was then.
    pub fn observe(&mut self, time_s: f64, hold: Option<Hold>, tip_mm: [f64; 2]) {
        if let Some((stretch, start)) = self.open.as_mut() {
            if hold == Some(stretch.kind) {
                let off = (0..2)
                    .map(|d| (tip_mm[d] - start[d]).abs())
                    .fold(0.0, f64::max);
                stretch.drift_mm = stretch.drift_mm.max(off);
                stretch.until_s = time_s;
                return;
            }
            self.done.push(*stretch);
            self.open = None;
        }
        if let Some(kind) = hold {
            let stretch = HeldStretch {
                kind,
                at_s: time_s,
                until_s: time_s,
                drift_mm: 0.0,
            };
            self.open = Some((stretch, tip_mm));
        }
    }

    /// Every hold, the one still open included.
    pub fn finish(mut self) -> Vec<HeldStretch> {
        self.done.extend(self.open.map(|o| o.0));
        self.done
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_hold_is_scored_by_the_tips_largest_move_from_its_start() {
        let mut h = Holds::default();
        h.observe(0.0, None, [1.0, 1.0]);
        h.observe(1.0, Some(Hold::Deadman), [2.0, 2.0]);
        h.observe(1.1, Some(Hold::Deadman), [2.03, 1.95]);
        h.observe(1.2, Some(Hold::Deadman), [2.01, 2.0]);
        h.observe(1.3, Some(Hold::Clutch), [2.01, 2.0]);
        h.observe(1.4, Some(Hold::Clutch), [2.01, 2.02]);
        h.observe(1.5, None, [3.0, 3.0]);
        h.observe(2.0, Some(Hold::Fault), [3.0, 3.0]);
        let holds = h.finish();
        assert_eq!(holds.len(), 3);
        assert_eq!(
            (holds[0].kind, holds[0].at_s, holds[0].until_s),
            (Hold::Deadman, 1.0, 1.2)
        );
        assert!((holds[0].drift_mm - 0.05).abs() < 1e-12, "{holds:?}");
        assert_eq!(holds[1].kind, Hold::Clutch);
        assert!((holds[1].drift_mm - 0.02).abs() < 1e-12);
        assert_eq!((holds[2].kind, holds[2].drift_mm), (Hold::Fault, 0.0));
    }
}
