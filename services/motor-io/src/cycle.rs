//! One board cycle: the board's state published, the lease holder's answer
//! awaited briefly, and the guarded command sent in the same cycle.

use crate::link::{self, BoardLink};
use crate::ports::Ports;
use crate::report::{GuardReport, LoopTiming};
use board::BoardState;
use guard::{CommandGuard, Limits};
use std::time::{Duration, Instant};

/// How long a cycle waits for the command answering its state sample: well
/// inside the board's 1 ms period.
const ANSWER_WINDOW: Duration = Duration::from_micros(600);

pub struct MotorIo {
    ports: Ports,
    pub link: BoardLink,
    guard: CommandGuard,
    limits: Limits,
    /// The last state sample published.
    seq: u64,
    last_cycle: Option<Instant>,
    /// The link was reopened: the next frame restarts the guard.
    fresh_link: bool,
    start: Instant,
    report: GuardReport,
    timing: LoopTiming,
}

impl MotorIo {
    pub fn new(ports: Ports, link: BoardLink, limits: Limits) -> Self {
        Self {
            ports,
            link,
            guard: CommandGuard::new(limits, [0.0; 2]),
            limits,
            seq: 0,
            last_cycle: None,
            fresh_link: false,
            start: Instant::now(),
            report: GuardReport {
                holding: true,
                rejecting: false,
            },
            timing: LoopTiming::default(),
        }
    }

    /// Carries on over a reopened link; the first frame on it restarts the
    /// guard where the tendons are, holding.
    pub fn relink(&mut self, link: BoardLink) {
        (self.link, self.fresh_link, self.last_cycle) = (link, true, None);
    }

    /// Answers one state frame; whether its `motor/state` sample went out.
    pub fn cycle(&mut self, state: &BoardState) -> bool {
        let dt = self
            .last_cycle
            .replace(Instant::now())
            .map_or(1e-3, |t| t.elapsed().as_secs_f64());
        if self.seq == 0 {
            self.guard = CommandGuard::new(self.limits, link::positions_m(state));
        } else if std::mem::take(&mut self.fresh_link) {
            self.guard.restart_at(link::positions_m(state));
            self.report.holding = true;
        }
        self.ports.serve_leases(&mut self.guard);
        // Publish the sample, then wait briefly for the command that
        // answers it, so the board gets it in this cycle.
        self.seq += 1;
        let read_ns = node::monotonic_ns();
        let published = self.publish(state, read_ns);
        let answered = self.await_answer();
        let out = self.guard.output(self.start.elapsed().as_secs_f64(), dt);
        self.report.update(&out, &self.guard.stats());
        if let Err(e) = self.link.send_command(&out) {
            // The next read fails too and reconnects.
            tracing::warn!("writing to the board: {e:#}");
        }
        self.timing
            .answered(read_ns, node::monotonic_ns(), answered);
        published
    }

    pub fn guard_stats(&self) -> guard::GuardStats {
        self.guard.stats()
    }

    /// `motor/state` for this cycle's frame, and its event.
    fn publish(&self, state: &BoardState, read_ns: u64) -> bool {
        let message = crate::state::motor_state(&crate::state::CycleReport {
            seq: self.seq,
            read_ns,
            board: state,
            link: self.link.stats(),
            guard: &self.guard,
            report: &self.report,
            timing: &self.timing,
        });
        let published = node::alloc::in_ipc(|| self.ports.states.send_copy(message).is_ok());
        let _ = node::alloc::in_ipc(|| self.ports.state_ready.notify());
        published
    }

    /// Whether the lease holder's answer to this cycle's sample came within
    /// [`ANSWER_WINDOW`]; late or silent, the guard decides from what it has.
    fn await_answer(&mut self) -> bool {
        let answer_by = Instant::now() + ANSWER_WINDOW;
        loop {
            let now = self.start.elapsed().as_secs_f64();
            if self.ports.take_commands(&mut self.guard, now, self.seq) {
                return true;
            }
            let left = answer_by.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return false;
            }
            node::event::wait_for(&self.ports.command_ready, left);
        }
    }
}
