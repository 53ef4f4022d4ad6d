//! motor-io's core: the answer to each board frame. It runs in two phases
//! around the lease holder's reply: the frame comes in and `motor/state`
//! goes out; then the commands that came within the answer window go
//! through the command guard, and what the board is told comes out. The
//! `motor-io` service does the serial and iceoryx2 I/O and the waiting
//! around it; the offline experiment wires it to the plant.

mod report;
mod state;

use board::{BoardState, DecodeStats};
use guard::{CommandGuard, Lease, Limits};
use report::{GuardReport, LoopTiming};

pub struct MotorIoCore {
    guard: CommandGuard,
    limits: Limits,
    /// The last state sample published.
    seq: u64,
    /// Leases granted so far: each grant's epoch.
    lease_epoch: u64,
    /// The link was reopened: the next frame restarts the guard.
    fresh_link: bool,
    report: GuardReport,
    timing: LoopTiming,
    /// The operator input the last accepted command followed (0: none).
    command_input_ns: u64,
}

impl MotorIoCore {
    pub fn new(limits: Limits) -> Self {
        Self {
            guard: CommandGuard::new(limits, [0.0; 2]),
            limits,
            seq: 0,
            lease_epoch: 0,
            fresh_link: false,
            report: GuardReport {
                holding: true,
                rejecting: false,
            },
            timing: LoopTiming::default(),
            command_input_ns: 0,
        }
    }

    /// The board's link was reopened: the first frame on it restarts the
    /// guard where the tendons are, holding.
    pub fn relinked(&mut self) {
        self.fresh_link = true;
    }

    /// Phase one, first half: a frame came in. The guard starts (or, after
    /// a reconnect, restarts) holding where the tendons are.
    pub fn on_frame(&mut self, frame: &BoardState) {
        let positions_m = positions_m(frame);
        if self.seq == 0 {
            self.guard = CommandGuard::new(self.limits, positions_m);
        } else if std::mem::take(&mut self.fresh_link) {
            self.guard.restart_at(positions_m);
            self.report.holding = true;
        }
        self.seq += 1;
    }

    /// A lease request: every requester is granted in turn, so the last
    /// one holds it.
    pub fn grant(&mut self, instance_id: u64) -> msgs::LeaseGrant {
        self.lease_epoch += 1;
        let lease = Lease {
            instance_id,
            epoch: self.lease_epoch,
        };
        self.guard.grant(lease);
        tracing::info!(instance = instance_id, epoch = lease.epoch, "lease granted");
        msgs::LeaseGrant {
            instance_id,
            lease_epoch: lease.epoch,
        }
    }

    /// Phase one, second half: `motor/state` for the frame read at
    /// CLOCK_MONOTONIC `read_ns`.
    pub fn state(&self, read_ns: u64, frame: &BoardState, link: DecodeStats) -> msgs::MotorState {
        state::motor_state(&state::CycleReport {
            seq: self.seq,
            read_ns,
            board: frame,
            link,
            guard: &self.guard,
            report: &self.report,
            timing: &self.timing,
        })
    }

    /// Phase two: a command received at `now_s`; true when it is the lease
    /// holder's answer to this cycle's state.
    pub fn take_command(&mut self, now_s: f64, command: &msgs::MotorCommand) -> bool {
        match self.guard.accept(now_s, &to_guard(command)) {
            Ok(()) => {
                self.command_input_ns = command.input_ns;
                command.state_seq == self.seq
            }
            // Counted, reported in `motor/state`, logged per episode.
            Err(why) => {
                tracing::debug!("command refused: {why}");
                false
            }
        }
    }

    /// Phase two's end: what the board is told at `now_s`, `dt_s` after
    /// the last cycle.
    pub fn answer(&mut self, now_s: f64, dt_s: f64) -> guard::Output {
        let out = self.guard.output(now_s, dt_s);
        self.report.update(&out, &self.guard.stats());
        out
    }

    /// The cycle read its frame at `read_ns` and wrote the board's command
    /// at `written_ns`, with or without the holder's answer.
    pub fn sent(&mut self, read_ns: u64, written_ns: u64, answered: bool) {
        self.timing.answered(read_ns, written_ns, answered);
        self.timing.wired(self.command_input_ns, written_ns);
    }

    /// The last state sample's number.
    pub fn seq(&self) -> u64 {
        self.seq
    }

    pub fn guard_stats(&self) -> guard::GuardStats {
        self.guard.stats()
    }
}

/// The tendons' positions in a frame.
pub fn positions_m(state: &BoardState) -> [f64; 2] {
    [0, 1].map(|d| board::scale::chi_in_m(i64::from(state.axes[d].encoder_count)))
}

fn to_guard(cmd: &msgs::MotorCommand) -> guard::Command {
    guard::Command {
        from: Lease {
            instance_id: cmd.instance_id,
            epoch: cmd.lease_epoch,
        },
        axes: cmd.axes,
    }
}
