//! One control cycle, run when a `motor/state` sample arrives: switch
//! requests, the lease role, the scheme's step, the command.

use crate::ports::Ports;
use crate::reference_history::ReferenceHistory;
use crate::role::{HolderSeen, LeaseRole};
use anyhow::Result;
use control::shape_rate::ShapeRate;
use control::Scheme;
use control::{
    AxisSetpoint, Calibration, Command, Controller, Gains, Handover, Measurements, Proximal,
    Travel, DOFS,
};

/// `controller/status` goes out every this many cycles (10 Hz at 1 kHz).
const STATUS_EVERY: u64 = 100;

pub struct Cycle {
    name: msgs::InstanceName,
    role: LeaseRole,
    kind: Scheme,
    scheme: Box<dyn Controller>,
    cal: Calibration,
    gains: Gains,
    dt_s: f64,
    pending_switch: Option<Scheme>,
    last_command: Option<Command>,
    /// The lease holder's latest command, as it went to `motor-io`.
    holder_command: Option<Command>,
    /// Each tendon's measured path: the branch a scheme switched in starts on.
    travel: [Travel; DOFS],
    /// The last reference samples, taken at each cycle's own time.
    references: ReferenceHistory,
    clock: CycleClock,
    /// CLOCK_MONOTONIC of the last healthy `ads/shape` sample.
    last_shape_ns: Option<u64>,
    /// What the last status said of it.
    was_sensing: Option<bool>,
    /// The samples handed to the schemes, at the scenario's ADS rate.
    shape_rate: ShapeRate,
    lease_reply: Option<msgs::commanding::PendingLease>,
    start_ns: u64,
    cycles: u64,
    seq: u64,
}

impl Cycle {
    pub fn new(
        name: msgs::InstanceName,
        primary: bool,
        kind: Scheme,
        cal: Calibration,
        gains: Gains,
        dt_s: f64,
    ) -> Self {
        Self {
            name,
            role: LeaseRole::new(name.id(), primary),
            kind,
            scheme: control::build(kind, &cal, &gains),
            cal,
            gains,
            dt_s,
            pending_switch: None,
            last_command: None,
            holder_command: None,
            travel: Default::default(),
            references: ReferenceHistory::default(),
            clock: CycleClock::default(),
            last_shape_ns: None,
            was_sensing: None,
            shape_rate: ShapeRate::new(1000.0),
            lease_reply: None,
            start_ns: node::monotonic_ns(),
            cycles: 0,
            seq: 0,
        }
    }

    /// Hands the schemes at most `rate_hz` ADS samples per second.
    pub fn with_shape_rate(mut self, rate_hz: f64) -> Self {
        self.shape_rate = ShapeRate::new(rate_hz);
        self
    }

    /// One cycle; returns how many samples it published.
    pub fn run(&mut self, ports: &Ports) -> Result<u64> {
        self.serve_switches(ports);
        let Some(state) = self.newest_state(ports) else {
            return Ok(0);
        };
        let mut published = 0;
        let measured = measured_positions(&state);
        let last = *self.last_command.get_or_insert(measured);
        for (t, a) in self.travel.iter_mut().zip(&state.axes) {
            t.observe(a.chi_in_m);
        }
        let commanding = self.follow_lease(ports, &state, measured);
        if let Some(target) = self.pending_switch.take() {
            self.switch_to(target, last);
        }
        let m = self.measurements(ports, &state);
        let (cycle_time_ns, dt_s) =
            self.clock
                .tick(state.header.sample_time_ns, state.board_time_us, self.dt_s);
        let reference = self.references.at(cycle_time_ns).unwrap_or_default();
        let cmd = self.scheme.step(&m, &reference, dt_s);
        self.last_command = Some(cmd);
        if commanding {
            published += self.publish(ports, &state, &cmd);
        }
        self.cycles += 1;
        if self.cycles % STATUS_EVERY == 1 {
            published += self.publish_status(ports);
        }
        Ok(published)
    }

