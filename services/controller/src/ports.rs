//! The controller's iceoryx2 ports, opened once at start.

use anyhow::Result;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::{server::Server, subscriber::Subscriber};
use iceoryx2::prelude::*;
use msgs::service;

type Ipc = ipc::Service;

pub struct Ports {
    /// `motor/state` in, `motor/command` out, the lease.
    pub motor: msgs::commanding::CommandPorts,
    pub references: Subscriber<Ipc, msgs::Reference, ()>,
    /// The angle-detecting system's samples (adaptive and mixed need them).
    pub shapes: Subscriber<Ipc, msgs::AdsShape, ()>,
    /// The change detector's view: the mixed scheme follows a change at
    /// the ADS's full rate while it is under way.
    pub configuration: Subscriber<Ipc, msgs::ConfigState, ()>,
    /// What the lease holder commands: a shadow takes over from it.
    pub observed_commands: Subscriber<Ipc, msgs::MotorCommand, ()>,
    pub status: Publisher<Ipc, msgs::ControllerStatus, ()>,
    pub switches: Server<Ipc, msgs::SwitchRequest, (), msgs::SwitchReply, ()>,
}

impl Ports {
    pub fn open(node: &Node<Ipc>) -> Result<Self> {
        Ok(Self {
            motor: msgs::commanding::CommandPorts::open(node)?,
            references: msgs::subscriber(node, service::REFERENCE)?,
            shapes: msgs::subscriber(node, service::ADS_SHAPE)?,
            configuration: msgs::subscriber(node, service::CONFIG_STATE)?,
            observed_commands: msgs::subscriber(node, service::MOTOR_COMMAND)?,
            status: msgs::publisher(node, service::CONTROLLER_STATUS)?,
            switches: msgs::server(node, service::CONTROLLER_SWITCH)?,
        })
    }
}
