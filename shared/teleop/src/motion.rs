//! From the master's state to the tip's reference, once per control cycle:
//! rate or position mode, the deadman and clutch holds, the stale-input
//! pause, and the velocity, acceleration and workspace limits.

use crate::state::{Command, OperatingState, Refused};
use crate::{Master, DOFS};

/// How deflection becomes motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Deflection is the tip's velocity.
    #[default]
    Rate,
    /// Deflection is an offset from where the mode was engaged.
    Position,
}

/// The motion scaling and the limits the reference keeps to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Rate mode: the speed of full deflection, mm/s.
    pub rate_mm_per_s: f64,
    /// Position mode: the offset of full deflection, mm.
    pub position_range_mm: f64,
    pub max_speed_mm_per_s: f64,
    pub max_accel_mm_per_s2: f64,
    /// The range the calibration covers (the scenario's reference range).
    pub workspace_mm: (f64, f64),
    /// No event for this long while enabled and deflected pauses.
    pub stale_after_s: f64,
}

impl Limits {
    /// The defaults for a workspace of `min_mm..=max_mm`: full deflection
    /// moves the tip at 3 mm/s (rate) or by 3 mm (position), within 10 mm/s
    /// and 50 mm/s^2, about what the paper's reference asks of the tip
    /// (it stays inside the mixed scheme's tracking); input silent for
    /// 0.25 s while deflected pauses.
    pub fn for_workspace(min_mm: f64, max_mm: f64) -> Self {
        Self {
            rate_mm_per_s: 3.0,
            position_range_mm: 3.0,
            max_speed_mm_per_s: 10.0,
            max_accel_mm_per_s2: 50.0,
            workspace_mm: (min_mm, max_mm),
            stale_after_s: 0.25,
        }
    }
}

/// Why the tip holds this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hold {
    Disabled,
    /// The deadman is released.
    Deadman,
    /// The clutch is held.
    Clutch,
    /// PAUSED: the input went stale.
    Stale,
    /// FAULT: the device is gone.
    Fault,
}

impl Hold {
    const ALL: [Self; 5] = [
        Self::Disabled,
        Self::Deadman,
        Self::Clutch,
        Self::Stale,
        Self::Fault,
    ];

    /// The wire code of `teleop/state`'s `hold`: 0 for none, then from 1
    /// in the order declared.
    pub fn code(hold: Option<Self>) -> u8 {
        hold.map_or(0, |h| {
            1 + Self::ALL.iter().position(|a| *a == h).unwrap_or(0) as u8
        })
    }

    /// The hold a code names: `Ok(None)` for 0, `Err` for no hold at all.
    pub fn from_code(code: u8) -> Result<Option<Self>, u8> {
        match code {
            0 => Ok(None),
            c => Self::ALL.get(usize::from(c) - 1).map(|h| Some(*h)).ok_or(c),
        }
    }

    /// As an operator reads it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Disabled => "disabled",
            Self::Deadman => "deadman",
            Self::Clutch => "clutch",
            Self::Stale => "stale",
            Self::Fault => "fault",
        }
    }
}

/// Which limits held the reference back this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LimitHit {
    pub speed: bool,
    pub accel: bool,
    pub workspace: bool,
}

impl LimitHit {
    pub fn any(self) -> bool {
        self.speed || self.accel || self.workspace
    }
}

/// One cycle's reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub reference_mm: [f64; DOFS],
    pub rate_mm_per_s: [f64; DOFS],
    pub state: OperatingState,
    pub mode: Mode,
    /// `None` while the tip may move.
    pub hold: Option<Hold>,
    pub limited: LimitHit,
}

/// Where position mode measures the offset from.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Anchor {
    reference_mm: [f64; DOFS],
    deflection: [f64; DOFS],
}

#[derive(Debug, Clone)]
pub struct Motion {
    limits: Limits,
    mode: Mode,
    state: OperatingState,
    reference_mm: [f64; DOFS],
    velocity_mm_per_s: [f64; DOFS],
    anchor: Option<Anchor>,
    deadman_was_held: bool,
    mode_presses_taken: u32,
}

