//! The controller's core: one cycle per `motor/state` sample. Switch
//! requests, the lease role, the scheme's step and the command, decided
//! from what the cycle read; the `controller` service reads and writes its
//! ports around it, and the offline experiment wires it to the plant.

mod clock;
mod inputs;
pub mod reference_history;
pub mod role;

pub use inputs::{Inputs, Outputs};

use clock::CycleClock;
use control::shape_rate::ShapeRate;
use control::{
    AxisSetpoint, Command, Controller, Handover, Measurements, Proximal, Scheme, Schemes, Travel,
    DOFS,
};
use reference_history::ReferenceHistory;
use role::{HolderSeen, LeaseRole};

/// `controller/status` goes out every this many cycles (10 Hz at 1 kHz).
const STATUS_EVERY: u64 = 100;
/// `ads/shape` counts as flowing while its newest healthy sample is at
/// most this old.
const SENSING_WITHIN_NS: u64 = 100_000_000;

/// What one controller instance is.
#[derive(Debug, Clone, Copy)]
pub struct Identity {
    pub name: msgs::InstanceName,
    /// Asks for the lease at start (a standby waits to be asked or for the
    /// active instance to fall silent).
    pub primary: bool,
}

pub struct ControllerCore {
    name: msgs::InstanceName,
    role: LeaseRole,
    scheme: Box<dyn Controller>,
    /// What a scheme switched in is built from.
    schemes: Schemes,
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
    /// The newest healthy `ads/shape` and `config/state` not yet handed to
    /// the scheme (they may arrive in a wake-up without a state).
    shape: Option<msgs::AdsShape>,
    configuration: Option<msgs::ConfigState>,
    /// CLOCK_MONOTONIC when the last healthy `ads/shape` sample came.
    last_shape_ns: Option<u64>,
    /// What the last status said of it.
    was_sensing: Option<bool>,
    /// The samples handed to the schemes, at the scenario's ADS rate.
    shape_rate: ShapeRate,
    /// Time 0 of [`Measurements::time_s`], CLOCK_MONOTONIC ns.
    start_ns: u64,
    cycles: u64,
    seq: u64,
}

impl ControllerCore {
    /// Runs `scheme`, switched at runtime to one of `schemes`, with a
    /// nominal cycle of `dt_s`; measurement time 0 is CLOCK_MONOTONIC
    /// `start_ns`.
    pub fn new(
        identity: Identity,
        schemes: Schemes,
        scheme: Box<dyn Controller>,
        dt_s: f64,
        start_ns: u64,
    ) -> Self {
        Self {
            name: identity.name,
            role: LeaseRole::new(identity.name.id(), identity.primary),
            scheme,
            schemes,
            dt_s,
            pending_switch: None,
            last_command: None,
            holder_command: None,
            travel: Default::default(),
            references: ReferenceHistory::default(),
            clock: CycleClock::default(),
            shape: None,
            configuration: None,
            last_shape_ns: None,
            was_sensing: None,
            shape_rate: ShapeRate::new(1000.0),
            start_ns,
            cycles: 0,
            seq: 0,
        }
    }

    /// Hands the schemes at most `rate_hz` ADS samples per second.
    pub fn with_shape_rate(mut self, rate_hz: f64) -> Self {
        self.shape_rate = ShapeRate::new(rate_hz);
        self
    }

    /// The scheme running.
    pub fn scheme(&self) -> Scheme {
        self.scheme.scheme()
    }

    /// The scheme's last command (sent or, as a shadow, not).
    pub fn last_command(&self) -> Option<Command> {
        self.last_command
    }

