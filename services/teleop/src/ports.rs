//! The teleop process's ports: the device's thread, the operator's
//! commands, the system's reference and the lease grant in; the operator's
//! reference, the state, the replies and the lease requests out.

use crate::core::{DeviceNews, Inputs, Outputs, TeleopCore, COMMANDS_PER_CYCLE};
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::client::Client;
use iceoryx2::port::{publisher::Publisher, server::Server, subscriber::Subscriber};
use iceoryx2::prelude::*;
use msgs::service;
use std::sync::mpsc::Receiver;

type Ipc = ipc::Service;
type CommandRequest = ActiveRequest<Ipc, msgs::TeleopCommand, (), msgs::TeleopReply, ()>;
type PendingGrant = PendingResponse<Ipc, msgs::LeaseRequest, (), msgs::LeaseGrant, ()>;

pub struct Ports {
    device: Receiver<DeviceNews>,
    /// Readable when the device's thread sent news.
    pub device_ready: crate::device::Ready,
    references: Subscriber<Ipc, msgs::Reference, ()>,
    operator: Publisher<Ipc, msgs::OperatorReference, ()>,
    operator_ready: iceoryx2::port::notifier::Notifier<Ipc>,
    states: Publisher<Ipc, msgs::TeleopState, ()>,
    commands: Server<Ipc, msgs::TeleopCommand, (), msgs::TeleopReply, ()>,
    open_commands: Vec<CommandRequest>,
    lease: Client<Ipc, msgs::LeaseRequest, (), msgs::LeaseGrant, ()>,
    pending_grant: Option<PendingGrant>,
}

impl Ports {
    pub fn open(
        node: &Node<Ipc>,
        (device, device_ready): (Receiver<DeviceNews>, crate::device::Ready),
    ) -> Result<Self, msgs::PortError> {
        Ok(Self {
            device,
            device_ready,
            references: msgs::subscriber(node, service::REFERENCE)?,
            operator: msgs::publisher(node, service::OPERATOR_REFERENCE)?,
            operator_ready: msgs::notifier(node, service::OPERATOR_REFERENCE_READY)?,
            states: msgs::publisher(node, service::TELEOP_STATE)?,
            commands: msgs::server(node, service::TELEOP_COMMAND)?,
            open_commands: Vec::with_capacity(COMMANDS_PER_CYCLE),
            lease: msgs::client(node, service::REFERENCE_LEASE)?,
            pending_grant: None,
        })
    }
}

impl node::Ports<TeleopCore> for Ports {
    fn read(&mut self, inputs: &mut Inputs) {
        inputs.news.clear();
        while inputs.news.len() < inputs.news.capacity() {
            let Ok(news) = self.device.try_recv() else {
                break;
            };
            let _ = inputs.news.try_push(news);
        }
        inputs.commands.clear();
        while self.open_commands.len() < COMMANDS_PER_CYCLE {
            let Ok(Some(request)) = self.commands.receive() else {
                break;
            };
            let _ = inputs.commands.try_push(request.command);
            self.open_commands.push(request);
        }
        while let Ok(Some(r)) = self.references.receive() {
            inputs.reference = Some(*r);
        }
        inputs.grant = self
            .pending_grant
            .as_ref()
            .and_then(|p| p.receive().ok().flatten().map(|g| *g));
        if inputs.grant.is_some() {
            self.pending_grant = None;
        }
    }

    fn write(&mut self, outputs: &Outputs) {
        for (request, reply) in self.open_commands.drain(..).zip(outputs.replies.iter()) {
            let _ = request.send_copy(*reply);
        }
        if let Some(instance_id) = outputs.lease_request {
            match self.lease.send_copy(msgs::LeaseRequest { instance_id }) {
                // A give-back's grant is not waited for.
                Ok(pending) if instance_id != 0 => self.pending_grant = Some(pending),
                Ok(_) => {}
                Err(e) => tracing::warn!("asking reference for its lease: {e:?}"),
            }
        }
        if let Some(o) = outputs.operator {
            if self.operator.send_copy(o).is_ok() {
                let _ = self.operator_ready.notify();
            }
        }
        if let Some(s) = outputs.state {
            let _ = self.states.send_copy(s);
        }
    }
}
