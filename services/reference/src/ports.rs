//! The reference generator's ports: the experiment's runs in, `reference`
//! out.

use crate::generator::{Generator, Inputs};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;

pub struct Ports {
    pub runs: msgs::run::RunFollower,
    references: Publisher<ipc::Service, msgs::Reference, ()>,
}

impl Ports {
    pub fn open(node: &Node<ipc::Service>, epoch_ns: u64) -> Result<Self, msgs::PortError> {
        Ok(Self {
            runs: msgs::run::RunFollower::open(node, epoch_ns)?,
            references: msgs::publisher(node, msgs::service::REFERENCE)?,
        })
    }
}

impl node::Ports<Generator> for Ports {
    fn read(&mut self, next_run: &mut Inputs) {
        *next_run = self.runs.poll();
    }

    fn write(&mut self, reference: &msgs::Reference) {
        if let Ok(s) = self.references.loan_uninit() {
            let _ = s.write_payload(*reference).send();
        }
    }
}