    /// One cycle at CLOCK_MONOTONIC `now_ns`.
    pub fn cycle(&mut self, now_ns: u64, inputs: &Inputs, out: &mut Outputs) {
        out.clear();
        for request in &inputs.switches {
            let reply = self.serve_switch(now_ns, request);
            // As many replies as requests fit: both buffers hold 8.
            let _ = out.switch_replies.try_push(reply);
        }
        for r in &inputs.references {
            self.references.push(*r);
        }
        if let Some(g) = inputs
            .lease_grant
            .filter(|g| g.instance_id == self.name.id())
        {
            self.role.granted(g.lease_epoch);
        }
        self.shape = inputs.shape.or(self.shape);
        self.configuration = inputs.configuration.or(self.configuration);
        let Some(state) = &inputs.state else {
            return;
        };
        self.observe_holder(&inputs.observed_commands, state);
        self.on_state(now_ns, state, out);
        self.cycles += 1;
        if self.cycles % STATUS_EVERY == 1 {
            out.status = Some(self.status(now_ns));
        }
    }

    fn on_state(&mut self, now_ns: u64, state: &msgs::MotorState, out: &mut Outputs) {
        let measured = measured_positions(state);
        let last = *self.last_command.get_or_insert(measured);
        for (t, a) in self.travel.iter_mut().zip(&state.axes) {
            t.observe(a.chi_in_m);
        }
        let commanding = self.follow_lease(state, measured, out);
        if let Some(target) = self.pending_switch.take() {
            self.switch_to(target, last);
        }
        let m = self.measurements(now_ns, state);
        let (cycle_time_ns, dt_s) =
            self.clock
                .tick(state.header.sample_time_ns, state.board_time_us, self.dt_s);
        let reference = self.references.at(cycle_time_ns).unwrap_or_default();
        let cmd = self.scheme.step(&m, &reference, dt_s);
        self.last_command = Some(cmd);
        if commanding {
            let input_ns = self.references.input_ns_at(cycle_time_ns);
            out.command = Some(self.command(state, &cmd, input_ns));
        }
    }

    /// The lease role's step on this state: takes over when it became the
    /// holder, asks for the lease when it should. True while it commands.
    fn follow_lease(
        &mut self,
        state: &msgs::MotorState,
        measured: Command,
        out: &mut Outputs,
    ) -> bool {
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
        out.request_lease = decision.request_lease;
        decision.command
    }

