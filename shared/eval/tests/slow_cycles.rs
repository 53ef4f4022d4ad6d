//! A live controller runs when the board's state arrives, and on a loaded
//! host that can be every 4-5 ms for seconds (the rig's cycles then run
//! late and long). Each scheme must then track as at 1 kHz: the plant
//! still runs at 1 kHz and holds each command until the next, and the
//! controller gets the cycle's real length and the newest ADS sample, as
//! the `controller` service gives them. With its filter discretised once
//! at 1 ms, the feedback scheme's 30 ms output filter acted as 120 ms at
//! 250 Hz and the loop oscillated by +-5 mm (MSE 6.5 mm^2 instead of 0.88,
//! seen live on a loaded CI host).

use control::{Command, Configuration, Controller, Measurements, Reference, Scheme, Shape};
use eval::experiment::calibration_for;
use eval::metrics::metrics;
use eval::Scenario;

/// Runs `inner` once every `every` plant cycles, holding its command in
/// between.
struct EveryNth {
    inner: Box<dyn Controller>,
    every: usize,
    cycle: usize,
    held_s: f64,
    shape: Option<Shape>,
    configuration: Option<Configuration>,
    last: Command,
}

impl Controller for EveryNth {
    fn scheme(&self) -> Scheme {
        self.inner.scheme()
    }

    fn step(&mut self, m: &Measurements, r: &Reference, dt_s: f64) -> Command {
        self.shape = m.shape.or(self.shape);
        self.configuration = m.configuration.or(self.configuration);
        self.held_s += dt_s;
        self.cycle += 1;
        if self.cycle.is_multiple_of(self.every) {
            let m = Measurements {
                shape: self.shape.take(),
                configuration: self.configuration.take(),
                ..*m
            };
            self.last = self.inner.step(&m, r, std::mem::take(&mut self.held_s));
        }
        self.last
    }

    fn take_over(&mut self, last: &Command) {
        self.inner.take_over(last);
    }
}

#[test]
fn every_scheme_tracks_at_250_hz_as_at_1_khz() {
    let scenario = Scenario::paper();
    let cal = calibration_for(&scenario).unwrap();
    let gains = eval::tune::shipped_gains().unwrap();
    let endoscope = eval::run::endoscope_of(&scenario);
    let onsets = scenario.change_onsets_s();
    for scheme in Scheme::ALL {
        let mse_at = |every: usize| {
            let mut c = EveryNth {
                inner: control::build(scheme, &cal, &gains),
                every,
                cycle: 0,
                held_s: 0.0,
                shape: None,
                configuration: None,
                last: Command::default(),
            };
            let trace = eval::run::run_controller(&scenario, endoscope, &mut c, 1);
            metrics(&trace, &onsets).mse_mm2
        };
        let (fast, slow) = (mse_at(1), mse_at(4));
        eprintln!("{scheme}: {fast:.5} mm^2 at 1 kHz, {slow:.5} at 250 Hz");
        // Measured: feedback -0.2 %, feedforward 0 %, adaptive +1 %, mixed
        // +20 % (its target moves fast at reversals).
        assert!(
            slow <= 1.3 * fast,
            "{scheme}: {slow} mm^2 at 250 Hz vs {fast} at 1 kHz"
        );
    }
}
