//! The motor position loop every scheme closes around the board's servo: a
//! PI correction on the filtered proximal position (the process-output
//! filter `Fp`), a set-point pass-through and a lead term that compensates
//! the servo's lag. The set-point moves no faster than the guard's slew
//! limit: a scheme asks only for what the servo can follow (the
//! feedforward's lead term crossing a backlash gap asked for more), and the
//! guard in `motor-io` stays a backstop. While the servo traverses to a
//! target that jumped, the proportional action rests: its distance is the
//! traverse's, not lag to correct.

use crate::filter::SecondOrderFilter;
use crate::gains::LoopGains;
use crate::{AxisSetpoint, Calibration};

/// The longest cycle the integral integrates over and the proportional
/// ramp advances by. A late cycle's error was measured once, after the
/// servo had followed the held set-point for the whole stall, so counting
/// the whole stall would turn it into a kick; 5 ms still covers a loaded
/// host's slow cycles in full.
const MAX_ACTED_CYCLE_S: f64 = 0.005;
/// Bound on the integral correction: more than this is a fault, not lag.
const INTEGRAL_LIMIT_M: f64 = 3e-3;
/// A target moving faster than this jumped (a re-seeded model, a branch
/// switch): the lead term must not turn the jump into a kick, so the last
/// valid rate stands for that cycle and the guard's slew limit moves the
/// tendon.
const MAX_RATE_M_PER_S: f64 = 0.1;

#[derive(Debug, Clone, Copy)]
pub struct PositionLoop {
    gains: LoopGains,
    fp: SecondOrderFilter,
    integral_m: f64,
    started: bool,
    /// Bumpless take-over in progress.
    take_over: TakeOver,
    /// The scheme's model changed this cycle: its target moved by a
    /// re-estimate, not by motion to anticipate.
    model_updated: bool,
    /// The scheme said its target jumps this cycle.
    jump_announced: bool,
    /// The target's last valid rate, for the lead term.
    rate_m_per_s: f64,
    /// What the replaced loop's command differed by, fading out.
    transfer: Fade,
    /// The replaced scheme's tension feed-forward, fading out.
    inherited_tension: Fade,
    /// The last set-point, for the slew limit.
    last_setpoint_m: Option<f64>,
    /// The servo crossing to a target that jumped.
    traverse: Option<Traverse>,
    /// The proportional action coming back after a traverse that ended
    /// with the servo short of the target, or after a late cycle.
    p_ramp: Option<Ramp>,
    /// The last cycle's proportional correction, where a ramp starts from.
    last_correction_m: f64,
    /// How long a traverse lasts once the set-point has arrived: the time
    /// the servo's lag takes to decay to 5 %, from the servo the
    /// calibration fitted (`ServoModel::lag_decay_s`, 37-40 ms for the
    /// simulated board). A servo not there by then is held back by the
    /// load, which is the loop's to correct. (A fixed time shorter than the
    /// servo's settling lets the proportional action push a servo still on
    /// its way past the target.)
    settle_s: f64,
    /// How long the proportional action takes to come back in full after a
    /// traverse the load ended short, or after a late cycle (see [`Ramp`]):
    /// the settling time again.
    p_ramp_s: f64,
}

/// The servo on its way to a target that jumped (a dead zone crossed by a
/// model's inverse): its distance to the target is the traverse's, not lag
/// to correct. Proportional action on it would drive the set-point past
/// the target and the servo past it, the tip landing beyond the reference
/// on the far branch.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Traverse {
    /// The direction the target jumped in.
    toward: f64,
    /// How long the servo may still take to settle; counted from the cycle
    /// the set-point reached the target, as a stall before that delays the
    /// servo as much.
    settle_left_s: f64,
    set_point_arrived: bool,
}

/// The proportional correction coming back from `from_m` (none after a
/// traverse, the last one after a late cycle), rising linearly: back in one
/// step, kp times what the servo was off kicks the set-point past the
/// target, and at slow cycle rates the loop oscillates.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Ramp {
    from_m: f64,
    elapsed_s: f64,
    duration_s: f64,
}

