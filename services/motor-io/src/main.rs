//! `motor-io`: the only process that talks to the motor board. It reads the
//! board's state frames from the serial port, publishes `motor/state`, and
//! answers each with a command frame built from the lease holder's latest
//! `motor/command`, through the command guard (limits, slew rate, finite
//! checks, stale-command hold). Paced by the board's frames: no busy spin.

mod link;

use anyhow::{Context, Result};
use clap::Parser;
use guard::{CommandGuard, Lease, Limits};
use serde::Deserialize;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(name = "motor-io", about = "Motor board I/O with the command guard")]
struct Args {
    #[command(flatten)]
    service: node::ServiceArgs,
    /// Serial port of the board (overrides the config file).
    #[arg(long)]
    port: Option<PathBuf>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    port: Option<PathBuf>,
    #[serde(default = "default_baud")]
    baud: u32,
    #[serde(default)]
    limits: Option<Limits>,
    #[serde(default)]
    realtime: node::Realtime,
}

fn default_baud() -> u32 {
    board::DEFAULT_BAUD
}

fn load(args: &Args) -> Result<Config> {
    let mut config = match &args.service.config {
        Some(p) => node::load_toml::<Config>(p, |c: &Config| {
            if let Some(l) = &c.limits {
                l.validate().map_err(|e| ("limits".to_string(), e))?;
            }
            c.realtime
                .validate()
                .map_err(|e| ("realtime".to_string(), e.to_string()))
        })?,
        None => Config {
            port: None,
            baud: default_baud(),
            limits: None,
            realtime: node::Realtime::default(),
        },
    };
    if let Some(p) = &args.port {
        config.port = Some(p.clone());
    }
    Ok(config)
}

#[global_allocator]
static ALLOCATOR: node::alloc::CountingAllocator = node::alloc::CountingAllocator;

/// Cycles before the allocation audit starts counting (start-up allocates).
const AUDIT_WARMUP_CYCLES: u64 = 2000;

/// How long a cycle waits for the command answering its state sample: well
/// inside the board's 1 ms period.
const ANSWER_WINDOW: Duration = Duration::from_micros(600);

/// What `motor/state` reports of the loop's own timing.
#[derive(Debug, Default)]
struct LoopTiming {
    last_answer_ns: u32,
    missed_answers: u32,
}

impl LoopTiming {
    /// A cycle read its frame at `read_ns` and wrote its command at
    /// `written_ns`, with or without the holder's answer.
    fn answered(&mut self, read_ns: u64, written_ns: u64, answered: bool) {
        let ns = written_ns.saturating_sub(read_ns);
        self.last_answer_ns = u32::try_from(ns).unwrap_or(u32::MAX);
        self.missed_answers = self.missed_answers.saturating_add(u32::from(!answered));
    }

    fn stamp(&self, m: &mut msgs::MotorState) {
        m.last_answer_ns = self.last_answer_ns;
        m.missed_answers = self.missed_answers;
    }
}

/// What the guard's last output says in `motor/state`, and the log lines
/// when the lease holder starts and stops sending invalid commands.
#[derive(Debug)]
struct GuardReport {
    holding: bool,
    rejecting: bool,
}

impl GuardReport {
    fn update(&mut self, out: &guard::Output, stats: &guard::GuardStats) {
        if out.rejecting != self.rejecting {
            if out.rejecting {
                tracing::error!(
                    non_finite = stats.rejected_non_finite,
                    out_of_envelope = stats.rejected_out_of_envelope,
                    "the lease holder's commands are invalid: holding the tendons"
                );
            } else {
                tracing::info!("the lease holder's commands are valid again");
            }
        }
        (self.holding, self.rejecting) = (out.holding, out.rejecting);
    }

    fn io_flags(&self) -> u8 {
        let flag = |on: bool, bit: u8| if on { bit } else { 0 };
        flag(self.holding, msgs::MotorState::HOLDING)
            | flag(self.rejecting, msgs::MotorState::REJECTING)
    }