    /// Takes in the references that arrived and returns the newest
    /// `motor/state` sample (the cycle's clock), if one came.
    fn newest_state(&mut self, ports: &Ports) -> Option<msgs::MotorState> {
        while let Ok(Some(r)) = ports.references.receive() {
            self.references.push(*r);
        }
        let mut latest = None;
        while let Ok(Some(s)) = ports.motor.states.receive() {
            latest = Some(*s);
        }
        latest
    }

    /// The lease role's step on this state: takes over when it became the
    /// holder, asks for the lease when it should. True while it commands.
    fn follow_lease(&mut self, ports: &Ports, state: &msgs::MotorState, measured: Command) -> bool {
        self.observe_holder(ports, state);
        self.poll_lease_reply();
        let seen = HolderSeen::of(state.io_flags);
        let decision = self
            .role
            .on_state(state.lease_instance_id, state.lease_epoch, seen);
        if decision.took_over {
            // From the old holder's command while the tendons follow it (a
            // handover); from the set-point motor-io holds otherwise (a
            // failover: the old holder's last commands may be the invalid
            // ones motor-io refused).
            let from = match seen {
                HolderSeen::Commanded => self.holder_command.unwrap_or(measured),
                HolderSeen::Holding | HolderSeen::Rejecting => held_setpoints(state),
            };
            self.scheme.take_over(&self.handover(from));
            tracing::info!(instance = %self.name, epoch = state.lease_epoch, "took the lease; commanding");
        }
        if decision.lost {
            tracing::info!(instance = %self.name, to = state.lease_instance_id, "lease handed over; now a shadow");
        }
        if decision.request_lease {
            self.request_lease(ports);
        }
        decision.command
    }

    /// At the cycle boundary: the new scheme continues from the last
    /// command (bumpless) and initialises its models from this sample.
    fn switch_to(&mut self, target: Scheme, last: Command) {
        self.scheme = control::build(target, &self.cal, &self.gains);
        self.scheme.take_over(&self.handover(last));
        self.kind = target;
        tracing::info!(instance = %self.name, scheme = %target, "switched");
    }

    /// What a scheme taking over from `command` inherits.
    fn handover(&self, command: Command) -> Handover {
        Handover {
            command,
            travel: self.travel,
        }
    }

    /// What the scheme may know this cycle.
    fn measurements(&mut self, ports: &Ports, state: &msgs::MotorState) -> Measurements {
        Measurements {
            time_s: state.header.sample_time_ns.saturating_sub(self.start_ns) as f64 * 1e-9,
            proximal: state.axes.map(|a| Proximal {
                chi_in_m: a.chi_in_m,
                t_in_n: a.t_in_n,
            }),
            shape: self.take_shape(ports),
            configuration: self.take_configuration(ports),
        }
    }

    /// The newest healthy `ads/shape` sample since the last cycle. A sample
    /// with a failed module is skipped: its shape rests on a stale
    /// orientation, and the schemes hold their estimates meanwhile.
    fn take_shape(&mut self, ports: &Ports) -> Option<control::Shape> {
        let mut newest = None;
        while let Ok(Some(s)) = ports.shapes.receive() {
            if s.is_healthy() {
                newest = Some(*s);
            }
        }
        let s = newest?;
        self.last_shape_ns = Some(s.header.sample_time_ns);
        if !self.shape_rate.admit(s.header.sample_time_ns as f64 * 1e-9) {
            return None;
        }
        Some(control::Shape {
            sample_time_s: s.header.sample_time_ns.saturating_sub(self.start_ns) as f64 * 1e-9,
            theta_rad: s.theta_rad,
            phi_l_rad: s.phi_l_rad,
        })
    }