impl Ramp {
    /// This cycle's share of the way from `from_m` to the full correction;
    /// `None` once the ramp is over.
    fn advance(mut self, dt_s: f64) -> Option<(f64, Self)> {
        self.elapsed_s += dt_s.clamp(0.0, MAX_ACTED_CYCLE_S);
        (self.elapsed_s < self.duration_s).then(|| (self.elapsed_s / self.duration_s, self))
    }
}

impl Traverse {
    fn toward(jump_m: f64, settle_s: f64) -> Self {
        Self {
            toward: jump_m.signum(),
            settle_left_s: settle_s,
            set_point_arrived: false,
        }
    }

    /// Whether the servo is still on its way: neither at or past the
    /// target nor out of time.
    fn goes_on(&mut self, error_m: f64, dt_s: f64) -> bool {
        if self.set_point_arrived {
            self.settle_left_s -= dt_s;
        }
        self.toward * error_m > 0.0 && self.settle_left_s > 0.0
    }
}

impl PositionLoop {
    /// A loop around a servo that settles in `servo_settle_s` (the
    /// calibration's).
    pub fn new(gains: LoopGains, servo_settle_s: f64) -> Self {
        Self {
            gains,
            fp: SecondOrderFilter::new(gains.output_filter_s),
            integral_m: 0.0,
            started: false,
            take_over: TakeOver::Done,
            model_updated: false,
            jump_announced: false,
            rate_m_per_s: 0.0,
            transfer: Fade {
                value: 0.0,
                max_rate: FADE_MAX_SPEED_M_PER_S,
            },
            inherited_tension: Fade {
                value: 0.0,
                max_rate: FADE_MAX_TENSION_RATE_N_PER_S,
            },
            last_setpoint_m: None,
            traverse: None,
            p_ramp: None,
            last_correction_m: 0.0,
            settle_s: servo_settle_s,
            p_ramp_s: servo_settle_s,
        }
    }

    /// One loop per axis, each around its own servo.
    pub fn per_axis(gains: LoopGains, cal: &Calibration) -> [Self; 2] {
        cal.dofs
            .each_ref()
            .map(|d| Self::new(gains, d.servo.lag_decay_s()))
    }

    /// Makes the next set-point equal `last_setpoint_m` (the command of the
    /// loop this one replaces); the difference to this loop's own set-point
    /// then fades out over `FADE_TAU_S` (0.1 s), so the servo sees no jump
    /// and the new scheme is in full control within a few tenths of a
    /// second.
    pub fn take_over(&mut self, last: &AxisSetpoint) {
        if last.position_m.is_finite() {
            self.take_over = TakeOver::FirstStep(last.position_m);
            // The slew limit runs from the replaced command, not from what
            // this loop computed while it shadowed.
            self.last_setpoint_m = Some(last.position_m);
        }
        self.inherited_tension.take_over(last.tension_ff_n);
    }

    /// The replaced scheme's tension feed-forward, fading out: what a scheme
    /// that feeds no tension of its own sends after a take-over.
    pub fn inherited_tension_n(&mut self, dt_s: f64) -> f64 {
        self.inherited_tension.step(dt_s)
    }

    /// Tells the loop that this cycle's target moved because the scheme
    /// re-estimated its model (a new ADS sample): the lead term must not
    /// differentiate that step into a kick.
    pub fn model_updated(&mut self) {
        self.model_updated = true;
    }

    /// Tells the loop that this cycle's target jumps (the scheme's inverse
    /// crossed a dead zone): the servo traverses. A jump also shows as a
    /// target rate beyond the slew limit, except after a late cycle: 2.3 mm
    /// after a 26 ms stall is 0.09 m/s, and the proportional action on the
    /// traverse sent the set-point 3 mm past the target.
    pub fn target_jumped(&mut self) {
        self.jump_announced = true;
    }