    fn stamp(m: &mut msgs::MotorState, guard: &CommandGuard) {
        let stats = guard.stats();
        let invalid = stats.rejected_non_finite + stats.rejected_out_of_envelope;
        m.rejected_commands = u32::try_from(invalid).unwrap_or(u32::MAX);
        for (axis, setpoint) in m.axes.iter_mut().zip(guard.setpoints()) {
            axis.setpoint_m = setpoint.position_m;
        }
    }
}

/// Grants the lease to every requester in turn: the last one holds it.
fn serve_leases(
    server: &iceoryx2::port::server::Server<
        iceoryx2::service::ipc::Service,
        msgs::LeaseRequest,
        (),
        msgs::LeaseGrant,
        (),
    >,
    guard: &mut CommandGuard,
    epoch: &mut u64,
) {
    while let Ok(Some(request)) = server.receive() {
        *epoch += 1;
        let lease = Lease {
            instance_id: request.instance_id,
            epoch: *epoch,
        };
        guard.grant(lease);
        tracing::info!(
            instance = lease.instance_id,
            epoch = *epoch,
            "lease granted"
        );
        let _ = request.send_copy(msgs::LeaseGrant {
            instance_id: lease.instance_id,
            lease_epoch: *epoch,
        });
    }
}

/// Hands every received command to the guard; true once the lease
/// holder's answer to state sample `seq` was accepted.
fn take_commands(
    sub: &iceoryx2::port::subscriber::Subscriber<
        iceoryx2::service::ipc::Service,
        msgs::MotorCommand,
        (),
    >,
    guard: &mut CommandGuard,
    now_s: f64,
    seq: u64,
) -> bool {
    let mut answered = false;
    while let Ok(Some(sample)) = sub.receive() {
        match guard.accept(now_s, &link::to_guard(&sample)) {
            Ok(()) => answered |= sample.state_seq == seq,
            // Counted, reported in `motor/state`, logged per episode.
            Err(why) => tracing::debug!("command refused: {why}"),
        }
    }
    answered
}

