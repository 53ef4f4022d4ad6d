//! The controller's iceoryx2 ports, opened once at start: each cycle reads
//! everything that arrived into the core's inputs, and sends what it
//! decided.

use anyhow::Result;
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::{server::Server, subscriber::Subscriber};
use iceoryx2::prelude::*;
use motor_path::controller::{Inputs, Outputs};
use motor_path::ControllerCore;
use msgs::service;

type Ipc = ipc::Service;
type SwitchRequest = ActiveRequest<Ipc, msgs::SwitchRequest, (), msgs::SwitchReply, ()>;

pub struct Ports {
    /// `motor/state` in, `motor/command` out, the lease.
    pub motor: msgs::commanding::CommandPorts,
    references: Subscriber<Ipc, msgs::Reference, ()>,
    /// The angle-detecting system's samples (adaptive and mixed need them).
    pub shapes: Subscriber<Ipc, msgs::AdsShape, ()>,
    /// The change detector's view: the mixed scheme follows a change at
    /// the ADS's full rate while it is under way.
    configuration: Subscriber<Ipc, msgs::ConfigState, ()>,
    /// What the lease holder commands: a shadow takes over from it.
    observed_commands: Subscriber<Ipc, msgs::MotorCommand, ()>,
    status: Publisher<Ipc, msgs::ControllerStatus, ()>,
    switches: Server<Ipc, msgs::SwitchRequest, (), msgs::SwitchReply, ()>,
    /// This cycle's switch requests, answered in its write.
    open_switches: Vec<SwitchRequest>,
    instance_id: u64,
    lease_reply: Option<msgs::commanding::PendingLease>,
    published: u64,
}

impl Ports {
    pub fn open(node: &Node<Ipc>, name: msgs::InstanceName) -> Result<Self> {
        Ok(Self {
            motor: msgs::commanding::CommandPorts::open(node)?,
            references: msgs::subscriber(node, service::REFERENCE)?,
            shapes: msgs::subscriber(node, service::ADS_SHAPE)?,
            configuration: msgs::subscriber(node, service::CONFIG_STATE)?,
            observed_commands: msgs::subscriber(node, service::MOTOR_COMMAND)?,
            status: msgs::publisher(node, service::CONTROLLER_STATUS)?,
            switches: msgs::server(node, service::CONTROLLER_SWITCH)?,
            open_switches: Vec::with_capacity(Inputs::default().switches.capacity()),
            instance_id: name.id(),
            lease_reply: None,
            published: 0,
        })
    }

    fn read_switches(&mut self, inputs: &mut Inputs) {
        while let Ok(Some(request)) = self.switches.receive() {
            // Beyond a cycle's room the request goes unanswered, and the
            // client's wait says so.
            if inputs.switches.try_push(*request).is_ok() {
                self.open_switches.push(request);
            }
        }
    }

    fn read_lease_grant(&mut self) -> Option<msgs::LeaseGrant> {
        let grant = *self.lease_reply.as_ref()?.receive().ok()??;
        self.lease_reply = None;
        Some(grant)
    }
}

/// The newest sample on `port`, of those `keep` accepts.
fn newest<T: std::fmt::Debug + Copy + ZeroCopySend>(
    port: &Subscriber<Ipc, T, ()>,
    keep: impl Fn(&T) -> bool,
) -> Option<T> {
    let mut newest = None;
    while let Ok(Some(s)) = port.receive() {
        if keep(&s) {
            newest = Some(*s);
        }
    }
    newest
}

impl node::Ports<ControllerCore> for Ports {
    fn read(&mut self, inputs: &mut Inputs) {
        inputs.clear();
        self.read_switches(inputs);
        while let Ok(Some(r)) = self.references.receive() {
            inputs.references.push_newest(*r);
        }
        inputs.state = newest(&self.motor.states, |_| true);
        inputs.shape = newest(&self.shapes, msgs::AdsShape::is_healthy);
        inputs.configuration = newest(&self.configuration, |_| true);
        while let Ok(Some(c)) = self.observed_commands.receive() {
            inputs.observed_commands.push_newest(*c);
        }
        inputs.lease_grant = self.read_lease_grant();
    }

    fn write(&mut self, outputs: &Outputs) {
        self.published = 0;
        for (request, reply) in self.open_switches.drain(..).zip(&outputs.switch_replies) {
            if let Some(reply) = reply {
                let _ = request.send_copy(*reply);
            }
        }
        if outputs.request_lease {
            match self.motor.ask_lease(self.instance_id) {
                Ok(pending) => self.lease_reply = Some(pending),
                Err(e) => tracing::warn!("{e}"),
            }
        }
        if let Some(mut command) = outputs.command {
            command.header.sample_time_ns = node::monotonic_ns();
            self.published += u64::from(node::alloc::in_ipc(|| self.motor.send(command)));
        }
        if let Some(status) = outputs.status {
            let sent = node::alloc::in_ipc(|| self.status.send_copy(status).is_ok());
            self.published += u64::from(sent);
        }
    }

    fn published(&self) -> u64 {
        self.published
    }
}
