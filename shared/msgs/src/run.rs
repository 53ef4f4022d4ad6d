//! Following the experiment's runs: a service that works in scenario time
//! (the reference, the simulated rig) starts on its `--epoch-ns` and takes
//! up each later run that `experiment/run` announces.

use crate::{service, subscriber, PortError, RunStart};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::service::ipc::Service as Ipc;

pub struct RunFollower {
    runs: Subscriber<Ipc, RunStart, ()>,
    epoch_ns: u64,
}

impl RunFollower {
    pub fn open(node: &iceoryx2::node::Node<Ipc>, epoch_ns: u64) -> Result<Self, PortError> {
        Ok(Self {
            runs: subscriber(node, service::EXPERIMENT_RUN)?,
            epoch_ns,
        })
    }

    /// Time 0 of the run followed now, CLOCK_MONOTONIC ns.
    pub fn epoch_ns(&self) -> u64 {
        self.epoch_ns
    }

    /// The newest announced run, if it is not the one followed: its epoch,
    /// followed from now on.
    pub fn poll(&mut self) -> Option<u64> {
        let mut newest = None;
        while let Ok(Some(start)) = self.runs.receive() {
            newest = Some(start.epoch_ns);
        }
        let epoch_ns = newest.filter(|&e| e != self.epoch_ns)?;
        self.epoch_ns = epoch_ns;
        Some(epoch_ns)
    }
}