fn main() -> Result<()> {
    node::init_tracing();
    let args = Args::parse();
    let config = load(&args)?;
    let port = config
        .port
        .clone()
        .context("no serial port: give --port or `port` in the config")?;
    config.realtime.apply()?;
    let domain = args.service.domain()?;
    let node = node::open_node(&domain, "motor-io")?;
    let state_pub = msgs::publisher::<msgs::MotorState>(&node, msgs::service::MOTOR_STATE)
        .map_err(anyhow::Error::msg)?;
    let command_sub = msgs::subscriber::<msgs::MotorCommand>(&node, msgs::service::MOTOR_COMMAND)
        .map_err(anyhow::Error::msg)?;
    let state_ready =
        msgs::notifier(&node, msgs::service::MOTOR_STATE_READY).map_err(anyhow::Error::msg)?;
    let command_ready =
        msgs::listener(&node, msgs::service::MOTOR_COMMAND_READY).map_err(anyhow::Error::msg)?;
    let lease_server =
        msgs::server::<msgs::LeaseRequest, msgs::LeaseGrant>(&node, msgs::service::MOTOR_LEASE)
            .map_err(anyhow::Error::msg)?;

    let mut link = link::BoardLink::open(&port, config.baud)?;
    let mut guard = CommandGuard::new(config.limits.unwrap_or_default(), [0.0; 2]);
    let mut epoch = 0u64;
    let mut seq = 0u64;
    let mut last_cycle: Option<Instant> = None;
    let start = Instant::now();
    let mut watchdog = node::Watchdog::from_env();
    node::systemd::notify_ready();
    tracing::info!(port = %port.display(), domain = %domain, "motor-io ready");
    let mut report = GuardReport {
        holding: true,
        rejecting: false,
    };
    let mut timing = LoopTiming::default();
    let mut audit = node::alloc::AllocationAudit::new(AUDIT_WARMUP_CYCLES);
    let mut fresh_link = false;
    while node::keep_running(&node, Duration::ZERO) {
        audit.begin();
        let state = match link.next_state() {
            Ok(Some(state)) => state,
            // Read timeout: the board is silent. The loop itself is alive.
            Ok(None) => {
                watchdog.tick();
                continue;
            }
            // The cable was pulled or the adapter went: the board relaxes on
            // its own heartbeat timeout; reopen until it is back.
            Err(e) => {
                tracing::warn!("the board's link failed ({e:#}); reconnecting");
                match reconnect(&node, &port, config.baud, &mut watchdog) {
                    Some(l) => (link, fresh_link, last_cycle) = (l, true, None),
                    None => break,
                }
                continue;
            }
        };
        let dt = last_cycle
            .replace(Instant::now())
            .map_or(1e-3, |t| t.elapsed().as_secs_f64());
        if seq == 0 {
            guard = CommandGuard::new(config.limits.unwrap_or_default(), link::positions_m(&state));
        } else if std::mem::take(&mut fresh_link) {
            guard.restart_at(link::positions_m(&state));
            report.holding = true;
        }
        serve_leases(&lease_server, &mut guard, &mut epoch);
        // Publish the sample, then wait briefly for the command that
        // answers it, so the board gets it in this cycle.
        seq += 1;
        let lease = guard.lease().unwrap_or_default();
        let read_ns = node::monotonic_ns();
        let mut message = link::motor_state(seq, read_ns, &state, report.io_flags(), lease);
        link.stamp_counters(&mut message);
        GuardReport::stamp(&mut message, &guard);
        timing.stamp(&mut message);
        let published = node::alloc::in_ipc(|| state_pub.send_copy(message).is_ok());
        let _ = node::alloc::in_ipc(|| state_ready.notify());
        let answer_by = Instant::now() + ANSWER_WINDOW;
        let answered = loop {
            let now = start.elapsed().as_secs_f64();
            if take_commands(&command_sub, &mut guard, now, seq) {
                break true;
            }
            let left = answer_by.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break false; // late or silent: the guard decides from what it has
            }
            node::event::wait_for(&command_ready, left);
        };
        let out = guard.output(start.elapsed().as_secs_f64(), dt);
        report.update(&out, &guard.stats());
        if let Err(e) = link.send_command(&out) {
            // The next read fails too and reconnects.
            tracing::warn!("writing to the board: {e:#}");
        }
        timing.answered(read_ns, node::monotonic_ns(), answered);
        watchdog.tick();
        audit.end(u64::from(published));
    }
    audit.log();
    tracing::info!(guard = ?guard.stats(), link = ?link.stats(), "motor-io stopping");
    Ok(())
}

/// How often a lost link is tried again.
const RECONNECT_EVERY: Duration = Duration::from_millis(100);

/// Reopens the board's port every [`RECONNECT_EVERY`] until it opens, the
/// watchdog fed meanwhile (the loop is alive, only the board is not: a
/// restart would not help, and systemd would give up after a few);
/// `None` when told to stop.
fn reconnect(
    node: &iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
    port: &std::path::Path,
    baud: u32,
    watchdog: &mut node::Watchdog,
) -> Option<link::BoardLink> {
    let since = Instant::now();
    for attempt in 1u64.. {
        if !node::keep_running(node, RECONNECT_EVERY) {
            return None;
        }
        watchdog.tick();
        match link::BoardLink::open(port, baud) {
            Ok(l) => {
                tracing::info!(
                    after_s = since.elapsed().as_secs_f64(),
                    attempt,
                    "the board's link is back"
                );
                return Some(l);
            }
            // Once a second, not every attempt.
            Err(e) if attempt % 10 == 1 => tracing::warn!("{e:#}; trying again"),
            Err(_) => {}
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loop_timing_reports_the_last_answer_and_counts_the_misses() {
        let mut t = LoopTiming::default();
        t.answered(1_000, 301_000, true);
        t.answered(2_000_000, 2_650_000, false);
        let mut m = msgs::MotorState::default();
        t.stamp(&mut m);
        assert_eq!((m.last_answer_ns, m.missed_answers), (650_000, 1));
        // A stalled cycle saturates rather than wraps; a clock step back is 0.
        t.answered(0, u64::MAX, true);
        assert_eq!(t.last_answer_ns, u32::MAX);
        t.answered(5, 1, true);
        assert_eq!((t.last_answer_ns, t.missed_answers), (0, 1));
    }
}
