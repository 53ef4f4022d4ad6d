//! A live controller runs when the board's state arrives, and on a loaded
//! host that can be every 4-5 ms for seconds (the rig's cycles then run
//! late and long), or not for tens of milliseconds when the whole machine
//! stalls. Each scheme must then track as at 1 kHz: the plant still runs at
//! 1 kHz and holds each command until the next, and the controller gets
//! the cycle's real length and the newest ADS sample, as the `controller`
//! service gives them. With its filter discretised once at 1 ms, the
//! feedback scheme's 30 ms output filter acted as 120 ms at 250 Hz and the
//! loop oscillated by +-5 mm (MSE 6.5 mm^2 instead of 0.88, seen live on a
//! loaded CI host).

use control::{
    Command, Configuration, Controller, Handover, Measurements, Reference, Scheme, Shape,
};
use eval::experiment::calibration_for;
use eval::metrics::metrics;
use eval::RigScenario;
use eval::Scenario;

/// Runs `inner` on the plant cycles `runs` picks (given the cycle's
/// reference), holding its command in between.
struct Paced<F> {
    inner: Box<dyn Controller>,
    runs: F,
    held_s: f64,
    shape: Option<Shape>,
    configuration: Option<Configuration>,
    last: Command,
}

impl<F: FnMut(&Reference) -> bool + Send> Controller for Paced<F> {
    fn scheme(&self) -> Scheme {
        self.inner.scheme()
    }

    fn step(&mut self, m: &Measurements, r: &Reference, dt_s: f64) -> Command {
        self.shape = m.shape.or(self.shape);
        self.configuration = m.configuration.or(self.configuration);
        self.held_s += dt_s;
        if (self.runs)(r) {
            let m = Measurements {
                shape: self.shape.take(),
                configuration: self.configuration.take(),
                ..*m
            };
            self.last = self.inner.step(&m, r, std::mem::take(&mut self.held_s));
        }
        self.last
    }

    fn take_over(&mut self, from: &Handover) {
        self.inner.take_over(from);
    }
}

/// Each scheme's MSE on the paper's scenario, paced by `pace()`.
fn mse_paced<F: FnMut(&Reference) -> bool + Send + 'static>(
    pace: impl Fn() -> F,
) -> Vec<(Scheme, f64)> {
    let scenario = Scenario::paper();
    let cal = calibration_for(&scenario).unwrap();
    let gains = eval::tune::shipped_gains().unwrap();
    let schemes = control::Schemes { cal, gains };
    let endoscope = scenario.endoscope();
    let onsets = scenario.change_onsets_s();
    Scheme::ALL
        .into_iter()
        .map(|scheme| {
            let c = Paced {
                inner: schemes.build(scheme),
                runs: pace(),
                held_s: 0.0,
                shape: None,
                configuration: None,
                last: Command::default(),
            };
            let c = Box::new(c);
            let trace = eval::run::run_controller(&scenario, endoscope, &schemes, c, 1);
            (scheme, metrics(&trace, &onsets).mse_mm2)
        })
        .collect()
}

fn every_nth(n: usize) -> impl FnMut(&Reference) -> bool + Send {
    let mut cycle = 0;
    move |_| {
        cycle += 1;
        cycle % n == 0
    }
}

/// Skips `stall` cycles from `after` cycles past each reversal of the first
/// DOF's reference: a host stall in the middle of its dead-zone traverse,
/// and at any moment of the other DOF's (across its reversals too).
fn stalling_at_reversals(after: usize, stall: usize) -> impl FnMut(&Reference) -> bool + Send {
    let mut last_rate = 0.0;
    let mut since_reversal: Option<usize> = None;
    move |r| {
        let rate = r.chi_ref_rate_m_per_s[0];
        if rate * last_rate < 0.0 {
            since_reversal = Some(0);
        }
        if rate != 0.0 {
            last_rate = rate;
        }
        let Some(k) = since_reversal.as_mut() else {
            return true;
        };
        *k += 1;
        !(after < *k && *k <= after + stall)
    }
}

