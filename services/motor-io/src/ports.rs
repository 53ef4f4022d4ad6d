//! motor-io's iceoryx2 ports, opened once at start, and what it serves on
//! them: the lease and the commands.

use anyhow::Result;
use guard::{CommandGuard, Lease};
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
    /// Leases granted so far: each grant's epoch.
    lease_epoch: u64,
}

impl Ports {
    pub fn open(node: &Node<Ipc>) -> Result<Self> {
        Ok(Self {
            states: msgs::publisher(node, service::MOTOR_STATE)?,
            state_ready: msgs::notifier(node, service::MOTOR_STATE_READY)?,
            commands: msgs::subscriber(node, service::MOTOR_COMMAND)?,
            command_ready: msgs::listener(node, service::MOTOR_COMMAND_READY)?,
            leases: msgs::server(node, service::MOTOR_LEASE)?,
            lease_epoch: 0,
        })
    }

    /// Grants the lease to every requester in turn: the last one holds it.
    pub fn serve_leases(&mut self, guard: &mut CommandGuard) {
        while let Ok(Some(request)) = self.leases.receive() {
            self.lease_epoch += 1;
            let lease = Lease {
                instance_id: request.instance_id,
                epoch: self.lease_epoch,
            };
            guard.grant(lease);
            tracing::info!(
                instance = lease.instance_id,
                epoch = lease.epoch,
                "lease granted"
            );
            let _ = request.send_copy(msgs::LeaseGrant {
                instance_id: lease.instance_id,
                lease_epoch: lease.epoch,
            });
        }
    }

    /// Hands every received command to the guard; true once the lease
    /// holder's answer to state sample `seq` was accepted.
    pub fn take_commands(&self, guard: &mut CommandGuard, now_s: f64, seq: u64) -> bool {
        let mut answered = false;
        while let Ok(Some(sample)) = self.commands.receive() {
            match guard.accept(now_s, &crate::link::to_guard(&sample)) {
                Ok(()) => answered |= sample.state_seq == seq,
                // Counted, reported in `motor/state`, logged per episode.
                Err(why) => tracing::debug!("command refused: {why}"),
            }
        }
        answered
    }
}
