//! What one controller cycle reads and decides. The buffers are made once
//! with room for a cycle's worth, so a cycle allocates nothing.

use node::Bounded;

/// Everything that arrived since the last cycle.
#[derive(Debug)]
pub struct Inputs {
    /// `controller/switch` requests, in arrival order.
    pub switches: Bounded<msgs::SwitchRequest>,
    /// `reference` samples, oldest first.
    pub references: Bounded<msgs::Reference>,
    /// The newest `motor/state`: the cycle's clock. A wake-up without one
    /// only serves the requests.
    pub state: Option<msgs::MotorState>,
    /// The newest healthy `ads/shape` sample.
    pub shape: Option<msgs::AdsShape>,
    /// The newest `config/state`.
    pub configuration: Option<msgs::ConfigState>,
    /// `motor/command` samples seen (the lease holder's, while a shadow).
    pub observed_commands: Bounded<msgs::MotorCommand>,
    /// `motor-io`'s answer to this instance's lease request.
    pub lease_grant: Option<msgs::LeaseGrant>,
}

impl Default for Inputs {
    fn default() -> Self {
        Self {
            switches: Bounded::new(8),
            // A stall's worth at 1 kHz; the history keeps the newest.
            references: Bounded::new(64),
            state: None,
            shape: None,
            configuration: None,
            observed_commands: Bounded::new(8),
            lease_grant: None,
        }
    }
}

impl Inputs {
    /// Empties every input for the next read.
    pub fn clear(&mut self) {
        self.switches.clear();
        self.references.clear();
        self.observed_commands.clear();
        (self.state, self.shape, self.configuration, self.lease_grant) = (None, None, None, None);
    }
}

/// What one cycle decided.
#[derive(Debug)]
pub struct Outputs {
    /// Sent to `motor-io` only while this instance holds the lease.
    pub command: Option<msgs::MotorCommand>,
    pub status: Option<msgs::ControllerStatus>,
    /// One per switch request, in its order; `None`: another instance
    /// answers it.
    pub switch_replies: Bounded<Option<msgs::SwitchReply>>,
    /// Ask `motor-io` for the lease now.
    pub request_lease: bool,
}

impl Default for Outputs {
    fn default() -> Self {
        Self {
            command: None,
            status: None,
            switch_replies: Bounded::new(8),
            request_lease: false,
        }
    }
}

impl Outputs {
    pub fn clear(&mut self) {
        (self.command, self.status, self.request_lease) = (None, None, false);
        self.switch_replies.clear();
    }
}