    /// Servo set-point that drives the proximal position toward `target_m`.
    pub fn step(
        &mut self,
        target_m: f64,
        target_rate_m_per_s: f64,
        chi_in_m: f64,
        dt_s: f64,
    ) -> f64 {
        if !self.started {
            self.start(chi_in_m);
        }
        let filtered = self.fp.step(chi_in_m, dt_s);
        let error = target_m - filtered;
        let announced = std::mem::take(&mut self.jump_announced);
        let jumped = announced || target_rate_m_per_s.abs() > MAX_RATE_M_PER_S;
        if jumped {
            let from_m = self.last_setpoint_m.unwrap_or(filtered);
            self.traverse = Some(Traverse::toward(target_m - from_m, self.settle_s));
            self.p_ramp = None;
        }
        let traversing = self.traversing(error, dt_s);
        let integral_before_m = self.integral_m;
        let integrated_s = dt_s.min(MAX_ACTED_CYCLE_S);
        self.integral_m = (self.integral_m + self.gains.ki_per_s * error * integrated_s)
            .clamp(-INTEGRAL_LIMIT_M, INTEGRAL_LIMIT_M);
        // A target that moved by a re-estimate or jumped says nothing about
        // how fast the tendon should move: keep the last valid rate (zero
        // would drop the lead term for a cycle, a kick of its own).
        let re_estimated = std::mem::take(&mut self.model_updated);
        if !re_estimated && !jumped {
            self.rate_m_per_s = target_rate_m_per_s;
        }
        let rate = self.rate_m_per_s;
        if dt_s > MAX_ACTED_CYCLE_S && !traversing && self.p_ramp.is_none() {
            self.p_ramp = Some(self.ramp());
        }
        let correction_m = self.proportional(self.gains.kp * error, traversing, dt_s);
        let own = target_m + self.gains.lead_s * rate + correction_m + self.integral_m;
        let setpoint = self.handed_over(own, dt_s);
        let limited = self.slew_limited(setpoint, dt_s);
        if let Some(t) = self.traverse.as_mut() {
            t.set_point_arrived |= limited == setpoint;
        }
        let handing_over = self.take_over != TakeOver::Done || self.transfer.value.abs() > FADED_M;
        if limited != setpoint || handing_over || traversing {
            // Anti-windup: while the slew limit holds the set-point back
            // (a target that jumped across a dead zone, a start far from
            // the tendon), the servo traverses or a take-over fades from
            // the replaced command, the lag is theirs, not the servo's;
            // integrating it would overshoot and leave the tendon on the
            // other branch of its backlash.
            self.integral_m = integral_before_m;
        }
        limited
    }

    fn start(&mut self, chi_in_m: f64) {
        self.fp.reset(chi_in_m);
        // The slew limit runs from where the motor is (or from the
        // replaced command): a first set-point 6 mm away went out whole,
        // the guard slewed it, and the integral wound up behind the
        // guard's back (2 mm of overshoot, the tip left on the other
        // branch).
        self.last_setpoint_m.get_or_insert(chi_in_m);
        self.started = true;
    }

    /// The set-point after a take-over: the replaced command, fading to
    /// this loop's `own_m`.
    fn handed_over(&mut self, own_m: f64, dt_s: f64) -> f64 {
        match self.take_over {
            // The first target rate after a switch is an artefact of the
            // switch (the new scheme has no previous target): hold.
            TakeOver::FirstStep(last) => {
                self.take_over = TakeOver::SecondStep(last);
                last
            }
            // The first valid rate: fade from the replaced command to this
            // loop's own, lead term included, so nothing jumps.
            TakeOver::SecondStep(last) => {
                self.take_over = TakeOver::Done;
                self.transfer.take_over(last - own_m);
                last
            }
            TakeOver::Done => own_m + self.transfer.step(dt_s),
        }
    }

