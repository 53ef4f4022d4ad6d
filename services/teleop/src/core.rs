//! The teleop process's core: the device's news, the operator's commands
//! and the system's reference in; the operator's reference, the state and
//! the lease requests out. The decisions are `teleop`'s (the shared
//! crate's); this core keeps the lease and the clock.

use msgs::{LeaseGrant, OperatorReference, TeleopCommand, TeleopReply, TeleopState};
use node::Bounded;
use teleop::{Command, Hold, JsDecoder, Limits, Mapping, Master, Mode, Motion, OperatingState};

/// Device bytes per news: eight events, a small slot in the channel.
pub const CHUNK_BYTES: usize = 64;
/// Device news taken per cycle; the rest waits in the channel.
pub const NEWS_PER_CYCLE: usize = 64;
/// Commands answered per cycle.
pub const COMMANDS_PER_CYCLE: usize = 4;
/// `teleop/state` goes out every this many cycles, and at each change.
const STATE_EVERY: u64 = 10;
/// A lease request unanswered for this many cycles is sent again: one
/// sent before the reference process saw this client is not delivered.
const LEASE_RETRY_CYCLES: u32 = 100;
/// Held, yet the system's reference named another leader this many cycles
/// in a row: the lease is gone (the reference process restarted).
const LEASE_LOST_CYCLES: u32 = 50;

/// What the device's thread reports.
#[derive(Debug, Clone, Copy)]
pub enum DeviceNews {
    Opened,
    /// Bytes read at CLOCK_MONOTONIC `read_ns`: when the input arrived.
    Bytes {
        bytes: [u8; CHUNK_BYTES],
        len: usize,
        read_ns: u64,
    },
    Lost,
}

pub struct Inputs {
    pub news: Bounded<DeviceNews>,
    pub commands: Bounded<u8>,
    /// The newest `reference` sample: where the system's tip is asked to be.
    pub reference: Option<msgs::Reference>,
    pub grant: Option<LeaseGrant>,
}

impl Default for Inputs {
    fn default() -> Self {
        Self {
            news: Bounded::new(NEWS_PER_CYCLE),
            commands: Bounded::new(COMMANDS_PER_CYCLE),
            reference: None,
            grant: None,
        }
    }
}

pub struct Outputs {
    pub operator: Option<OperatorReference>,
    pub state: Option<TeleopState>,
    pub replies: Bounded<TeleopReply>,
    /// A `reference/lease` request: this instance, or 0 to give it back.
    pub lease_request: Option<u64>,
}

impl Default for Outputs {
    fn default() -> Self {
        Self {
            operator: None,
            state: None,
            replies: Bounded::new(COMMANDS_PER_CYCLE),
            lease_request: None,
        }
    }
}

/// Where this process stands with the `reference/lease`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Lease {
    None,
    Asked {
        cycles: u32,
    },
    /// `foreign`: cycles in a row the system's reference named another.
    Held {
        epoch: u64,
        foreign: u32,
    },
}

pub struct TeleopCore {
    mapping: Mapping,
    decoder: JsDecoder,
    master: Master,
    motion: Motion,
    instance_id: u64,
    lease: Lease,
    input_ns: u64,
    last_ns: Option<u64>,
    /// Cycles run: the state goes out every [`STATE_EVERY`]th.
    cycle: u64,
    /// Each publisher numbers its own samples (+1 per sample sent).
    state_seq: u64,
    operator_seq: u64,
    last_state: Option<(OperatingState, Option<Hold>, bool)>,
}

impl TeleopCore {
    /// DISABLED and without a device until its thread reports one open.
    pub fn new(mapping: Mapping, limits: Limits, mode: Mode, instance_id: u64) -> Self {
        let (lo, hi) = limits.workspace_mm;
        let mut motion = Motion::new(limits, mode, [0.5 * (lo + hi); 2]);
        motion.device_lost();
        Self {
            mapping,
            decoder: JsDecoder::default(),
            master: Master::default(),
            motion,
            instance_id,
            lease: Lease::None,
            input_ns: 0,
            last_ns: None,
            cycle: 0,
            state_seq: 0,
            operator_seq: 0,
            last_state: None,
        }
    }