impl Motion {
    /// Teleoperation DISABLED, the reference at `start_mm` (the tip's, so
    /// that taking over does not move it; see [`Motion::rebase`]).
    pub fn new(limits: Limits, mode: Mode, start_mm: [f64; DOFS]) -> Self {
        Self {
            limits,
            mode,
            state: OperatingState::Disabled,
            reference_mm: start_mm,
            velocity_mm_per_s: [0.0; DOFS],
            anchor: None,
            deadman_was_held: false,
            mode_presses_taken: 0,
        }
    }

    /// Puts the reference at `start_mm`, at rest: while another source
    /// leads, teleoperation follows the system's reference, so taking over
    /// moves nothing. Outside the workspace too (the generator starts at
    /// the straight tip, below it): the stick then moves it only inward.
    pub fn rebase(&mut self, start_mm: [f64; DOFS]) {
        self.reference_mm = start_mm;
        self.velocity_mm_per_s = [0.0; DOFS];
        self.anchor = None;
    }

    pub fn state(&self) -> OperatingState {
        self.state
    }

    pub fn command(&mut self, command: Command) -> Result<OperatingState, Refused> {
        self.state = self.state.on(command)?;
        Ok(self.state)
    }

    pub fn device_lost(&mut self) {
        self.state = self.state.device_lost();
    }

    pub fn device_back(&mut self) {
        self.state = self.state.device_back();
    }

    /// The reference for the cycle at `now_s`, `dt_s` after the last.
    pub fn step(&mut self, now_s: f64, master: &Master, dt_s: f64) -> Step {
        self.take_mode_presses(master);
        self.pause_if_stale(now_s, master);
        let grasped = master.deadman && !self.deadman_was_held;
        self.deadman_was_held = master.deadman;
        if self.state == OperatingState::Paused && grasped {
            self.state = OperatingState::Enabled;
        }
        let hold = self.hold(master);
        let mut limited = LimitHit::default();
        // A cycle that took no time (or a clock that went back) moves nothing.
        let elapsed = dt_s > 0.0;
        if hold.is_some() || !elapsed {
            // Held within this cycle: no deceleration ramp.
            self.velocity_mm_per_s = [0.0; DOFS];
            self.anchor = None;
        } else {
            limited = self.advance(master, dt_s);
        }
        Step {
            reference_mm: self.reference_mm,
            rate_mm_per_s: self.velocity_mm_per_s,
            state: self.state,
            mode: self.mode,
            hold,
            limited,
        }
    }

    /// The reference as it stands, without a cycle passing: what a process
    /// that does not lead reports.
    pub fn snapshot(&self, master: &Master) -> Step {
        Step {
            reference_mm: self.reference_mm,
            rate_mm_per_s: self.velocity_mm_per_s,
            state: self.state,
            mode: self.mode,
            hold: self.hold(master),
            limited: LimitHit::default(),
        }
    }

    fn take_mode_presses(&mut self, master: &Master) {
        let presses = master.mode_presses.wrapping_sub(self.mode_presses_taken);
        self.mode_presses_taken = master.mode_presses;
        if presses % 2 == 1 {
            self.mode = match self.mode {
                Mode::Rate => Mode::Position,
                Mode::Position => Mode::Rate,
            };
            self.anchor = None;
        }
    }

    fn pause_if_stale(&mut self, now_s: f64, master: &Master) {
        let silent_s = master.last_event_s.map_or(f64::INFINITY, |t| now_s - t);
        if self.state == OperatingState::Enabled
            && master.deflected()
            && silent_s > self.limits.stale_after_s
        {
            self.state = OperatingState::Paused;
        }
    }

    fn hold(&self, master: &Master) -> Option<Hold> {
        match self.state {
            OperatingState::Disabled => Some(Hold::Disabled),
            OperatingState::Paused => Some(Hold::Stale),
            OperatingState::Fault => Some(Hold::Fault),
            OperatingState::Enabled if !master.deadman => Some(Hold::Deadman),
            OperatingState::Enabled if master.clutch => Some(Hold::Clutch),
            OperatingState::Enabled => None,
        }
    }