    /// Whether the servo still traverses; a traverse the load ended short
    /// of the target starts the proportional ramp.
    fn traversing(&mut self, error_m: f64, dt_s: f64) -> bool {
        let Some(t) = self.traverse.as_mut() else {
            return false;
        };
        if t.goes_on(error_m, dt_s) {
            return true;
        }
        if t.toward * error_m > 0.0 {
            self.p_ramp = Some(self.ramp());
        }
        self.traverse = None;
        false
    }

    /// A ramp from the last correction: none after a traverse. After a late
    /// cycle the error was measured once, after the servo had followed a
    /// held set-point for the whole stall, so its full correction is a kick.
    /// A late cycle during a ramp lets it run on.
    fn ramp(&self) -> Ramp {
        Ramp {
            from_m: self.last_correction_m,
            elapsed_s: 0.0,
            duration_s: self.p_ramp_s,
        }
    }

    /// The proportional correction this cycle, of the full `full_m`: none
    /// while the servo traverses, ramping from the last one after a
    /// traverse that ended short or a late cycle, else all.
    fn proportional(&mut self, full_m: f64, traversing: bool, dt_s: f64) -> f64 {
        let correction_m = if traversing {
            0.0
        } else {
            match self.p_ramp.take().and_then(|r| r.advance(dt_s)) {
                Some((share, ramp)) => {
                    self.p_ramp = Some(ramp);
                    ramp.from_m + (full_m - ramp.from_m) * share
                }
                None => full_m,
            }
        };
        self.last_correction_m = correction_m;
        correction_m
    }

    /// `setpoint_m`, moved at most [`guard::MAX_SPEED_M_PER_S`] from the last.
    fn slew_limited(&mut self, setpoint_m: f64, dt_s: f64) -> f64 {
        let max_step_m = guard::MAX_SPEED_M_PER_S * dt_s.max(0.0);
        let limited = match self.last_setpoint_m {
            Some(last) => setpoint_m.clamp(last - max_step_m, last + max_step_m),
            None => setpoint_m,
        };
        self.last_setpoint_m = Some(limited);
        limited
    }
}

/// The two steps of a bumpless take-over.
#[derive(Debug, Clone, Copy, PartialEq)]
enum TakeOver {
    FirstStep(f64),
    SecondStep(f64),
    Done,
}

/// What a take-over inherits from the replaced scheme's command, fading
/// out: the position difference, and the tension feed-forward (for schemes
/// that feed none themselves).
#[derive(Debug, Clone, Copy)]
struct Fade {
    value: f64,
    /// The fastest the fade changes the command, per second.
    max_rate: f64,
}

/// A take-over's fade counts as done once under this.
const FADED_M: f64 = 1e-6;
/// Time constant of the fade: a few servo periods.
const FADE_TAU_S: f64 = 0.1;
/// The position fade moves the set-point at most this fast: a fifth of the
/// guard's slew limit, so that even a stiff new loop (kp about 2) reacting
/// to the motion the fade causes stays inside the slew limit.
const FADE_MAX_SPEED_M_PER_S: f64 = 0.02;
/// The tension fade changes the feed-forward at most this fast.
const FADE_MAX_TENSION_RATE_N_PER_S: f64 = 200.0;

impl Fade {
    fn take_over(&mut self, inherited: f64) {
        self.value = if inherited.is_finite() {
            inherited
        } else {
            0.0
        };
    }

