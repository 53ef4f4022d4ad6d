//! The rig's cycle: the plant stepped by the time that really passed, the
//! board and the modules updated, the truth published.

use crate::ports::{self, Node, Ports};
use crate::{board_link, i2c_server};
use plant::RigScenario;
use std::time::{Duration, Instant};

const PERIOD: Duration = Duration::from_millis(1);
/// The longest gap the plant catches up on after a stall (in sub-steps);
/// a longer one is lost time.
const MAX_STEP: Duration = Duration::from_millis(50);
/// The shortest plant step: the cycle after a late one comes at once.
const MIN_STEP: Duration = Duration::from_micros(200);

/// The board's cycles on the shell's loop, until SIGTERM or SIGINT.
pub fn run(
    node: &Node,
    scenario: &setup::Scenario,
    epoch_ns: u64,
    ports: &mut Ports,
    link: &mut board_link::BoardLink,
    sensors: &mut i2c_server::SimulatedAds,
) {
    let start = Instant::now();
    let mut ticker = node::Ticker::new(PERIOD);
    let mut seq = 0u64;
    let mut plant_clock = Duration::ZERO;
    let _ = node::shell::run_loop::<std::convert::Infallible>(node, || {
        let now = start.elapsed();
        let dt_s = advance(&mut plant_clock, now).as_secs_f64();
        if let Some(epoch_ns) = ports.runs.as_mut().and_then(|r| r.poll()) {
            let in_s = -node::scenario_time_s(epoch_ns, node::monotonic_ns());
            link.rerun(&scenario.schedule(), in_s);
            tracing::info!(in_s, "the next run: the tube returns to its start");
        }
        ports::inject_faults(&ports.faults, link, sensors, now);
        let t = link.cycle(now, dt_s);
        sensors.update(now.as_secs_f64(), &t);
        seq += 1;
        let run_epoch_ns = ports.runs.as_ref().map_or(epoch_ns, |r| r.epoch_ns());
        ports.publish(
            ports::truth_sample(seq, node::monotonic_ns(), run_epoch_ns, &t),
            link,
        );
        ticker.wait();
        Ok(node::shell::Pass::Cycled(1))
    });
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
