//! rig-sim's core: the emulated board's logic and the truth plant it
//! drives, one board period per cycle. The plant is stepped by the time
//! that really passed, so it (and the schedule) keeps the wall's pace
//! through late cycles.

use board::emulator::{BoardLogic, Drive};
use board::{scale, BoardState, Message};
use node::Bounded;
use plant::{AxisSetpoint, Rig, RigScenario};
use std::time::Duration;

/// The longest single plant step: the board's servo period.
const SUB_STEP_S: f64 = 1e-3;
/// The longest gap the plant catches up on after a stall (in sub-steps);
/// a longer one is lost time.
const MAX_STEP: Duration = Duration::from_millis(50);
/// The shortest plant step: the cycle after a late one comes at once.
const MIN_STEP: Duration = Duration::from_micros(200);

/// What one board period reads.
#[derive(Debug)]
pub struct Inputs {
    /// The frames the client sent since the last period, oldest first.
    pub messages: Bounded<Message>,
    /// A new run begins in this many seconds (negative: it began): the
    /// tube returns to the schedule's start first.
    pub rerun_in_s: Option<f64>,
    /// The epoch of the run the truth belongs to, CLOCK_MONOTONIC ns.
    pub run_epoch_ns: u64,
}

impl Default for Inputs {
    fn default() -> Self {
        Self {
            messages: Bounded::new(16),
            rerun_in_s: None,
            run_epoch_ns: 0,
        }
    }
}

/// What one board period decides.
#[derive(Debug, Default)]
pub struct Outputs {
    /// The board's state frame for the client.
    pub frame: BoardState,
    /// Where the plant is, for the modules' register maps and `truth/*`.
    pub truth: plant::Truth,
    pub truth_sample: msgs::Truth,
    /// The bench instruments' reading, on the calibration bench.
    pub bench: Option<plant::BenchReading>,
}

pub struct RigCore {
    rig: Rig,
    logic: BoardLogic,
    /// The scenario's schedule, which each new run follows again.
    schedule: plant::ConfigSchedule,
    bench: bool,
    /// CLOCK_MONOTONIC of board time 0.
    start_ns: u64,
    plant_clock: Duration,
    encoder: [i64; 2],
    frame_seq: u16,
    truth_seq: u64,
    /// Tension-mode orders the simulated (position) servo refused.
    pub tension_mode_refused: u64,
}

impl RigCore {
    pub fn new(rig: Rig, schedule: plant::ConfigSchedule, bench: bool, start_ns: u64) -> Self {
        Self {
            rig,
            logic: BoardLogic::new(),
            schedule,
            bench,
            start_ns,
            plant_clock: Duration::ZERO,
            encoder: [0; 2],
            frame_seq: 0,
            truth_seq: 0,
            tension_mode_refused: 0,
        }
    }

    /// One board period ending at CLOCK_MONOTONIC `now_ns`: the client's
    /// frames applied, the plant driven (in sub-steps after a late
    /// period), a state frame and the truth out.
    pub fn period(&mut self, now_ns: u64, inputs: &Inputs, out: &mut Outputs) {
        let now = Duration::from_nanos(now_ns.saturating_sub(self.start_ns));
        let dt_s = advance(&mut self.plant_clock, now).as_secs_f64();
        let now_us = now.as_micros() as u32;
        if let Some(in_s) = inputs.rerun_in_s {
            self.rig.rerun(&self.schedule, in_s);
            tracing::info!(in_s, "the next run: the tube returns to its start");
        }
        for m in &inputs.messages {
            self.logic.receive(now_us, m);
        }
        let hold = self.encoder.map(|c| c as i32);
        let drives = self.logic.drive(now_us, [hold[0], hold[1], 0]);
        let commands = [0, 1].map(|d| self.setpoint(drives[d], d));
        let steps = (dt_s / SUB_STEP_S).ceil().max(1.0);
        for _ in 1..steps as usize {
            self.rig.step(commands, dt_s / steps);
        }
        let step = self.rig.step(commands, dt_s / steps);
        self.encoder = step.board.axes.map(|a| a.encoder_count);
        self.frame_seq = self.frame_seq.wrapping_add(1);
        out.frame = BoardState {
            seq: self.frame_seq,
            board_time_us: now_us,
            ack_seq: self.logic.ack_seq(),
            flags: self.logic.flags(),
            axes: step.board.frame_axes(),
        };
        out.truth = step.truth;
        self.truth_seq += 1;
        out.truth_sample = truth_sample(self.truth_seq, now_ns, inputs.run_epoch_ns, &step.truth);
        out.bench = self.bench.then(|| self.rig.bench_reading());
    }