    fn step(&mut self, dt_s: f64) -> f64 {
        let decayed = self.value * (-dt_s / FADE_TAU_S).exp();
        let max_change = self.max_rate * dt_s;
        self.value = decayed.clamp(self.value - max_change, self.value + max_change);
        self.value
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains() -> LoopGains {
        LoopGains {
            kp: 0.5,
            ki_per_s: 5.0,
            lead_s: 0.05,
            output_filter_s: 0.005,
        }
    }

    #[test]
    fn take_over_continues_from_the_last_set_point() {
        let mut l = PositionLoop::new(gains(), settle_s());
        for _ in 0..100 {
            l.step(4e-3, 0.0, 4e-3, 1e-3);
        }
        l.take_over(&AxisSetpoint {
            position_m: 4.7e-3,
            tension_ff_n: 0.0,
        });
        // The tendon at the target, so the integral (which holds during a
        // take-over) is the same in both loops; a target rate whose lead
        // (50 um) the slew limit lets through.
        let first = l.step(4e-3, 1e-3, 4e-3, 1e-3);
        assert!((first - 4.7e-3).abs() < 1e-12, "{first}");
        let second = l.step(4e-3, 0.0, 4e-3, 1e-3);
        assert!((second - first).abs() < 2e-5, "no jump after: {second}");
        let mut own = PositionLoop::new(gains(), settle_s());
        for _ in 0..100 {
            own.step(4e-3, 0.0, 4e-3, 1e-3);
        }
        own.step(4e-3, 1e-3, 4e-3, 1e-3);
        own.step(4e-3, 0.0, 4e-3, 1e-3);
        let (mut a, mut b) = (0.0, 0.0);
        for _ in 0..1000 {
            a = l.step(4e-3, 0.0, 4e-3, 1e-3);
            b = own.step(4e-3, 0.0, 4e-3, 1e-3);
        }
        assert!(
            (a - b).abs() < 1e-7,
            "the inherited difference fades out: {a} vs {b}"
        );
    }

    #[test]
    fn inherited_tension_fades_out() {
        let mut f = Fade {
            value: 0.0,
            max_rate: FADE_MAX_TENSION_RATE_N_PER_S,
        };
        f.take_over(3.0);
        let first = f.step(1e-3);
        assert!((first - 3.0).abs() < 0.05);
        let later = (0..1000).map(|_| f.step(1e-3)).last().unwrap();
        assert!(later.abs() < 1e-3);
    }

    #[test]
    fn a_take_over_fades_no_faster_than_its_speed_bound() {
        let dt = 1e-3;
        let mut l = PositionLoop::new(pass_through(), settle_s());
        // The replaced scheme commanded 5 mm more than this loop wants.
        l.take_over(&AxisSetpoint {
            position_m: 6e-3,
            tension_ff_n: 0.0,
        });
        let out: Vec<f64> = (0..2000).map(|_| l.step(1e-3, 0.0, 1e-3, dt)).collect();
        assert_eq!(out[0], 6e-3, "the first set-point is the old command");
        let fastest = out
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, f64::max);
        assert!(
            fastest <= FADE_MAX_SPEED_M_PER_S * dt + 1e-12,
            "{fastest} m per step"
        );
        assert!(
            (out[1999] - 1e-3).abs() < 1e-5,
            "faded out to the loop's own: {}",
            out[1999]
        );
    }

    fn pass_through() -> LoopGains {
        LoopGains {
            kp: 0.0,
            ki_per_s: 0.0,
            lead_s: 0.0,
            output_filter_s: 0.0,
        }
    }

    #[test]
    fn the_set_point_moves_no_faster_than_the_guard_allows() {
        let dt = 1e-3;
        let mut l = PositionLoop::new(pass_through(), settle_s());
        assert_eq!(l.step(1e-3, 0.0, 1e-3, dt), 1e-3);
        // A 2 mm jump of the target (a gap crossed by a model's inverse).
        let out: Vec<f64> = (0..40).map(|_| l.step(3e-3, 0.0, 1e-3, dt)).collect();
        let max_step = guard::MAX_SPEED_M_PER_S * dt;
        assert!((out[0] - (1e-3 + max_step)).abs() < 1e-15, "{}", out[0]);
        assert!(out.windows(2).all(|w| w[1] - w[0] <= max_step + 1e-15));
        assert!((out[39] - 3e-3).abs() < 1e-15, "arrives: {}", out[39]);
        // A late cycle may move further, by its own length.
        let back = l.step(0.0, 0.0, 1e-3, 5.0 * dt);
        assert!((back - (3e-3 - 5.0 * max_step)).abs() < 1e-15, "{back}");
    }

