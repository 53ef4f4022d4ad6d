//! The reference process's ports: the experiment's runs, the operator's
//! reference and the lease requests in; `reference` and the grants out.

use crate::core::{Inputs, Outputs, ReferenceCore};
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::port::{publisher::Publisher, server::Server, subscriber::Subscriber};
use iceoryx2::prelude::*;
use msgs::service;

type Ipc = ipc::Service;
type LeaseRequest = ActiveRequest<Ipc, msgs::LeaseRequest, (), msgs::LeaseGrant, ()>;

pub struct Ports {
    pub runs: msgs::run::RunFollower,
    references: Publisher<Ipc, msgs::Reference, ()>,
    operator: Subscriber<Ipc, msgs::OperatorReference, ()>,
    /// Wakes the loop when the operator's reference arrives.
    pub operator_ready: iceoryx2::port::listener::Listener<Ipc>,
    leases: Server<Ipc, msgs::LeaseRequest, (), msgs::LeaseGrant, ()>,
    /// This cycle's lease requests, answered in its write.
    open_requests: Vec<LeaseRequest>,
}

impl Ports {
    pub fn open(node: &Node<Ipc>, epoch_ns: u64) -> Result<Self, msgs::PortError> {
        Ok(Self {
            runs: msgs::run::RunFollower::open(node, epoch_ns)?,
            references: msgs::publisher(node, service::REFERENCE)?,
            operator: msgs::subscriber(node, service::OPERATOR_REFERENCE)?,
            operator_ready: msgs::listener(node, service::OPERATOR_REFERENCE_READY)?,
            leases: msgs::server(node, service::REFERENCE_LEASE)?,
            open_requests: Vec::with_capacity(crate::core::REQUESTS_PER_CYCLE),
        })
    }
}

impl node::Ports<ReferenceCore> for Ports {
    fn read(&mut self, inputs: &mut Inputs) {
        inputs.next_run = self.runs.poll();
        while let Ok(Some(o)) = self.operator.receive() {
            inputs.operator = Some(*o);
        }
        inputs.lease_requests.clear();
        while self.open_requests.len() < crate::core::REQUESTS_PER_CYCLE {
            let Ok(Some(request)) = self.leases.receive() else {
                break;
            };
            let _ = inputs.lease_requests.try_push(request.instance_id);
            self.open_requests.push(request);
        }
    }

    fn write(&mut self, outputs: &Outputs) {
        for (request, grant) in self.open_requests.drain(..).zip(outputs.grants.iter()) {
            let _ = request.send_copy(*grant);
        }
        if let Ok(s) = self.references.loan_uninit() {
            let _ = s.write_payload(outputs.reference).send();
        }
    }
}