    fn take_news(&mut self, news: &DeviceNews, now_ns: u64) {
        let now_s = now_ns as f64 * 1e-9;
        match news {
            DeviceNews::Opened => {
                tracing::info!("master device open");
                self.motion.device_back();
            }
            DeviceNews::Bytes {
                bytes,
                len,
                read_ns,
            } => {
                let (master, mapping) = (&mut self.master, &self.mapping);
                self.decoder
                    .push(&bytes[..*len], |e| master.apply(e, mapping, now_s));
                self.input_ns = *read_ns;
            }
            DeviceNews::Lost => {
                tracing::warn!("master device lost: the tip holds");
                self.motion.device_lost();
                // What it said last is no longer true; a device that returns
                // reports its state again on open.
                self.master = Master::default();
                self.decoder = JsDecoder::default();
            }
        }
    }

    fn answer(&mut self, command: u8, out: &mut Outputs) {
        let asked = match command {
            TeleopCommand::ENABLE => Some(Command::Enable),
            TeleopCommand::DISABLE => Some(Command::Disable),
            _ => None,
        };
        let accepted = match asked {
            None => true,
            Some(c) => match self.motion.command(c) {
                Ok(state) => {
                    tracing::info!(state = state.crtk(), "teleop {c:?}");
                    self.follow_lease(state, out);
                    true
                }
                Err(refused) => {
                    tracing::warn!("teleop {c:?} refused: {refused}");
                    false
                }
            },
        };
        let _ = out.replies.try_push(TeleopReply {
            state: self.motion.state().code(),
            accepted: u8::from(accepted),
        });
    }

    /// Asks for the lease on enabling, gives it back on disabling.
    fn follow_lease(&mut self, state: OperatingState, out: &mut Outputs) {
        match (state, self.lease) {
            (OperatingState::Enabled, Lease::None) => {
                self.lease = Lease::Asked { cycles: 0 };
                out.lease_request = Some(self.instance_id);
            }
            (OperatingState::Disabled, Lease::Asked { .. } | Lease::Held { .. }) => {
                self.lease = Lease::None;
                out.lease_request = Some(0);
            }
            _ => {}
        }
    }

    /// Takes the lease once granted; asks again while it is not.
    fn follow_grant(&mut self, grant: Option<LeaseGrant>, out: &mut Outputs) {
        let Lease::Asked { cycles } = &mut self.lease else {
            return;
        };
        match grant.filter(|g| g.instance_id == self.instance_id) {
            Some(g) => {
                tracing::info!(epoch = g.lease_epoch, "teleop leads the reference");
                self.lease = Lease::Held {
                    epoch: g.lease_epoch,
                    foreign: 0,
                };
            }
            None => {
                *cycles += 1;
                if *cycles >= LEASE_RETRY_CYCLES && out.lease_request.is_none() {
                    *cycles = 0;
                    out.lease_request = Some(self.instance_id);
                }
            }
        }
    }

    /// Held while the system's reference stops naming this process: the
    /// lease is gone (a restarted reference process knows no holder), so
    /// teleoperation is DISABLED, to be enabled again, and follows the
    /// system's reference from where it is.
    fn watch_lease(&mut self, reference: Option<&msgs::Reference>) {
        let Lease::Held { foreign, .. } = &mut self.lease else {
            return;
        };
        match reference {
            Some(r) if r.leader_id != self.instance_id => *foreign += 1,
            _ => *foreign = 0,
        }
        if *foreign >= LEASE_LOST_CYCLES {
            tracing::warn!("the reference lease is lost (did reference restart?): DISABLED");
            self.lease = Lease::None;
            let _ = self.motion.command(Command::Disable);
        }
    }