    #[test]
    fn the_integral_does_not_wind_up_while_the_slew_limit_holds() {
        let dt = 1e-3;
        let integrating = LoopGains {
            ki_per_s: 20.0,
            ..pass_through()
        };
        let mut l = PositionLoop::new(integrating, settle_s());
        l.step(0.0, 0.0, 0.0, dt);
        // A 6 mm jump, the tendon not moving at all while the set-point
        // slews toward it (60 ms): the integral stays where it was.
        for _ in 0..50 {
            l.step(6e-3, 0.0, 0.0, dt);
        }
        assert_eq!(l.integral_m, 0.0);
        // Once the set-point can follow, the servo's lag is integrated.
        for _ in 0..20 {
            l.step(6e-3, 0.0, 5.9e-3, dt);
        }
        assert!(l.integral_m > 0.0, "{}", l.integral_m);
    }

    /// The board's servo as the rig has it: second order, 15 Hz, damped at
    /// 0.8.
    #[derive(Default)]
    struct Servo {
        position_m: f64,
        velocity_m_per_s: f64,
    }

    impl Servo {
        fn at(position_m: f64) -> Self {
            Self {
                position_m,
                ..Self::default()
            }
        }

        fn step(&mut self, setpoint_m: f64, dt_s: f64) -> f64 {
            let wn = std::f64::consts::TAU * 15.0;
            let accel = wn * wn * (setpoint_m - self.position_m) - 1.6 * wn * self.velocity_m_per_s;
            self.velocity_m_per_s += accel * dt_s;
            self.position_m += self.velocity_m_per_s * dt_s;
            self.position_m
        }
    }

    /// The test servo's settling time.
    fn settle_s() -> f64 {
        models::servo::ServoModel {
            natural_hz: 15.0,
            damping: 0.8,
            delay_s: 0.0,
        }
        .lag_decay_s()
    }

    /// A loop with proportional gain `kp` alone and the servo, at rest on
    /// `target_m` for 10 ms.
    fn at_rest_on(target_m: f64, kp: f64) -> (PositionLoop, Servo) {
        let mut l = PositionLoop::new(
            LoopGains {
                kp,
                ..pass_through()
            },
            settle_s(),
        );
        let mut servo = Servo::at(target_m);
        for _ in 0..10 {
            let sp = l.step(target_m, 0.0, servo.position_m, 1e-3);
            servo.step(sp, 1e-3);
        }
        (l, servo)
    }

    #[test]
    fn a_jumped_target_is_traversed_without_proportional_overshoot() {
        let dt = 1e-3;
        let kp = 1.4;
        let lowest = |traverses: bool| {
            let (mut l, mut servo) = at_rest_on(7e-3, kp);
            // The target jumps 2 mm down: a dead zone crossed.
            let jump_rate = -2e-3 / dt;
            let mut lowest = (f64::INFINITY, f64::INFINITY);
            for k in 0..200 {
                let rate = if k == 0 { jump_rate } else { 0.0 };
                let sp = l.step(5e-3, rate, servo.position_m, dt);
                if !traverses {
                    l.traverse = None;
                }
                lowest = (lowest.0.min(sp), lowest.1.min(servo.step(sp, dt)));
            }
            lowest
        };
        // The set-point goes to the target (2 um past it once the
        // proportional action is back after the traverse), the servo 13 um
        // past it (its own damping).
        let (setpoint, servo) = lowest(true);
        assert!(setpoint >= 5e-3 - 0.05e-3, "set-point went to {setpoint}");
        assert!(servo >= 5e-3 - 0.05e-3, "servo went to {servo}");
        // With the proportional action on the traverse: the set-point 0.9
        // mm past and the servo 0.16 mm.
        let (setpoint, servo) = lowest(false);
        assert!(setpoint < 4.5e-3, "{setpoint}");
        assert!(servo < 4.9e-3, "{servo}");
    }