    /// Moves the reference one cycle toward what the stick asks for.
    fn advance(&mut self, master: &Master, dt_s: f64) -> LimitHit {
        let l = self.limits;
        let anchor = *self.anchor.get_or_insert(Anchor {
            reference_mm: self.reference_mm,
            deflection: master.deflection,
        });
        let mut hit = LimitHit::default();
        for d in 0..DOFS {
            // The workspace, widened to a reference taken over outside it:
            // the reference moves inward from there, never further out.
            let here = self.reference_mm[d];
            let (lo, hi) = (l.workspace_mm.0.min(here), l.workspace_mm.1.max(here));
            let position_error = (self.mode == Mode::Position).then(|| {
                let offset = (master.deflection[d] - anchor.deflection[d]) * l.position_range_mm;
                let target = anchor.reference_mm[d] + offset;
                hit.workspace |= !(lo..=hi).contains(&target);
                target.clamp(lo, hi) - self.reference_mm[d]
            });
            let wanted = match position_error {
                None => master.deflection[d] * l.rate_mm_per_s,
                Some(e) => arrival_speed(e, l, dt_s),
            };
            let speed = wanted.clamp(-l.max_speed_mm_per_s, l.max_speed_mm_per_s);
            hit.speed |= speed != wanted;
            let dv = l.max_accel_mm_per_s2 * dt_s;
            let last = self.velocity_mm_per_s[d];
            let mut v = speed.clamp(last - dv, last + dv);
            hit.accel |= v != speed;
            if let Some(e) = position_error {
                // The braking profile's rounding must not carry the
                // reference past the target: the last cycle stops short.
                v = v.clamp(-e.abs() / dt_s, e.abs() / dt_s);
            }
            let x = self.reference_mm[d] + v * dt_s;
            if (lo..=hi).contains(&x) {
                self.reference_mm[d] = x;
                self.velocity_mm_per_s[d] = v;
            } else {
                hit.workspace = true;
                self.reference_mm[d] = x.clamp(lo, hi);
                self.velocity_mm_per_s[d] = 0.0;
            }
        }
        hit
    }
}