    fn state_message(&mut self, now_ns: u64, step: &teleop::Step) -> Option<TeleopState> {
        let leading = matches!(self.lease, Lease::Held { .. });
        let now = (step.state, step.hold, leading);
        let changed = self.last_state != Some(now);
        self.last_state = Some(now);
        if changed {
            tracing::info!(state = step.state.crtk(), hold = ?step.hold, leading, "teleop state");
        }
        if !(changed || self.cycle.is_multiple_of(STATE_EVERY)) {
            return None;
        }
        self.state_seq += 1;
        Some(TeleopState {
            header: msgs::Header {
                seq: self.state_seq,
                sample_time_ns: now_ns,
            },
            state: step.state.code(),
            mode: u8::from(step.mode == Mode::Position),
            hold: Hold::code(step.hold),
            limited: u8::from(step.limited.speed)
                | u8::from(step.limited.accel) << 1
                | u8::from(step.limited.workspace) << 2,
            deadman: u8::from(self.master.deadman),
            clutch: u8::from(self.master.clutch),
            leading: u8::from(leading),
            deflection: self.master.deflection,
            reference_m: step.reference_mm.map(|x| x * 1e-3),
            skipped_bytes: self.decoder.skipped_bytes,
            input_ns: self.input_ns,
        })
    }
}

impl node::Core for TeleopCore {
    type Inputs = Inputs;
    type Outputs = Outputs;

    fn step(&mut self, now_ns: u64, inputs: &Inputs, out: &mut Outputs) {
        self.cycle += 1;
        out.replies.clear();
        out.lease_request = None;
        out.operator = None;
        for news in &inputs.news {
            self.take_news(news, now_ns);
        }
        for &command in &inputs.commands {
            self.answer(command, out);
        }
        self.follow_grant(inputs.grant, out);
        self.watch_lease(inputs.reference.as_ref());
        // A device lost while disabled, or a pause: the lease stays, so the
        // tip holds where this process left it.
        let Lease::Held { epoch, .. } = self.lease else {
            if let Some(r) = inputs.reference {
                self.motion.rebase(r.chi_ref_m.map(|x| x * 1e3));
            }
            let step = self.motion.snapshot(&self.master);
            out.state = self.state_message(now_ns, &step);
            self.last_ns = Some(now_ns);
            return;
        };
        let dt_s = self
            .last_ns
            .map_or(0.0, |l| now_ns.saturating_sub(l) as f64 * 1e-9);
        self.last_ns = Some(now_ns);
        let step = self.motion.step(now_ns as f64 * 1e-9, &self.master, dt_s);
        self.operator_seq += 1;
        out.operator = Some(OperatorReference {
            header: msgs::Header {
                seq: self.operator_seq,
                sample_time_ns: now_ns,
            },
            chi_ref_m: step.reference_mm.map(|x| x * 1e-3),
            chi_ref_rate_m_per_s: step.rate_mm_per_s.map(|v| v * 1e-3),
            instance_id: self.instance_id,
            lease_epoch: epoch,
            input_ns: self.input_ns,
        });
        out.state = self.state_message(now_ns, &step);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use node::Core;

    #[test]
    fn the_state_s_samples_are_numbered_one_by_one_though_it_goes_out_every_tenth_cycle() {
        let mapping = Mapping::load(None).unwrap();
        let limits = Limits::for_workspace(-10.0, 10.0);
        let mut core = TeleopCore::new(mapping, limits, Mode::Rate, 1);
        let (inputs, mut out) = (Inputs::default(), Outputs::default());
        let mut seqs = Vec::new();
        for cycle in 0..100u64 {
            core.step(cycle * 1_000_000, &inputs, &mut out);
            seqs.extend(out.state.map(|s| s.header.seq));
        }
        assert!(seqs.len() >= 10 && seqs.len() < 20, "{} states", seqs.len());
        assert_eq!(seqs, (1..=seqs.len() as u64).collect::<Vec<_>>());
    }
}