    /// What the servo of axis `dof` is told by the board's drive.
    fn setpoint(&mut self, drive: Drive, dof: usize) -> AxisSetpoint {
        let position_m = match drive {
            Drive::Position(counts) => scale::chi_in_m(i64::from(counts)),
            // The simulated servo is a position servo: rest is at pre-tension.
            Drive::Relax | Drive::Off => 0.0,
            Drive::Tension(_) => {
                self.tension_mode_refused += 1;
                scale::chi_in_m(self.encoder[dof])
            }
        };
        let tension_ff_n = match drive {
            Drive::Position(_) => f64::from(self.logic.load_ff_mn()[dof]) * 1e-3,
            _ => 0.0,
        };
        AxisSetpoint {
            position_m,
            tension_ff_n,
        }
    }
}

impl node::Core for RigCore {
    type Inputs = Inputs;
    type Outputs = Outputs;

    fn step(&mut self, now_ns: u64, inputs: &Inputs, outputs: &mut Outputs) {
        self.period(now_ns, inputs, outputs);
    }
}

fn truth_sample(seq: u64, sample_time_ns: u64, run_epoch_ns: u64, t: &plant::Truth) -> msgs::Truth {
    msgs::Truth {
        header: msgs::Header {
            seq,
            sample_time_ns,
        },
        run_epoch_ns,
        phi_l_rad: t.phi_l_rad,
        chi_in_m: t.chi_in_m,
        chi_out_m: t.chi_out_m,
        t_out_n: t.t_out_n,
        theta_rad: t.theta_rad,
    }
}

/// The plant's step to `now`: the time that really passed since
/// `plant_clock`, which it advances, so the plant (and the schedule) keeps
/// pace with the wall after a late cycle. A step [`MIN_STEP`] lengthened
/// is repaid by the next: rounded up on its own, each cycle right after a
/// late one would run the plant ahead of the wall, and the configuration
/// changes would begin before their time.
fn advance(plant_clock: &mut Duration, now: Duration) -> Duration {
    let behind = now.saturating_sub(*plant_clock);
    let step = behind.clamp(MIN_STEP, MAX_STEP);
    *plant_clock = if behind > MAX_STEP {
        now
    } else {
        *plant_clock + step
    };
    step
}

/// The scenario's endoscope on its schedule (which starts at the epoch;
/// the rig's clock starts now), or laid out as the calibration bench.
pub fn rig(
    scenario: &setup::Scenario,
    bench: Option<(f64, f64)>,
    epoch_ns: u64,
    seed: u64,
) -> plant::Rig {
    let endoscope = scenario.endoscope();
    let (endoscope, schedule) = match bench {
        Some((length_m, phi_l_deg)) => (
            endoscope.with_length(length_m),
            plant::ConfigSchedule::constant(phi_l_deg),
        ),
        None => {
            let delay_s = node::scenario_time_s(node::monotonic_ns(), epoch_ns);
            (endoscope, scenario.schedule().delayed(delay_s))
        }
    };
    plant::Rig::new(endoscope, schedule, scenario.ads_params(), seed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plant_keeps_the_walls_time_through_late_cycles() {
        let mut plant_clock = Duration::ZERO;
        let mut now = Duration::ZERO;
        // 10 s of 1 ms cycles where every third wakes 2 ms late and the one
        // after it comes 50 us later, as the ticker has it on a loaded host.
        for k in 0..10_000u32 {
            now += match k % 3 {
                0 => Duration::from_millis(3),
                1 => Duration::from_micros(50),
                _ => Duration::from_millis(1),
            };
            let step = advance(&mut plant_clock, now);
            assert!(step >= MIN_STEP, "{step:?}");
            assert!(
                plant_clock >= now && plant_clock - now <= MIN_STEP,
                "cycle {k}: the plant at {plant_clock:?}, the wall at {now:?}"
            );
        }
    }

    #[test]
    fn a_gap_longer_than_the_plant_catches_up_on_is_lost_time() {
        let mut plant_clock = Duration::from_secs(1);
        let now = plant_clock + Duration::from_millis(120);
        assert_eq!(advance(&mut plant_clock, now), MAX_STEP);
        assert_eq!(plant_clock, now, "the plant goes on from the wall");
        let next = now + Duration::from_millis(1);
        assert_eq!(advance(&mut plant_clock, next), Duration::from_millis(1));
    }
}
