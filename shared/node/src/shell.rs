//! The one shape of a Capstan process: a pure core, stepped by one generic
//! shell. The core is a step function from this cycle's inputs and the
//! time to its outputs, with no I/O, clock or iceoryx2 inside; the ports
//! read every input before the step and write every output after it
//! (ros2_control's read/update/write, copper-rs's one `process()`). The
//! shell does what every process needs around that: readiness, the
//! watchdog, the stop signals and the wait between cycles, so a change of
//! the wait strategy touches this file alone.

pub use crate::Bounded;
use crate::Ticker;
use iceoryx2::node::Node;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::service::ipc::Service as Ipc;
use std::time::Duration;

/// A process's pure core.
pub trait Core {
    /// Everything the core reads in one cycle.
    type Inputs;
    /// Everything it decides in one cycle.
    type Outputs;

    /// One cycle at CLOCK_MONOTONIC `now_ns`. No I/O, no clock, no waiting:
    /// the same inputs and time give the same outputs.
    fn step(&mut self, now_ns: u64, inputs: &Self::Inputs, outputs: &mut Self::Outputs);
}

/// A process's side of iceoryx2 (or of any other I/O): reads fill one
/// cycle's inputs, writes send one cycle's outputs. No decisions here.
pub trait Ports<C: Core> {
    /// Fills `inputs` with everything that arrived since the last cycle.
    fn read(&mut self, inputs: &mut C::Inputs);
    /// Sends what the core decided.
    fn write(&mut self, outputs: &C::Outputs);
    /// Samples the last write sent: the allocation audit does not count
    /// what iceoryx2 allocates for them.
    fn published(&self) -> u64 {
        0
    }
}

/// How the shell waits between cycles.
#[derive(Debug, Clone, Copy)]
pub enum Pace {
    /// Every period, on absolute deadlines (a late cycle starts afresh).
    Every(Duration),
}

/// What may wake a periodic process before its next cycle is due: input
/// that should not wait up to a period (the operator's). A descriptor
/// that turns readable, and how to take what made it so.
pub trait Wake {
    fn fd(&self) -> std::os::fd::RawFd;
    /// Consumes what made the descriptor readable.
    fn clear(&self);
}

impl Wake for Listener<Ipc> {
    fn fd(&self) -> std::os::fd::RawFd {
        use iceoryx2::prelude::FileDescriptorBased;
        // SAFETY: only polled while the listener, its owner, is alive.
        unsafe { self.file_descriptor().native_handle() }
    }

    fn clear(&self) {
        let _ = self.try_wait(|_| {});
    }
}

/// A core, its ports and buffers for one cycle's inputs and outputs, made
/// once so a cycle allocates nothing.
pub struct Process<C: Core, P: Ports<C>> {
    pub core: C,
    pub ports: P,
    pub inputs: C::Inputs,
    pub outputs: C::Outputs,
}

impl<C: Core, P: Ports<C>> Process<C, P>
where
    C::Inputs: Default,
    C::Outputs: Default,
{
    pub fn new(core: C, ports: P) -> Self {
        Self {
            core,
            ports,
            inputs: Default::default(),
            outputs: Default::default(),
        }
    }
}

impl<C: Core, P: Ports<C>> Process<C, P> {
    /// One cycle: read every input, step, write every output.
    pub fn cycle(&mut self, now_ns: u64) {
        self.ports.read(&mut self.inputs);
        self.core.step(now_ns, &self.inputs, &mut self.outputs);
        self.ports.write(&self.outputs);
    }

    /// Runs a cycle at every `pace` on the shell's loop ([`run_loop`]).
    pub fn run(&mut self, node: &Node<Ipc>, pace: Pace) {
        let Pace::Every(period) = pace;
        let mut ticker = Ticker::new(period);
        let _ = run_loop::<std::convert::Infallible>(node, || {
            self.cycle(crate::monotonic_ns());
            let published = self.ports.published();
            ticker.wait();
            Ok(Pass::Cycled(published))
        });
    }
}

impl<C: Core, P: Ports<C>> Process<C, P> {
    /// Runs a cycle every `period` on absolute deadlines, and one more at
    /// once whenever the [`Wake`] that `wake` picks from the ports turns
    /// readable, on the shell's loop ([`run_loop`]).
    pub fn run_woken(
        &mut self,
        node: &Node<Ipc>,
        period: Duration,
        wake: impl Fn(&P) -> &dyn Wake,
    ) {
        let mut deadlines = Deadlines::new(period);
        let _ = run_loop::<std::convert::Infallible>(node, || {
            self.cycle(crate::monotonic_ns());
            let published = self.ports.published();
            deadlines.wait(wake(&self.ports));
            Ok(Pass::Cycled(published))
        });
    }
}

/// A period's absolute deadlines, and the wait until the next one or an
/// earlier wake-up.
struct Deadlines {
    period: Duration,
    next: std::time::Instant,
}

impl Deadlines {
    fn new(period: Duration) -> Self {
        Self {
            period,
            next: std::time::Instant::now(),
        }
    }

    /// Waits until the next deadline, or until `wake` turns readable
    /// (true; what woke it is consumed). A cycle woken early leaves the
    /// deadline where it was; a late one starts afresh, as the ticker's do.
    fn wait(&mut self, wake: &dyn Wake) -> bool {
        let now = std::time::Instant::now();
        if now >= self.next {
            self.next = (self.next + self.period).max(now);
        }
        let woken = crate::event::wait_readable(wake.fd(), self.next - now);
        if woken {
            wake.clear();
        }
        woken
    }
}

