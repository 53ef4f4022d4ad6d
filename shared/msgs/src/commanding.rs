//! The ports of whoever commands the motors (a controller instance, the
//! calibration bench, a fault injector): `motor/state` and its event in,
//! `motor/command` and its event out, and the `motor/lease` client.

use crate::{client, listener, notifier, publisher, service, subscriber, PortError};
use crate::{AxisSetpoint, Header, LeaseGrant, LeaseRequest, MotorCommand, MotorState};
use iceoryx2::node::Node;
use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::{client::Client, listener::Listener, notifier::Notifier};
use iceoryx2::port::{publisher::Publisher, subscriber::Subscriber};
use iceoryx2::service::ipc::Service as Ipc;

pub struct CommandPorts {
    pub states: Subscriber<Ipc, MotorState, ()>,
    /// `motor-io` published a state: a cycle starts.
    pub state_ready: Listener<Ipc>,
    pub commands: Publisher<Ipc, MotorCommand, ()>,
    pub command_ready: Notifier<Ipc>,
    pub lease: Client<Ipc, LeaseRequest, (), LeaseGrant, ()>,
}

/// Why the lease was not had.
#[derive(Debug, thiserror::Error)]
pub enum LeaseError {
    #[error("motor/lease request: {0}")]
    Request(String),
    #[error("motor/lease: {0}")]
    Receive(String),
    #[error("motor-io granted the lease to instance {0}")]
    GrantedToOther(u64),
    #[error("motor-io did not grant the lease in time: is it running?")]
    Timeout,
    /// The caller's own check ended the wait (its message).
    #[error("{0}")]
    Ended(String),
}

/// A lease request on its way; `motor-io` answers at its next cycle.
pub type PendingLease = PendingResponse<Ipc, LeaseRequest, (), LeaseGrant, ()>;

impl CommandPorts {
    pub fn open(node: &Node<Ipc>) -> Result<Self, PortError> {
        Ok(Self {
            states: subscriber(node, service::MOTOR_STATE)?,
            state_ready: listener(node, service::MOTOR_STATE_READY)?,
            commands: publisher(node, service::MOTOR_COMMAND)?,
            command_ready: notifier(node, service::MOTOR_COMMAND_READY)?,
            lease: client(node, service::MOTOR_LEASE)?,
        })
    }

    /// Asks `motor-io` for the lease for `instance_id`.
    pub fn ask_lease(&self, instance_id: u64) -> Result<PendingLease, LeaseError> {
        self.lease
            .send_copy(LeaseRequest { instance_id })
            .map_err(|e| LeaseError::Request(format!("{e:?}")))
    }

    /// Asks for the lease and waits for `motor-io`'s grant until
    /// `deadline`, calling `alive` between polls (its error ends the wait:
    /// a service died, or this process was told to stop); the epoch.
    pub fn take_lease<E: std::fmt::Display>(
        &self,
        instance_id: u64,
        deadline: std::time::Instant,
        mut alive: impl FnMut() -> Result<(), E>,
    ) -> Result<u64, LeaseError> {
        let pending = self.ask_lease(instance_id)?;
        loop {
            alive().map_err(|e| LeaseError::Ended(e.to_string()))?;
            if let Some(grant) = pending
                .receive()
                .map_err(|e| LeaseError::Receive(format!("{e:?}")))?
            {
                if grant.instance_id == instance_id {
                    return Ok(grant.lease_epoch);
                }
                return Err(LeaseError::GrantedToOther(grant.instance_id));
            }
            if std::time::Instant::now() > deadline {
                return Err(LeaseError::Timeout);
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }

    /// Publishes `command` and wakes `motor-io`, which is waiting for it.
    pub fn send(&self, command: MotorCommand) -> bool {
        let sent = self.commands.send_copy(command).is_ok();
        let _ = self.command_ready.notify();
        sent
    }
}

/// A position command (no feed-forward) answering `state`.
pub fn position_command(
    state: &MotorState,
    from: (u64, u64),
    seq: u64,
    sample_time_ns: u64,
    positions_m: [f64; crate::DOFS],
) -> MotorCommand {
    let axis = |position_m| AxisSetpoint {
        position_m,
        tension_ff_n: 0.0,
    };
    MotorCommand {
        header: Header {
            seq,
            sample_time_ns,
        },
        instance_id: from.0,
        lease_epoch: from.1,
        state_seq: state.header.seq,
        input_ns: 0,
        axes: positions_m.map(axis),
    }
}