    /// The newest `config/state` since the last cycle.
    fn take_configuration(&mut self, ports: &Ports) -> Option<control::Configuration> {
        let mut newest = None;
        while let Ok(Some(c)) = ports.configuration.receive() {
            newest = Some(*c);
        }
        newest
            .filter(|c| c.phi_l_rad.is_finite())
            .map(|c| control::Configuration {
                phi_l_rad: c.phi_l_rad,
                changing: c.settled == 0,
            })
    }

    /// `ads/shape` is flowing: a healthy sample within the last 100 ms.
    fn sensing(&self) -> bool {
        self.last_shape_ns
            .is_some_and(|t| node::monotonic_ns().saturating_sub(t) < 100_000_000)
    }

    /// Logs when the healthy `ads/shape` samples stop and come back (at
    /// status time: no clock read in every cycle).
    fn watch_sensing(&mut self) -> bool {
        let sensing = self.sensing();
        if self.was_sensing.is_some_and(|w| w != sensing) && self.kind.needs_shape() {
            if sensing {
                tracing::info!(instance = %self.name, scheme = %self.kind, "ads/shape is back; the scheme learns again");
            } else {
                tracing::warn!(instance = %self.name, scheme = %self.kind, "ads/shape lost: the scheme runs on its last estimates");
            }
        }
        self.was_sensing = Some(sensing);
        sensing
    }

    fn observe_holder(&mut self, ports: &Ports, state: &msgs::MotorState) {
        while let Ok(Some(c)) = ports.observed_commands.receive() {
            if c.instance_id == state.lease_instance_id && c.lease_epoch == state.lease_epoch {
                self.holder_command = Some(Command {
                    axes: c.axes.map(|a| AxisSetpoint {
                        position_m: a.position_m,
                        tension_ff_n: a.tension_ff_n,
                    }),
                });
            }
        }
    }

    fn request_lease(&mut self, ports: &Ports) {
        match ports.motor.ask_lease(self.name.id()) {
            Ok(pending) => self.lease_reply = Some(pending),
            Err(e) => tracing::warn!("{e}"),
        }
    }

    fn poll_lease_reply(&mut self) {
        let Some(pending) = &self.lease_reply else {
            return;
        };
        if let Ok(Some(grant)) = pending.receive() {
            if grant.instance_id == self.name.id() {
                self.role.granted(grant.lease_epoch);
            }
            self.lease_reply = None;
        }
    }

    fn serve_switches(&mut self, ports: &Ports) {
        while let Ok(Some(request)) = ports.switches.receive() {
            let addressed = request.instance_id == self.name.id()
                || (request.instance_id == 0 && self.role.is_active());
            if !addressed {
                continue; // another instance answers
            }
            let reply = self.switch(*request);
            let _ = request.send_copy(reply);
        }
    }

    fn switch(&mut self, request: msgs::SwitchRequest) -> msgs::SwitchReply {
        let refuse = |reason| msgs::SwitchReply {
            accepted: 0,
            reason,
        };
        if request.scheme != msgs::SwitchRequest::KEEP_SCHEME {
            match switch_target(request.scheme, self.sensing()) {
                Ok(target) => self.pending_switch = Some(target),
                Err(reason) => return refuse(reason),
            }
        }
        if request.take_lease == 1 {
            self.role.ask();
        }
        msgs::SwitchReply {
            accepted: 1,
            reason: 0,
        }
    }

    fn publish(&mut self, ports: &Ports, state: &msgs::MotorState, cmd: &Command) -> u64 {
        self.seq += 1;
        let sample = msgs::MotorCommand {
            header: msgs::Header {
                seq: self.seq,
                sample_time_ns: node::monotonic_ns(),
            },
            instance_id: self.name.id(),
            lease_epoch: self.role.epoch(),
            state_seq: state.header.seq,
            axes: cmd.axes.map(|a| msgs::MotorAxisCommand {
                position_m: a.position_m,
                tension_ff_n: a.tension_ff_n,
                mode: msgs::AxisMode::Position as u8,
            }),
        };
        u64::from(node::alloc::in_ipc(|| ports.motor.send(sample)))
    }

