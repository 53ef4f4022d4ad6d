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

#[global_allocator]
static ALLOCATOR: node::alloc::CountingAllocator = node::alloc::CountingAllocator;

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
    let board = link::Port::open(&port, config.baud)?;
    let mut io = cycle::MotorIo::new(ports, board, config.limits.unwrap_or_default());
    tracing::info!(port = %port.display(), domain = %domain, "motor-io ready");
    node::shell::run_loop::<std::convert::Infallible>(&node, || Ok(io.pass(&node)))?;
    let link = io.port.link().map(|l| l.stats());
    tracing::info!(guard = ?io.guard_stats(), ?link, "motor-io stopping");
    Ok(())
}
