//! One board cycle around motor-io's core: the frame in and its
//! `motor/state` out, the lease holder's answer awaited briefly, and the
//! guarded command sent to the board in the same cycle.

use crate::link::Port;
use crate::ports::Ports;
use board::BoardState;
use guard::Limits;
use motor_path::MotorIoCore;
use node::shell::Pass;
use std::time::{Duration, Instant};

/// How long a cycle waits for the command answering its state sample: well
/// inside the board's 1 ms period.
const ANSWER_WINDOW: Duration = Duration::from_micros(600);

pub struct MotorIo {
    ports: Ports,
    pub port: Port,
    core: MotorIoCore,
    last_cycle: Option<Instant>,
    start: Instant,
}

impl MotorIo {
    pub fn new(ports: Ports, port: Port, limits: Limits) -> Self {
        Self {
            ports,
            port,
            core: MotorIoCore::new(limits),
            last_cycle: None,
            start: Instant::now(),
        }
    }

    /// One pass of the loop: the next frame answered, or the board's
    /// silence waited out, or the lost link reopened (the next frame then
    /// restarts the guard where the tendons are, holding).
    pub fn pass(&mut self, node: &node::IpcNode) -> Pass {
        let Some(link) = self.port.link() else {
            if self.port.reopen(node) {
                self.last_cycle = None;
                self.core.relinked();
            }
            return Pass::Idle;
        };
        match link.next_state() {
            Ok(Some(frame)) => Pass::Cycled(u64::from(self.cycle(&frame))),
            // Read timeout: the board is silent. The loop itself is alive.
            Ok(None) => Pass::Idle,
            // The board relaxes on its own heartbeat timeout meanwhile.
            Err(e) => {
                self.port.lose(&e);
                Pass::Idle
            }
        }
    }

    /// Answers one state frame; whether its `motor/state` sample went out.
    fn cycle(&mut self, frame: &BoardState) -> bool {
        let dt = self
            .last_cycle
            .replace(Instant::now())
            .map_or(1e-3, |t| t.elapsed().as_secs_f64());
        self.core.on_frame(frame);
        let core = &mut self.core;
        self.ports.serve_leases(|id| core.grant(id));
        let read_ns = node::monotonic_ns();
        let Some(link) = self.port.link() else {
            return false;
        };
        let stats = link.stats();
        let published = self.publish(self.core.state(read_ns, frame, stats));
        let answered = self.await_answer();
        let out = self.core.answer(self.now_s(), dt);
        if let Some(Err(e)) = self.port.link().map(|l| l.send_command(&out)) {
            // The next read fails too and reconnects.
            tracing::warn!("writing to the board: {e:#}");
        }
        self.core.sent(read_ns, node::monotonic_ns(), answered);
        published
    }

    pub fn guard_stats(&self) -> guard::GuardStats {
        self.core.guard_stats()
    }

    fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// `motor/state`, and its event.
    fn publish(&self, message: msgs::MotorState) -> bool {
        let published = node::alloc::in_ipc(|| self.ports.states.send_copy(message).is_ok());
        let _ = node::alloc::in_ipc(|| self.ports.state_ready.notify());
        published
    }

    /// Whether the lease holder's answer to this cycle's sample came within
    /// [`ANSWER_WINDOW`]; late or silent, the guard decides from what it has.
    fn await_answer(&mut self) -> bool {
        let answer_by = Instant::now() + ANSWER_WINDOW;
        loop {
            let now_s = self.now_s();
            let core = &mut self.core;
            if self.ports.take_commands(|c| core.take_command(now_s, c)) {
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
