//! Whether this controller instance commands the motors, decided afresh
//! from every `motor/state` sample (which names the lease holder), and
//! when it should ask `motor-io` for the lease: a primary at start, a
//! standby when asked to or when the active instance has gone silent.

/// What the cycle does with its computed command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Decision {
    /// Publish the command: this instance holds the lease.
    pub command: bool,
    /// This instance just became the holder: take over bumplessly first.
    pub took_over: bool,
    /// This instance just lost the lease to another.
    pub lost: bool,
    /// Send a lease request now.
    pub request_lease: bool,
}

/// What `motor-io` did with the lease holder's commands last cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HolderSeen {
    /// A fresh valid command moved the tendons.
    Commanded,
    /// Holding for want of one (the holder is silent, or none yet).
    Holding,
    /// Holding because the holder's commands are invalid: it is alive but
    /// broken, which counts as having spoken, so a standby fails over.
    Rejecting,
}

impl HolderSeen {
    pub fn of(io_flags: u8) -> Self {
        if io_flags & msgs::MotorState::REJECTING != 0 {
            Self::Rejecting
        } else if io_flags & msgs::MotorState::HOLDING != 0 {
            Self::Holding
        } else {
            Self::Commanded
        }
    }
}

/// `motor-io` holding for this many consecutive cycles (after its own
/// 20 ms command timeout) means the active instance is gone.
pub const FAILOVER_CYCLES: u32 = 20;
/// An unanswered lease request is repeated after this many cycles.
const RETRY_CYCLES: u32 = 500;

#[derive(Debug, Clone)]
pub struct LeaseRole {
    id: u64,
    /// The epoch `motor-io` granted us last.
    granted_epoch: Option<u64>,
    active: bool,
    /// Cycles since the last lease request, while one is outstanding.
    asking_for: Option<u32>,
    /// The lease holder as last seen, whether it has commanded since it
    /// got the lease, and for how many cycles `motor-io` has been holding.
    holder: (u64, u64),
    holder_commanded: bool,
    holding_cycles: u32,
}

impl LeaseRole {
    /// A primary asks for the lease at once; a standby waits.
    pub fn new(id: u64, primary: bool) -> Self {
        Self {
            id,
            granted_epoch: None,
            active: false,
            asking_for: primary.then_some(RETRY_CYCLES),
            holder: (0, 0),
            holder_commanded: false,
            holding_cycles: 0,
        }
    }

    pub fn is_active(&self) -> bool {
        self.active
    }

    pub fn epoch(&self) -> u64 {
        self.granted_epoch.unwrap_or(0)
    }

    /// Asked (`capstan switch --instance`) to take the lease.
    pub fn ask(&mut self) {
        if !self.active {
            self.asking_for = Some(RETRY_CYCLES);
        }
    }

    /// `motor-io` granted `epoch` to this instance.
    pub fn granted(&mut self, epoch: u64) {
        self.granted_epoch = Some(epoch);
        self.asking_for = None;
    }

