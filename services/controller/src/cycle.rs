//! One control cycle, run when a `motor/state` sample arrives: switch
//! requests, the lease role, the scheme's step, the command.

use crate::ports::Ports;
use crate::role::LeaseRole;
use anyhow::Result;
use control::{AxisSetpoint, Calibration, Command, Controller, Gains, Measurements, Proximal};
use control::{Reference, Scheme};
use iceoryx2::pending_response::PendingResponse;
use iceoryx2::prelude::*;

/// `controller/status` goes out every this many cycles (10 Hz at 1 kHz).
const STATUS_EVERY: u64 = 100;

type LeaseReply = PendingResponse<ipc::Service, msgs::LeaseRequest, (), msgs::LeaseGrant, ()>;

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
    reference: Reference,
    lease_reply: Option<LeaseReply>,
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
            scheme: control::build(kind, &cal, &gains, dt_s),
            cal,
            gains,
            dt_s,
            pending_switch: None,
            last_command: None,
            holder_command: None,
            reference: Reference::default(),
            lease_reply: None,
            start_ns: node::monotonic_ns(),
            cycles: 0,
            seq: 0,
        }
    }

    pub fn run(&mut self, ports: &Ports) -> Result<()> {
        self.serve_switches(ports);
        while let Ok(Some(r)) = ports.references.receive() {
            self.reference = Reference {
                chi_ref_m: r.chi_ref_m,
                chi_ref_rate_m_per_s: r.chi_ref_rate_m_per_s,
            };
        }
        let mut latest = None;
        while let Ok(Some(s)) = ports.states.receive() {
            latest = Some(*s);
        }
        let Some(state) = latest else {
            return Ok(());
        };
        self.observe_holder(ports, &state);
        self.poll_lease_reply();
        let decision = self.role.on_state(
            state.lease_instance_id,
            state.lease_epoch,
            state.io_flags & msgs::MotorState::HOLDING != 0,
        );
        let measured = measured_positions(&state);
        let last = *self.last_command.get_or_insert(measured);
        if decision.took_over {
            let from = self.holder_command.unwrap_or(measured);
            self.scheme.take_over(&from);
            tracing::info!(instance = %self.name, epoch = state.lease_epoch, "took the lease; commanding");
        }
        if decision.lost {
            tracing::info!(instance = %self.name, to = state.lease_instance_id, "lease handed over; now a shadow");
        }
        if decision.request_lease {
            self.request_lease(ports);
        }
        if let Some(target) = self.pending_switch.take() {
            // At the cycle boundary: the new scheme continues from the last
            // command (bumpless) and initialises its models from this sample.
            self.scheme = control::build(target, &self.cal, &self.gains, self.dt_s);
            self.scheme.take_over(&last);
            self.kind = target;
            tracing::info!(instance = %self.name, scheme = %target, "switched");
        }
        let m = Measurements {
            time_s: state.header.sample_time_ns.saturating_sub(self.start_ns) as f64 * 1e-9,
            proximal: state.axes.map(|a| Proximal {
                chi_in_m: a.chi_in_m,
                t_in_n: a.t_in_n,
            }),
            shape: None,
        };
        let cmd = self.scheme.step(&m, &self.reference, self.dt_s);
        self.last_command = Some(cmd);
        if decision.command {
            self.publish(ports, &state, &cmd);
        }
        self.cycles += 1;
        if self.cycles % STATUS_EVERY == 1 {
            self.publish_status(ports);
        }
        Ok(())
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
        let request = msgs::LeaseRequest {
            instance_id: self.name.id(),
        };
        match ports.lease.send_copy(request) {
            Ok(pending) => self.lease_reply = Some(pending),
            Err(e) => tracing::warn!("lease request: {e:?}"),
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
            match switch_target(request.scheme) {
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

    fn publish(&mut self, ports: &Ports, state: &msgs::MotorState, cmd: &Command) {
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
        if let Ok(s) = ports.commands.loan_uninit() {
            let _ = s.write_payload(sample).send();
        }
    }

    fn publish_status(&self, ports: &Ports) {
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
        };
        if let Ok(s) = ports.status.loan_uninit() {
            let _ = s.write_payload(status).send();
        }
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

/// The scheme a switch request names, or why it cannot run here.
fn switch_target(code: u8) -> Result<Scheme, u8> {
    match Scheme::ALL.get(usize::from(code)) {
        None => Err(msgs::SwitchReply::UNKNOWN_SCHEME),
        Some(Scheme::Adaptive | Scheme::Mixed) => Err(msgs::SwitchReply::NEEDS_SENSING),
        Some(&s) => Ok(s),
    }
}