    /// At the cycle boundary: the new scheme continues from the last
    /// command (bumpless) and initialises its models from this sample.
    fn switch_to(&mut self, target: Scheme, last: Command) {
        self.scheme = self.schemes.build(target);
        self.scheme.take_over(&self.handover(last));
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
    fn measurements(&mut self, now_ns: u64, state: &msgs::MotorState) -> Measurements {
        Measurements {
            time_s: self.seconds(state.header.sample_time_ns),
            proximal: state.axes.map(|a| Proximal {
                chi_in_m: a.chi_in_m,
                t_in_n: a.t_in_n,
            }),
            shape: self.take_shape(now_ns),
            configuration: self.take_configuration(),
        }
    }

    fn seconds(&self, monotonic_ns: u64) -> f64 {
        monotonic_ns.saturating_sub(self.start_ns) as f64 * 1e-9
    }

    /// The newest healthy `ads/shape` sample since the last cycle, when the
    /// ADS rate admits it. A sample with a failed module never gets here:
    /// its shape rests on a stale orientation, and the schemes hold their
    /// estimates meanwhile.
    fn take_shape(&mut self, now_ns: u64) -> Option<control::Shape> {
        let s = self.shape.take().filter(msgs::AdsShape::is_healthy)?;
        self.last_shape_ns = Some(now_ns);
        if !self.shape_rate.admit(s.header.sample_time_ns as f64 * 1e-9) {
            return None;
        }
        Some(control::Shape {
            sample_time_s: self.seconds(s.header.sample_time_ns),
            theta_rad: s.theta_rad,
            phi_l_rad: s.phi_l_rad,
        })
    }

    /// The newest `config/state` since the last cycle.
    fn take_configuration(&mut self) -> Option<control::Configuration> {
        self.configuration
            .take()
            .filter(|c| c.phi_l_rad.is_finite())
            .map(|c| control::Configuration {
                phi_l_rad: c.phi_l_rad,
                changing: c.settled == 0,
            })
    }

    /// `ads/shape` is flowing: a healthy sample came within the last 100 ms.
    fn sensing(&self, now_ns: u64) -> bool {
        self.last_shape_ns
            .is_some_and(|t| now_ns.saturating_sub(t) < SENSING_WITHIN_NS)
    }

    /// Logs when the healthy `ads/shape` samples stop and come back (at
    /// status time, not in every cycle).
    fn watch_sensing(&mut self, now_ns: u64) -> bool {
        let sensing = self.sensing(now_ns);
        let kind = self.scheme();
        if self.was_sensing.is_some_and(|w| w != sensing) && kind.needs_shape() {
            if sensing {
                tracing::info!(instance = %self.name, scheme = %kind, "ads/shape is back; the scheme learns again");
            } else {
                tracing::warn!(instance = %self.name, scheme = %kind, "ads/shape lost: the scheme runs on its last estimates");
            }
        }
        self.was_sensing = Some(sensing);
        sensing
    }

    /// The lease holder's newest command answering this state's lease.
    fn observe_holder(&mut self, observed: &[msgs::MotorCommand], state: &msgs::MotorState) {
        let holder = observed.iter().rev().find(|c| {
            c.instance_id == state.lease_instance_id && c.lease_epoch == state.lease_epoch
        });
        if let Some(c) = holder {
            self.holder_command = Some(Command { axes: c.axes });
        }
    }

    /// The answer to `request`; `None` when another instance answers it.
    fn serve_switch(
        &mut self,
        now_ns: u64,
        request: &msgs::SwitchRequest,
    ) -> Option<msgs::SwitchReply> {
        let addressed = request.instance_id == self.name.id()
            || (request.instance_id == 0 && self.role.is_active());
        if !addressed {
            return None;
        }
        let refuse = |reason| msgs::SwitchReply {
            accepted: 0,
            reason,
        };
        if request.scheme != msgs::SwitchRequest::KEEP_SCHEME {
            match switch_target(request.scheme, self.sensing(now_ns)) {
                Ok(target) => self.pending_switch = Some(target),
                Err(reason) => return Some(refuse(reason)),
            }
        }
        if request.take_lease == 1 {
            self.role.ask();
        }
        Some(msgs::SwitchReply {
            accepted: 1,
            reason: 0,
        })
    }

    /// `motor/command` answering `state`; the ports stamp it when sent.
    fn command(
        &mut self,
        state: &msgs::MotorState,
        cmd: &Command,
        input_ns: u64,
    ) -> msgs::MotorCommand {
        self.seq += 1;
        msgs::MotorCommand {
            header: msgs::Header {
                seq: self.seq,
                sample_time_ns: 0,
            },
            instance_id: self.name.id(),
            lease_epoch: self.role.epoch(),
            state_seq: state.header.seq,
            input_ns,
            axes: cmd.axes,
        }
    }

    fn status(&mut self, now_ns: u64) -> msgs::ControllerStatus {
        let sensing = self.watch_sensing(now_ns);
        let kind = self.scheme();
        msgs::ControllerStatus {
            header: msgs::Header {
                seq: self.cycles / STATUS_EVERY + 1,
                sample_time_ns: now_ns,
            },
            instance_id: self.name.id(),
            instance_name: self.name,
            lease_epoch: self.role.epoch(),
            scheme: kind.code(),
            active: u8::from(self.role.is_active()),
            sensing: u8::from(sensing),
        }
    }
}

impl node::shell::Core for ControllerCore {
    type Inputs = Inputs;
    type Outputs = Outputs;

    fn step(&mut self, now_ns: u64, inputs: &Inputs, outputs: &mut Outputs) {
        self.cycle(now_ns, inputs, outputs);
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
