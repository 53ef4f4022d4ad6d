//! The reference process's core: the generator's reference and the
//! arbiter's choice between it and the operator's, one cycle at a time.

use crate::arbiter::Arbiter;
use crate::generator::Generator;
use msgs::{LeaseGrant, OperatorReference, Reference};
use node::Bounded;

/// Lease requests answered per cycle; more wait for the next.
pub const REQUESTS_PER_CYCLE: usize = 4;

pub struct Inputs {
    /// A later run's time 0, when `experiment/run` announced one.
    pub next_run: Option<u64>,
    /// The newest `teleop/reference` sample.
    pub operator: Option<OperatorReference>,
    /// This cycle's `reference/lease` requests, by instance.
    pub lease_requests: Bounded<u64>,
}

impl Default for Inputs {
    fn default() -> Self {
        Self {
            next_run: None,
            operator: None,
            lease_requests: Bounded::new(REQUESTS_PER_CYCLE),
        }
    }
}

pub struct Outputs {
    pub reference: Reference,
    /// One grant per request, in their order.
    pub grants: Bounded<LeaseGrant>,
}

impl Default for Outputs {
    fn default() -> Self {
        Self {
            reference: Reference::default(),
            grants: Bounded::new(REQUESTS_PER_CYCLE),
        }
    }
}

pub struct ReferenceCore {
    generator: Generator,
    arbiter: Arbiter,
    generated: Reference,
}

impl ReferenceCore {
    pub fn new(generator: Generator) -> Self {
        Self {
            generator,
            arbiter: Arbiter::default(),
            generated: Reference::default(),
        }
    }
}

impl node::Core for ReferenceCore {
    type Inputs = Inputs;
    type Outputs = Outputs;

    fn step(&mut self, now_ns: u64, inputs: &Inputs, out: &mut Outputs) {
        self.generator
            .step(now_ns, &inputs.next_run, &mut self.generated);
        out.grants.clear();
        for &instance_id in inputs.lease_requests.iter() {
            let grant = self.arbiter.request(instance_id, now_ns, &self.generated);
            // As many grants as requests: the room is the same.
            let _ = out.grants.try_push(grant);
        }
        out.reference = self
            .arbiter
            .choose(now_ns, &self.generated, inputs.operator.as_ref());
    }
}