/// Skips `stall` cycles out of every `every`, the first of them at `phase`:
/// the host's stalls at moments that have nothing to do with the motion.
fn stalling_every(
    every: usize,
    phase: usize,
    stall: usize,
) -> impl FnMut(&Reference) -> bool + Send {
    let mut cycle = 0;
    move |_| {
        cycle += 1;
        (cycle + every - phase % every) % every >= stall
    }
}

#[test]
fn every_scheme_tracks_at_250_and_125_hz_as_at_1_khz() {
    let fast = mse_paced(|| every_nth(1));
    let slow = mse_paced(|| every_nth(4));
    let slower = mse_paced(|| every_nth(8));
    for (((scheme, fast), (_, slow)), (_, slower)) in fast.into_iter().zip(slow).zip(slower) {
        eprintln!("{scheme}: {fast:.6} mm^2 at 1 kHz, {slow:.6} at 250 Hz, {slower:.6} at 125 Hz");
        // Measured at 250 Hz: feedback -0.2 %, feedforward -0.5 %, adaptive
        // +3 %, mixed +2 % (+20 % while the position loop's proportional
        // action worked on a dead-zone traverse). At 125 Hz: feedback -1 %,
        // feedforward -1 %, adaptive +11 %, mixed +22 % (200 times its MSE,
        // the loop oscillating, while each 8 ms cycle applied the
        // proportional action in full).
        assert!(
            slow <= 1.3 * fast,
            "{scheme}: {slow} mm^2 at 250 Hz vs {fast} at 1 kHz"
        );
        assert!(
            slower <= 1.3 * fast,
            "{scheme}: {slower} mm^2 at 125 Hz vs {fast} at 1 kHz"
        );
    }
}

#[test]
fn a_stall_in_a_dead_zone_traverse_does_not_throw_the_tip_past() {
    let steady = mse_paced(|| every_nth(1));
    let stalled = mse_paced(|| stalling_at_reversals(16, 25));
    for ((scheme, steady), (_, stalled)) in steady.into_iter().zip(stalled) {
        eprintln!("{scheme}: {steady:.6} mm^2, {stalled:.6} with a 25 ms stall at each reversal");
        // Measured: feedback -0.2 %, feedforward +0.4 %, adaptive +0.2 %,
        // mixed +2.4 % (3.5 times the MSE while the proportional action on the
        // traverse drove the set-point up to 2 mm past the target when the
        // late cycle came: the live run that scored 46 % over offline).
        assert!(
            stalled <= 1.3 * steady,
            "{scheme}: {stalled} mm^2 with stalls vs {steady} without"
        );
    }
}

#[test]
fn a_stall_at_any_moment_costs_little() {
    // A 25 ms stall every 1.733 s (23 in a run) at 20 phases: 460 moments,
    // some just after a traverse ended with the servo short of its target,
    // where the proportional action had driven the set-point past it and
    // the stall held it there.
    const EVERY: usize = 1733;
    let steady = mse_paced(|| every_nth(1));
    let mut worst = vec![0.0_f64; steady.len()];
    for phase in (0..EVERY).step_by(EVERY / 20 + 1) {
        let stalled = mse_paced(|| stalling_every(EVERY, phase, 25));
        for (w, ((_, steady), (_, stalled))) in worst.iter_mut().zip(steady.iter().zip(stalled)) {
            *w = w.max(stalled / steady);
        }
    }
    for ((scheme, steady), worst) in steady.iter().zip(worst) {
        eprintln!("{scheme}: {steady:.6} mm^2, worst phase of the stalls x{worst:.3}");
        // Measured, worst of the 20 phases: feedback +0 %, feedforward
        // +0.4 %, adaptive +3.1 %, mixed +5.2 % (mixed +4 % with the
        // gains before the proportional ramp and the integral's bound on a
        // late cycle, +2.9 % before the modules' filter delay).
        assert!(
            worst <= 1.3,
            "{scheme}: {worst} times its MSE at the worst phase of the stalls"
        );
    }
}