    fn publish_status(&mut self, ports: &Ports) -> u64 {
        let sensing = self.watch_sensing();
        let status = msgs::ControllerStatus {
            header: msgs::Header {
                seq: self.cycles / STATUS_EVERY + 1,
                sample_time_ns: node::monotonic_ns(),
            },
            instance_id: self.name.id(),
            instance_name: self.name,
            lease_epoch: self.role.epoch(),
            scheme: Scheme::ALL
                .iter()
                .position(|&s| s == self.kind)
                .unwrap_or(0) as u8,
            active: u8::from(self.role.is_active()),
            sensing: u8::from(sensing),
        };
        u64::from(node::alloc::in_ipc(|| {
            ports.status.send_copy(status).is_ok()
        }))
    }
}

/// Each cycle's time and length, from the board's own clock: the board
/// samples at its timer's instants, while the CLOCK_MONOTONIC stamps
/// `motor-io` puts on its frames jitter by a fraction of a period (two
/// processes in between). Differentiating the reference sampled at jittery
/// stamps would turn that jitter into kicks through the schemes' rate
/// terms; the board's increments do not jitter. The cycle time follows the
/// stamps slowly (clock drift) and jumps only after a long stall.
#[derive(Debug, Default, Clone, Copy)]
struct CycleClock {
    now_ns: Option<f64>,
    board_time_us: Option<u32>,
}

impl CycleClock {
    /// Share of the cycle time's error to the stamps corrected per cycle.
    const GAIN: f64 = 0.01;
    /// The most one cycle's correction may be, ns (1 % of a period).
    const MAX_SLEW_NS: f64 = 10e3;
    /// Further off than this (the board restarted, or its clock jumped):
    /// jump to the stamp. A late read by `motor-io` is not: the board's
    /// clock already says when the frame was sampled.
    const RESYNC_NS: f64 = 50e6;
    /// The range of a cycle's `dt` for the schemes: a shorter board period
    /// is a glitch, a longer one (a stall) counts as the resync threshold.
    /// Up to it, `dt` is what the board's clock says, so the reference
    /// sampled at the cycle's time moves by what it really moved in the
    /// cycle's `dt`: a `dt` capped below the stall makes the reference seem
    /// to move faster than it did, and the lead terms would kick.
    const DT_RANGE_S: (f64, f64) = (0.2e-3, Self::RESYNC_NS * 1e-9);

    /// This cycle's time (ns) and length (s); `nominal_dt_s` for the first.
    /// The time advances by the board's whole increment, even when `dt` is
    /// capped: advanced by the cap alone, the cycle time would fall behind
    /// the board's by less than the resync threshold and take seconds to
    /// catch up, the reference sampled late all the while.
    fn tick(&mut self, stamp_ns: u64, board_time_us: u32, nominal_dt_s: f64) -> (u64, f64) {
        let advance_s = match self.board_time_us.replace(board_time_us) {
            Some(last) => f64::from(board_time_us.wrapping_sub(last)) * 1e-6,
            None => nominal_dt_s,
        };
        let stamp = stamp_ns as f64;
        let next = match self.now_ns {
            Some(t) => {
                let predicted = t + advance_s * 1e9;
                let error = stamp - predicted;
                if error.abs() > Self::RESYNC_NS {
                    stamp
                } else {
                    predicted + (Self::GAIN * error).clamp(-Self::MAX_SLEW_NS, Self::MAX_SLEW_NS)
                }
            }
            None => stamp,
        };
        self.now_ns = Some(next);
        let dt_s = advance_s.clamp(Self::DT_RANGE_S.0, Self::DT_RANGE_S.1);
        (next as u64, dt_s)
    }
}

/// What `motor-io` holds: the set-point and the feed-forward it keeps.
fn held_setpoints(state: &msgs::MotorState) -> Command {
    Command {
        axes: state.axes.map(|a| AxisSetpoint {
            position_m: a.setpoint_m,
            tension_ff_n: a.tension_ff_n,
        }),
    }
}

