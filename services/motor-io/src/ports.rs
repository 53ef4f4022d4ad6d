//! motor-io's iceoryx2 ports, opened once at start.

use anyhow::Result;
use iceoryx2::port::{
    listener::Listener, notifier::Notifier, publisher::Publisher, server::Server,
    subscriber::Subscriber,
};
use iceoryx2::prelude::*;
use msgs::service;

type Ipc = ipc::Service;

pub struct Ports {
    pub states: Publisher<Ipc, msgs::MotorState, ()>,
    /// A state was published: the controller's cycle starts.
    pub state_ready: Notifier<Ipc>,
    commands: Subscriber<Ipc, msgs::MotorCommand, ()>,
    /// A command was published.
    pub command_ready: Listener<Ipc>,
    leases: Server<Ipc, msgs::LeaseRequest, (), msgs::LeaseGrant, ()>,
}

impl Ports {
    pub fn open(node: &Node<Ipc>) -> Result<Self> {
        Ok(Self {
            states: msgs::publisher(node, service::MOTOR_STATE)?,
            state_ready: msgs::notifier(node, service::MOTOR_STATE_READY)?,
            commands: msgs::subscriber(node, service::MOTOR_COMMAND)?,
            command_ready: msgs::listener(node, service::MOTOR_COMMAND_READY)?,
            leases: msgs::server(node, service::MOTOR_LEASE)?,
        })
    }

    /// Answers every lease request with what `grant` decides.
    pub fn serve_leases(&mut self, mut grant: impl FnMut(u64) -> msgs::LeaseGrant) {
        while let Ok(Some(request)) = self.leases.receive() {
            let _ = request.send_copy(grant(request.instance_id));
        }
    }

    /// Hands every received command to `take`; true once it said one was
    /// this cycle's answer.
    pub fn take_commands(&self, mut take: impl FnMut(&msgs::MotorCommand) -> bool) -> bool {
        let mut answered = false;
        while let Ok(Some(sample)) = self.commands.receive() {
            answered |= take(&sample);
        }
        answered
    }
}