    #[test]
    fn a_servo_held_short_of_a_jumped_target_is_corrected_after_the_traverse() {
        let dt = 1e-3;
        let kp = 1.0;
        let mut l = PositionLoop::new(
            LoopGains {
                kp,
                ..pass_through()
            },
            settle_s(),
        );
        l.step(0.0, 0.0, 0.0, dt);
        // A 1 mm jump; the load holds the servo 0.3 mm short of it.
        let out: Vec<f64> = (0..200)
            .map(|k| l.step(1e-3, if k == 0 { 1e-3 / dt } else { 0.0 }, 0.7e-3, dt))
            .collect();
        let traverse_cycles = ((1e-3 / guard::MAX_SPEED_M_PER_S + settle_s()) / dt) as usize;
        let ramp_cycles = (settle_s() / dt) as usize;
        assert!(out[..traverse_cycles - 1]
            .iter()
            .all(|&sp| sp <= 1e-3 + 1e-12));
        // The proportional action comes back over the ramp, not in one step.
        let fastest = out[traverse_cycles - 1..]
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(0.0, f64::max);
        let ramp_step_m = kp * 0.3e-3 * dt / settle_s();
        assert!(fastest <= ramp_step_m + 1e-12, "{fastest} m in one cycle");
        let back = traverse_cycles + ramp_cycles + 5;
        assert!(
            (out[back] - 1.3e-3).abs() < 1e-9,
            "the proportional action is back: {}",
            out[back]
        );
    }

    #[test]
    fn a_stall_after_a_short_traverse_holds_no_proportional_kick() {
        let dt = 1e-3;
        // The tendon's furthest past a 2 mm jump. The load holds the servo
        // 0.3 mm short of its set-point, fading as the tension feed-forward
        // catches up (0.14 s). One cycle, `delay` cycles after the traverse
        // ended, comes 25 ms late: the servo follows the set-point it had.
        let furthest = |p_ramp_s: f64, delay: usize| {
            let (mut l, mut servo) = at_rest_on(0.0, 2.3);
            l.p_ramp_s = p_ramp_s;
            let mut t_s = 0.0;
            let tendon = |servo: &mut Servo, sp: f64, t_s: &mut f64| {
                *t_s += dt;
                servo.step(sp, dt) - 0.3e-3 * (-*t_s / 0.14).exp()
            };
            let mut sp = l.step(2e-3, 2e-3 / dt, 0.0, dt);
            let (mut furthest, mut since_end) = (0.0_f64, None);
            for _ in 0..400 {
                let mut chi_m = tendon(&mut servo, sp, &mut t_s);
                if l.traverse.is_none() {
                    since_end = since_end.map(|n| n + 1).or(Some(0));
                }
                let mut cycle_s = dt;
                if since_end == Some(delay) {
                    for _ in 0..24 {
                        furthest = furthest.max(chi_m);
                        chi_m = tendon(&mut servo, sp, &mut t_s);
                    }
                    cycle_s = 0.025;
                }
                furthest = furthest.max(chi_m);
                sp = l.step(2e-3, 0.0, chi_m, cycle_s);
            }
            furthest - 2e-3
        };
        let worst = |p_ramp_s: f64| {
            (0..45)
                .map(|delay| furthest(p_ramp_s, delay))
                .fold(f64::NEG_INFINITY, f64::max)
        };
        // Measured: the tendon stays 4 um short with the ramp; 0.16 mm past
        // with the proportional action back in one step.
        assert!(worst(settle_s()) < 0.01e-3, "{} m past", worst(settle_s()));
        assert!(
            worst(0.0) > 0.1e-3,
            "without the ramp: {} m past",
            worst(0.0)
        );
    }

