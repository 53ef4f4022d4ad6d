//! `motor-io`: the only process that talks to the motor board. It reads the
//! board's state frames from the serial port, publishes `motor/state`, and
//! answers each with a command frame built from the lease holder's latest
//! `motor/command`, through the command guard (limits, slew rate, finite
//! checks, stale-command hold). Paced by the board's frames: no busy spin.

mod config;
mod cycle;
mod link;
mod ports;

use anyhow::{Context, Result};
use clap::Parser;
use std::time::Duration;

#[global_allocator]
static ALLOCATOR: node::alloc::CountingAllocator = node::alloc::CountingAllocator;

/// Cycles before the allocation audit starts counting (start-up allocates).
const AUDIT_WARMUP_CYCLES: u64 = 2000;

fn main() -> Result<()> {
    node::init_tracing();
    let args = config::Args::parse();
    let config = config::load(&args)?;
    let port = config
        .port
        .clone()
        .context("no serial port: give --port or `port` in the config")?;
    config.realtime.apply()?;
    let domain = args.service.domain()?;
    let node = node::open_node(&domain, "motor-io")?;
    let ports = ports::Ports::open(&node)?;
    let link = link::BoardLink::open(&port, config.baud)?;
    let mut io = cycle::MotorIo::new(ports, link, config.limits.unwrap_or_default());
    let mut watchdog = node::Watchdog::from_env();
    node::systemd::notify_ready();
    tracing::info!(port = %port.display(), domain = %domain, "motor-io ready");
    let mut audit = node::alloc::AllocationAudit::new(AUDIT_WARMUP_CYCLES);
    while node::keep_running(&node, Duration::ZERO) {
        audit.begin();
        let state = match io.link.next_state() {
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
                match link::reconnect(&node, &port, config.baud, &mut watchdog) {
                    Some(link) => io.relink(link),
                    None => break,
                }
                continue;
            }
        };
        let published = io.cycle(&state);
        watchdog.tick();
        audit.end(u64::from(published));
    }
    audit.log();
    tracing::info!(guard = ?io.guard_stats(), link = ?io.link.stats(), "motor-io stopping");
    Ok(())
}