/// What one pass of a process's loop did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pass {
    /// A cycle ran and published this many samples (the allocation audit
    /// does not count what iceoryx2 allocates for them).
    Cycled(u64),
    /// Nothing came to cycle on: the wait timed out, the loop is alive.
    Idle,
    /// Stop: told to by a signal seen inside the pass.
    Stop,
}

/// Cycles before the allocation audit counts: start-up allocates.
pub const AUDIT_WARMUP_CYCLES: u64 = 2000;

/// The loop every process runs: tells systemd it is ready, then runs
/// `pass` (which waits as its pace says, and cycles) until SIGTERM or
/// SIGINT. Each pass feeds the watchdog (a hung loop stops feeding it,
/// and systemd restarts the process); each cycle after the first
/// [`AUDIT_WARMUP_CYCLES`] is inside the allocation audit, which is
/// logged at the end.
pub fn run_loop<E>(node: &Node<Ipc>, mut pass: impl FnMut() -> Result<Pass, E>) -> Result<(), E> {
    crate::systemd::notify_ready();
    let mut watchdog = crate::Watchdog::from_env();
    let mut audit = crate::alloc::AllocationAudit::new(AUDIT_WARMUP_CYCLES);
    while crate::keep_running(node, Duration::ZERO) {
        audit.begin();
        match pass()? {
            Pass::Cycled(published) => audit.end(published),
            Pass::Idle => audit.cancel(),
            Pass::Stop => break,
        }
        watchdog.tick();
    }
    audit.log();
    Ok(())
}

/// How a process paced by another's event (the controller, woken by each
/// `motor/state`) runs: a cycle per wake-up, until SIGTERM or SIGINT.
pub struct OnEvent {
    /// What the event announces, for the log ("motor/state").
    pub announces: &'static str,
    /// No wake-up for this long: say so once (the loop and the watchdog
    /// go on).
    pub silence: Duration,
}

impl OnEvent {
    /// Runs a cycle of `process` at every notification of the listener
    /// `event` picks from its ports, on the shell's loop ([`run_loop`]).
    pub fn run<C: Core, P: Ports<C>>(
        &self,
        node: &Node<Ipc>,
        process: &mut Process<C, P>,
        event: impl Fn(&P) -> &Listener<Ipc>,
    ) -> Result<(), WaitError> {
        let mut silent = false;
        run_loop(node, || {
            let woken = match event(&process.ports).timed_wait(|_| {}, self.silence) {
                Ok(n) => n,
                // A signal: the loop asks `keep_running` whether to stop.
                Err(ListenerWaitError::InterruptSignal) => return Ok(Pass::Idle),
                Err(e) => return Err(WaitError(format!("{e:?}"))),
            };
            if woken == 0 {
                if !std::mem::replace(&mut silent, true) {
                    tracing::warn!("no {} for {:?}", self.announces, self.silence);
                }
                return Ok(Pass::Idle);
            }
            silent = false;
            process.cycle(crate::monotonic_ns());
            Ok(Pass::Cycled(process.ports.published()))
        })
    }
}

/// Waiting on an event failed (not a signal, which only ends the wait).
#[derive(Debug, thiserror::Error)]
#[error("waiting for the event that paces this process: {0}")]
pub struct WaitError(String);

#[cfg(test)]
mod tests {
    use super::*;

    /// Counts what it read and says so; the ports record the order.
    struct Count(u64);
    impl Core for Count {
        type Inputs = Vec<u64>;
        type Outputs = Vec<u64>;
        fn step(&mut self, now_ns: u64, inputs: &Vec<u64>, outputs: &mut Vec<u64>) {
            self.0 += inputs.len() as u64;
            outputs.clear();
            outputs.push(self.0 * 1000 + now_ns);
        }
    }

    #[derive(Default)]
    struct Log(Vec<String>);
    impl Ports<Count> for Log {
        fn read(&mut self, inputs: &mut Vec<u64>) {
            self.0.push("read".into());
            inputs.clear();
            inputs.extend([1, 2]);
        }
        fn write(&mut self, outputs: &Vec<u64>) {
            self.0.push(format!("write {outputs:?}"));
        }
    }

    impl Wake for std::os::unix::net::UnixStream {
        fn fd(&self) -> std::os::fd::RawFd {
            std::os::fd::AsRawFd::as_raw_fd(self)
        }
        fn clear(&self) {
            let mut buf = [0u8; 8];
            let _ = std::io::Read::read(&mut &*self, &mut buf);
        }
    }

    #[test]
    fn a_wake_up_cuts_the_wait_short_and_keeps_the_deadline() {
        let (waker, woken) = std::os::unix::net::UnixStream::pair().unwrap();
        let mut d = Deadlines::new(Duration::from_millis(200));
        let start = std::time::Instant::now();
        assert!(!d.wait(&woken), "nothing woke the first wait");
        assert!(start.elapsed() >= Duration::from_millis(200));
        let deadline = d.next;
        std::io::Write::write_all(&mut &waker, &[1]).unwrap();
        let early = std::time::Instant::now();
        assert!(d.wait(&woken));
        assert!(
            early.elapsed() < Duration::from_millis(150),
            "woken at once"
        );
        assert_eq!(
            d.next,
            deadline + Duration::from_millis(200),
            "the next period's"
        );
        assert!(!d.wait(&woken), "the wake-up was consumed");
        assert!(std::time::Instant::now() >= deadline + Duration::from_millis(200));
    }

    #[test]
    fn a_cycle_reads_everything_then_steps_then_writes_everything() {
        let mut p = Process {
            core: Count(0),
            ports: Log::default(),
            inputs: vec![],
            outputs: vec![],
        };
        p.cycle(7);
        p.cycle(8);
        assert_eq!(p.ports.0, ["read", "write [2007]", "read", "write [4008]"]);
    }
}