/// The speed (mm/s) toward a target `error_mm` away that arrives without
/// overshoot: no faster than covers the error in one cycle, nor than the
/// acceleration limit can brake from in whole cycles (`v^2/2a + v dt/2`
/// is the distance such a stop takes).
fn arrival_speed(error_mm: f64, l: Limits, dt_s: f64) -> f64 {
    let (e, a) = (error_mm.abs(), l.max_accel_mm_per_s2);
    let braking = a * ((dt_s * dt_s / 4.0 + 2.0 * e / a).sqrt() - dt_s / 2.0);
    error_mm.signum() * (e / dt_s).min(braking)
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.001;

    #[test]
    fn hold_codes_read_back_and_an_unknown_code_is_refused() {
        for h in [None].into_iter().chain(Hold::ALL.map(Some)) {
            assert_eq!(Hold::from_code(Hold::code(h)), Ok(h));
        }
        assert_eq!(Hold::code(Some(Hold::Deadman)), 2, "the wire's numbering");
        assert_eq!(Hold::from_code(6), Err(6));
    }

    fn limits() -> Limits {
        Limits {
            rate_mm_per_s: 10.0,
            position_range_mm: 5.0,
            max_speed_mm_per_s: 20.0,
            max_accel_mm_per_s2: 200.0,
            workspace_mm: (1.0, 11.0),
            stale_after_s: 0.25,
        }
    }

    fn master(x: f64, deadman: bool, clutch: bool, at_s: f64) -> Master {
        Master {
            deflection: [x, 0.0],
            deadman,
            clutch,
            mode_presses: 0,
            last_event_s: Some(at_s),
        }
    }

    /// Runs `cycles` cycles from `t0_s` with the master as `m` gives it.
    fn run(motion: &mut Motion, t0_s: f64, cycles: usize, m: impl Fn(f64) -> Master) -> Vec<Step> {
        (1..=cycles)
            .map(|k| {
                let t = t0_s + k as f64 * DT;
                motion.step(t, &m(t), DT)
            })
            .collect()
    }

    fn enabled(mode: Mode) -> Motion {
        let mut m = Motion::new(limits(), mode, [5.0, 5.0]);
        m.command(Command::Enable).unwrap();
        m
    }

    #[test]
    fn nothing_moves_until_enabled_and_the_deadman_is_held() {
        let mut m = Motion::new(limits(), Mode::Rate, [5.0, 5.0]);
        let steps = run(&mut m, 0.0, 100, |t| master(1.0, true, false, t));
        assert!(steps
            .iter()
            .all(|s| s.reference_mm == [5.0, 5.0] && s.hold == Some(Hold::Disabled)));
        m.command(Command::Enable).unwrap();
        let steps = run(&mut m, 0.1, 100, |t| master(1.0, false, false, t));
        assert!(steps
            .iter()
            .all(|s| s.reference_mm == [5.0, 5.0] && s.hold == Some(Hold::Deadman)));
    }

    #[test]
    fn rate_mode_reaches_the_scaled_speed_within_the_acceleration_limit() {
        let mut m = enabled(Mode::Rate);
        let steps = run(&mut m, 0.0, 500, |t| master(0.5, true, false, t));
        // 5 mm/s after 25 ms at 200 mm/s^2, then steady.
        assert!(steps[10].limited.accel);
        let last = steps.last().unwrap();
        assert!((last.rate_mm_per_s[0] - 5.0).abs() < 1e-9, "{last:?}");
        let travelled = last.reference_mm[0] - 5.0;
        let expected = 5.0 * 0.5 - 0.5 * 5.0 * 0.025;
        assert!(
            (travelled - expected).abs() < 0.01,
            "{travelled} vs {expected}"
        );
        assert_eq!(last.reference_mm[1], 5.0);
    }

    #[test]
    fn releasing_the_deadman_holds_within_one_cycle() {
        let mut m = enabled(Mode::Rate);
        run(&mut m, 0.0, 300, |t| master(1.0, true, false, t));
        let moving = m
            .step(0.301, &master(1.0, true, false, 0.301), DT)
            .reference_mm;
        let released = run(&mut m, 0.301, 200, |t| master(1.0, false, false, t));
        assert_eq!(released[0].reference_mm, moving);
        assert!(released
            .iter()
            .all(|s| s.reference_mm == moving && s.rate_mm_per_s == [0.0; 2]));
        assert_eq!(released[0].hold, Some(Hold::Deadman));
    }

    #[test]
    fn the_clutch_lets_the_stick_recentre_without_moving_the_tip() {
        let mut m = enabled(Mode::Position);
        run(&mut m, 0.0, 500, |t| master(0.4, true, false, t));
        let engaged = m
            .step(0.501, &master(0.4, true, false, 0.501), DT)
            .reference_mm[0];
        // Offset of 0.4 x 5 mm from where position mode engaged (x = 0.4
        // from the first cycle: the anchor took it, so no motion yet).
        assert_eq!(engaged, 5.0);
        // Clutch in, stick back to centre: nothing moves.
        let clutched = run(&mut m, 0.501, 100, |t| master(0.0, true, true, t));
        assert!(clutched
            .iter()
            .all(|s| s.reference_mm[0] == engaged && s.hold == Some(Hold::Clutch)));
        // Clutch out at centre, then push to 0.4: 2 mm on from where it was.
        run(&mut m, 0.601, 10, |t| master(0.0, true, false, t));
        let pushed = run(&mut m, 0.611, 1000, |t| master(0.4, true, false, t));
        let end = pushed.last().unwrap().reference_mm[0];
        assert!((end - (engaged + 2.0)).abs() < 1e-6, "{end}");
        // Arrived without passing the target, within the acceleration
        // limit but for the last cycle's stop.
        assert!(pushed
            .iter()
            .all(|s| s.reference_mm[0] <= engaged + 2.0 + 1e-9));
        let jerks = pushed
            .windows(2)
            .filter(|w| (w[1].rate_mm_per_s[0] - w[0].rate_mm_per_s[0]).abs() > 200.0 * DT + 1e-9)
            .count();
        assert!(jerks <= 1, "{jerks} cycles past the acceleration limit");
    }

    #[test]
    fn the_reference_never_leaves_the_workspace_and_says_so() {
        let mut m = enabled(Mode::Rate);
        let steps = run(&mut m, 0.0, 2000, |t| master(1.0, true, false, t));
        assert!(steps.iter().all(|s| s.reference_mm[0] <= 11.0));
        assert_eq!(steps.last().unwrap().reference_mm[0], 11.0);
        assert!(steps.last().unwrap().limited.workspace);
        let mut m = enabled(Mode::Rate);
        let fast = Limits {
            rate_mm_per_s: 50.0,
            ..limits()
        };
        m.limits = fast;
        let steps = run(&mut m, 0.0, 200, |t| master(1.0, true, false, t));
        assert!(steps.last().unwrap().limited.speed);
        assert!(steps.iter().all(|s| s.rate_mm_per_s[0] <= 20.0));
    }

    #[test]
    fn a_reference_taken_over_outside_the_workspace_stays_and_moves_only_inward() {
        // The generator's straight tip, 0 mm, below the workspace's 1 mm.
        let mut m = enabled(Mode::Rate);
        m.rebase([0.0, 12.0]);
        let still = run(&mut m, 0.0, 10, |t| master(0.0, true, false, t));
        assert_eq!(
            still.last().unwrap().reference_mm,
            [0.0, 12.0],
            "no jump in"
        );
        let out = run(&mut m, 0.01, 100, |t| master(-1.0, true, false, t));
        assert_eq!(out.last().unwrap().reference_mm[0], 0.0, "not further out");
        assert!(out.last().unwrap().limited.workspace);
        let inward = run(&mut m, 0.11, 1000, |t| master(1.0, true, false, t));
        let x = inward.last().unwrap().reference_mm[0];
        assert!((1.0..=11.0).contains(&x), "moved in: {x}");
        let back = run(&mut m, 1.11, 2000, |t| master(-1.0, true, false, t));
        assert!(
            back.iter().all(|s| s.reference_mm[0] >= 1.0),
            "and stays in"
        );
    }

    #[test]
    fn stale_input_pauses_and_a_new_grasp_resumes() {
        let mut m = enabled(Mode::Rate);
        // The last event at 0.1 s, the stick deflected: paused after 0.25 s.
        let steps = run(&mut m, 0.0, 400, |_| master(1.0, true, false, 0.1));
        let paused_at = steps
            .iter()
            .position(|s| s.state == OperatingState::Paused)
            .unwrap();
        assert!((paused_at as f64 * DT - 0.35).abs() < 0.002, "{paused_at}");
        let held = steps[paused_at].reference_mm;
        assert!(steps[paused_at..]
            .iter()
            .all(|s| s.reference_mm == held && s.hold == Some(Hold::Stale)));
        // Fresh events alone do not resume; releasing and grasping does.
        run(&mut m, 0.4, 10, |t| master(1.0, true, false, t));
        assert_eq!(m.state(), OperatingState::Paused);
        run(&mut m, 0.41, 5, |t| master(1.0, false, false, t));
        run(&mut m, 0.415, 5, |t| master(1.0, true, false, t));
        assert_eq!(m.state(), OperatingState::Enabled);
    }

    #[test]
    fn a_lost_device_holds_and_its_return_moves_nothing_until_enabled() {
        let mut m = enabled(Mode::Rate);
        run(&mut m, 0.0, 200, |t| master(1.0, true, false, t));
        let before = m
            .step(0.201, &master(1.0, true, false, 0.201), DT)
            .reference_mm;
        m.device_lost();
        let lost = run(&mut m, 0.201, 100, |t| master(1.0, true, false, t));
        assert!(lost
            .iter()
            .all(|s| s.reference_mm == before && s.hold == Some(Hold::Fault)));
        assert_eq!(m.command(Command::Enable), Err(Refused::DeviceGone));
        m.device_back();
        let back = run(&mut m, 0.301, 100, |t| master(1.0, true, false, t));
        assert!(back
            .iter()
            .all(|s| s.reference_mm == before && s.state == OperatingState::Disabled));
        m.command(Command::Enable).unwrap();
        // Enabled with the stick deflected: it starts from rest, under the
        // acceleration limit, not with a jump.
        let resumed = m.step(0.402, &master(1.0, true, false, 0.402), DT);
        assert!((resumed.reference_mm[0] - before[0]).abs() <= 200.0 * DT * DT + 1e-12);
    }

    #[test]
    fn the_mode_button_toggles_and_re_anchors() {
        let mut m = enabled(Mode::Rate);
        let mut stick = master(0.0, true, false, 0.0);
        stick.mode_presses = 1;
        let s = m.step(0.001, &stick, DT);
        assert_eq!(s.mode, Mode::Position);
        // Two presses between cycles toggle twice.
        stick.mode_presses = 3;
        assert_eq!(m.step(0.002, &stick, DT).mode, Mode::Position);
        stick.mode_presses = 4;
        assert_eq!(m.step(0.003, &stick, DT).mode, Mode::Rate);
    }
}