fn measured_positions(state: &msgs::MotorState) -> Command {
    Command {
        axes: state.axes.map(|a| AxisSetpoint {
            position_m: a.chi_in_m,
            tension_ff_n: 0.0,
        }),
    }
}

/// The scheme a switch request names, or why it cannot run now.
fn switch_target(code: u8, sensing: bool) -> Result<Scheme, u8> {
    match Scheme::ALL.get(usize::from(code)) {
        None => Err(msgs::SwitchReply::UNKNOWN_SCHEME),
        Some(s) if s.needs_shape() && !sensing => Err(msgs::SwitchReply::NEEDS_SENSING),
        Some(&s) => Ok(s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cycle_times_follow_the_board_clock_not_the_jittery_stamps() {
        let mut clock = CycleClock::default();
        let mut times = vec![];
        for k in 0..2000u64 {
            // motor-io reads each frame up to 0.4 ms late.
            let jitter_ns = (k * 7919 % 400) * 1000;
            let stamp = 1_000_000_000 + k * 1_000_000 + jitter_ns;
            times.push(clock.tick(stamp, (k * 1000) as u32, 1e-3));
        }
        for w in times[1..].windows(2) {
            assert!(
                (w[1].1 - 1e-3).abs() < 1e-12,
                "dt from the board: {}",
                w[1].1
            );
            let step_ns = w[1].0 as f64 - w[0].0 as f64;
            assert!(
                (step_ns - 1e6).abs() <= CycleClock::MAX_SLEW_NS + 1.0,
                "step {step_ns} ns"
            );
        }
    }

    #[test]
    fn a_lost_frame_is_a_longer_cycle_and_a_wrapped_board_clock_is_not_a_jump() {
        let mut clock = CycleClock::default();
        clock.tick(0, u32::MAX - 499, 1e-3);
        let (_, dt) = clock.tick(1_000_000, 500, 1e-3);
        assert!((dt - 1e-3).abs() < 1e-12, "across the wrap: {dt}");
        let (_, dt) = clock.tick(3_000_000, 2500, 1e-3);
        assert!((dt - 2e-3).abs() < 1e-12, "a frame lost: {dt}");
    }

    #[test]
    fn after_a_stall_the_cycle_lasts_what_the_board_says_and_the_time_keeps_pace() {
        let mut clock = CycleClock::default();
        clock.tick(1_000_000_000, 0, 1e-3);
        clock.tick(1_001_000_000, 1_000, 1e-3);
        // 23 ms without a frame: the whole machine stalled.
        let (t, dt) = clock.tick(1_024_000_000, 24_000, 1e-3);
        assert!((dt - 23e-3).abs() < 1e-12, "dt {dt}");
        assert!((t as f64 - 1.024e9).abs() < 1e3, "cycle time {t}");
        // A stall longer than the cap on dt: the time still keeps pace.
        let (t, dt) = clock.tick(1_115_000_000, 115_000, 1e-3);
        assert!((dt - CycleClock::RESYNC_NS * 1e-9).abs() < 1e-12, "dt {dt}");
        assert!((t as f64 - 1.115e9).abs() < 1e3, "cycle time {t}");
        // The board restarted (its clock went back): the time jumps to the
        // stamp and the cycle counts as the longest one; then it goes on.
        let (t, dt) = clock.tick(1_224_000_000, 10, 1e-3);
        assert!((dt - CycleClock::RESYNC_NS * 1e-9).abs() < 1e-12, "dt {dt}");
        assert_eq!(t, 1_224_000_000);
        let (t, dt) = clock.tick(1_225_000_000, 1_010, 1e-3);
        assert!((dt - 1e-3).abs() < 1e-12, "dt {dt}");
        assert!((t as f64 - 1.225e9).abs() < 1e3, "cycle time {t}");
    }
}