    /// One `motor/state` sample: who holds the lease, and what `motor-io`
    /// did with its commands.
    pub fn on_state(
        &mut self,
        lease_instance: u64,
        lease_epoch: u64,
        seen: HolderSeen,
    ) -> Decision {
        let holding = seen != HolderSeen::Commanded;
        let holder = lease_instance == self.id && Some(lease_epoch) == self.granted_epoch;
        let took_over = holder && !self.active;
        let lost = !holder && self.active;
        self.active = holder;
        if lost {
            // The lease moved on: that epoch is spent.
            self.granted_epoch = None;
            if lease_instance == 0 {
                // Nobody holds it: motor-io restarted (its lease starts
                // vacant). The instance that commanded asks again at once.
                self.asking_for = Some(RETRY_CYCLES);
            }
        }
        if self.holder != (lease_instance, lease_epoch) {
            self.holder = (lease_instance, lease_epoch);
            self.holder_commanded = false;
            self.holding_cycles = 0;
        }
        self.holder_commanded |= seen != HolderSeen::Holding;
        self.holding_cycles = if holding { self.holding_cycles + 1 } else { 0 };
        // Fail over only from a holder that commanded (validly or not) and
        // then held for long: not at start-up, and not while a new
        // holder's first command is on its way.
        let orphaned = lease_instance != 0 && !holder && self.holder_commanded;
        if orphaned && self.asking_for.is_none() && self.holding_cycles >= FAILOVER_CYCLES {
            self.asking_for = Some(RETRY_CYCLES);
        }
        let request_lease = match &mut self.asking_for {
            Some(n) if !holder => {
                *n += 1;
                let due = *n >= RETRY_CYCLES;
                if due {
                    *n = 0;
                }
                due
            }
            _ => false,
        };
        Decision {
            command: holder,
            took_over,
            lost,
            request_lease,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ME: u64 = 7;
    const OTHER: u64 = 9;

    #[test]
    fn the_holder_asks_again_when_a_restarted_motor_io_has_no_holder() {
        let mut r = LeaseRole::new(ME, true);
        r.on_state(0, 0, HolderSeen::Holding);
        r.granted(1);
        assert!(r.on_state(ME, 1, HolderSeen::Commanded).command);
        // motor-io restarted: its lease is vacant, its epochs start afresh.
        let d = r.on_state(0, 0, HolderSeen::Holding);
        assert!(d.lost && d.request_lease && !d.command);
        r.granted(1);
        let d = r.on_state(ME, 1, HolderSeen::Holding);
        assert!(d.command && d.took_over);
        // Lost to another instance, it does not ask.
        let d = r.on_state(OTHER, 2, HolderSeen::Commanded);
        assert!(d.lost && !d.request_lease);
    }

    #[test]
    fn a_primary_asks_at_once_and_commands_once_the_state_names_it() {
        let mut r = LeaseRole::new(ME, true);
        let d = r.on_state(0, 0, HolderSeen::Holding);
        assert!(d.request_lease && !d.command);
        // No second request while the first is outstanding.
        assert!(!r.on_state(0, 0, HolderSeen::Holding).request_lease);
        r.granted(1);
        let d = r.on_state(ME, 1, HolderSeen::Holding);
        assert!(d.command && d.took_over);
        let d = r.on_state(ME, 1, HolderSeen::Commanded);
        assert!(d.command && !d.took_over && !d.request_lease);
    }

    #[test]
    fn a_standby_shadows_until_the_active_instance_goes_silent() {
        let mut r = LeaseRole::new(ME, false);
        for _ in 0..1000 {
            let d = r.on_state(OTHER, 1, HolderSeen::Commanded);
            assert!(!d.command && !d.request_lease);
        }
        // The active instance died: motor-io holds.
        fails_over_after_failover_cycles(&mut r, HolderSeen::Holding);
    }

    /// `r` asks for the lease once, at the last of FAILOVER_CYCLES states
    /// `seen` from the holder, and takes over when granted.
    fn fails_over_after_failover_cycles(r: &mut LeaseRole, seen: HolderSeen) {
        let asked: Vec<bool> = (0..FAILOVER_CYCLES)
            .map(|_| r.on_state(OTHER, 1, seen).request_lease)
            .collect();
        assert_eq!(asked.iter().filter(|&&a| a).count(), 1);
        assert!(asked[FAILOVER_CYCLES as usize - 1]);
        r.granted(2);
        assert!(r.on_state(ME, 2, HolderSeen::Holding).took_over);
    }

    #[test]
    fn a_standby_does_not_grab_the_lease_before_the_holder_commanded() {
        let mut r = LeaseRole::new(ME, false);
        for _ in 0..10 * FAILOVER_CYCLES {
            assert!(!r.on_state(0, 0, HolderSeen::Holding).request_lease);
        }
        // The primary just got the lease; its first command is on its way.
        for _ in 0..10 * FAILOVER_CYCLES {
            assert!(!r.on_state(OTHER, 1, HolderSeen::Holding).request_lease);
        }
    }

    #[test]
    fn a_handover_elsewhere_makes_the_holder_a_shadow() {
        let mut r = LeaseRole::new(ME, true);
        r.on_state(0, 0, HolderSeen::Holding);
        r.granted(1);
        r.on_state(ME, 1, HolderSeen::Commanded);
        let d = r.on_state(OTHER, 2, HolderSeen::Commanded);
        assert!(d.lost && !d.command && !d.request_lease);
        // A stale epoch of our own id is not the lease either.
        assert!(!r.on_state(ME, 1, HolderSeen::Commanded).command);
    }

    #[test]
    fn a_standby_takes_over_from_a_holder_whose_commands_are_all_invalid() {
        let mut r = LeaseRole::new(ME, false);
        // It never commanded validly: motor-io rejects and holds from the start.
        fails_over_after_failover_cycles(&mut r, HolderSeen::Rejecting);
    }

    #[test]
    fn the_flags_say_what_motor_io_did() {
        use msgs::MotorState as M;
        assert_eq!(HolderSeen::of(0), HolderSeen::Commanded);
        assert_eq!(HolderSeen::of(M::HOLDING), HolderSeen::Holding);
        assert_eq!(
            HolderSeen::of(M::HOLDING | M::REJECTING),
            HolderSeen::Rejecting
        );
    }

    #[test]
    fn an_unanswered_request_is_repeated() {
        let mut r = LeaseRole::new(ME, false);
        r.ask();
        let requests = (0..2 * RETRY_CYCLES)
            .filter(|_| r.on_state(0, 0, HolderSeen::Holding).request_lease)
            .count();
        assert_eq!(requests, 2);
    }
}