    #[test]
    fn an_announced_jump_is_traversed_after_a_late_cycle_too() {
        let dt = 1e-3;
        let kp = 2.3;
        let lowest = |announced: bool| {
            let (mut l, mut servo) = at_rest_on(7e-3, kp);
            // The cycle that crosses the dead zone comes 26 ms late: its
            // 2.3 mm are 0.09 m/s, under the slew limit.
            if announced {
                l.target_jumped();
            }
            let mut sp = l.step(4.7e-3, -2.3e-3 / 0.026, servo.position_m, 0.026);
            let mut lowest = sp;
            for _ in 0..200 {
                servo.step(sp, dt);
                sp = l.step(4.7e-3, 0.0, servo.position_m, dt);
                lowest = lowest.min(sp);
            }
            lowest
        };
        // Measured: 19 um past announced, 1.7 mm past unannounced.
        assert!(lowest(true) >= 4.7e-3 - 0.1e-3, "{}", lowest(true));
        assert!(lowest(false) < 3.5e-3, "unannounced: {}", lowest(false));
    }

    #[test]
    fn a_late_cycle_integrates_no_more_than_a_slow_one() {
        let integral_after = |late_s: f64| {
            let mut l = PositionLoop::new(
                LoopGains {
                    ki_per_s: 30.0,
                    ..pass_through()
                },
                settle_s(),
            );
            l.step(1e-3, 0.0, 1e-3, 1e-3);
            // The servo 0.3 mm short, seen once after the cycle.
            l.step(1e-3, 0.0, 0.7e-3, late_s);
            l.integral_m
        };
        assert!((integral_after(0.004) - 30.0 * 0.3e-3 * 0.004).abs() < 1e-12);
        assert_eq!(integral_after(0.025), integral_after(MAX_ACTED_CYCLE_S));
    }

    #[test]
    fn a_take_over_starts_from_the_replaced_command_not_the_shadow() {
        let dt = 1e-3;
        let mut l = PositionLoop::new(pass_through(), settle_s());
        // Shadowing, this loop computed 1 mm; the holder commanded 6 mm.
        for _ in 0..10 {
            l.step(1e-3, 0.0, 1e-3, dt);
        }
        l.take_over(&AxisSetpoint {
            position_m: 6e-3,
            tension_ff_n: 0.0,
        });
        assert_eq!(l.step(1e-3, 0.0, 1e-3, dt), 6e-3);
    }

    #[test]
    fn a_late_cycle_brings_the_proportional_action_back_over_the_ramp() {
        let dt = 1e-3;
        let kp = 4.2;
        let (mut l, _) = at_rest_on(2e-3, kp);
        // After a 33 ms stall the load has pulled the servo 0.18 mm past the
        // target, and it stays there.
        let past_m = 0.18e-3;
        let mut out = vec![l.step(2e-3, 0.0, 2e-3 + past_m, 0.033)];
        out.extend((0..100).map(|_| l.step(2e-3, 0.0, 2e-3 + past_m, dt)));
        let full_m = kp * past_m;
        let first_m = 2e-3 - out[0];
        assert!(
            (first_m - full_m * MAX_ACTED_CYCLE_S / settle_s()).abs() < 1e-12,
            "the late cycle acts as a 5 ms one: {first_m} m"
        );
        let fastest = out.windows(2).map(|w| w[0] - w[1]).fold(0.0, f64::max);
        assert!(
            fastest <= full_m * dt / settle_s() + 1e-12,
            "{fastest} m in one cycle"
        );
        assert!(
            (out[100] - (2e-3 - full_m)).abs() < 1e-12,
            "the proportional action is back: {}",
            out[100]
        );
        // On time, the same error is corrected as fast as the slew limit
        // lets the set-point move.
        let (mut on_time, _) = at_rest_on(2e-3, kp);
        let sp = on_time.step(2e-3, 0.0, 2e-3 + past_m, dt);
        let slewed_m = guard::MAX_SPEED_M_PER_S * dt;
        assert!((sp - (2e-3 - slewed_m)).abs() < 1e-12, "{sp}");
    }
}
