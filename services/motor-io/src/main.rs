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
use std::time::Instant;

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
    let iox = |e: &dyn std::fmt::Debug| anyhow::anyhow!("iceoryx2: {e:?}");
    let state_pub = msgs::publisher::<msgs::MotorState>(&node, msgs::service::MOTOR_STATE)
        .map_err(anyhow::Error::msg)?;
    let command_sub = msgs::subscriber::<msgs::MotorCommand>(&node, msgs::service::MOTOR_COMMAND)
        .map_err(anyhow::Error::msg)?;
    let state_ready = msgs::open_event(&node, msgs::service::MOTOR_STATE_READY)
        .map_err(anyhow::Error::msg)?
        .notifier_builder()
        .create()
        .map_err(|e| iox(&e))?;
    let lease_server = msgs::open_request_response::<msgs::LeaseRequest, msgs::LeaseGrant>(
        &node,
        msgs::service::MOTOR_LEASE,
    )
    .map_err(anyhow::Error::msg)?
    .server_builder()
    .create()
    .map_err(|e| iox(&e))?;

    let mut link = link::BoardLink::open(&port, config.baud)?;
    let mut guard = CommandGuard::new(config.limits.unwrap_or_default(), [0.0; 2]);
    let mut epoch = 0u64;
    let mut seq = 0u64;
    let mut last_cycle: Option<Instant> = None;
    let start = Instant::now();
    let mut watchdog = node::Watchdog::from_env();
    node::systemd::notify_ready();
    tracing::info!(port = %port.display(), domain = %domain, "motor-io ready");
    while node.wait(std::time::Duration::ZERO).is_ok() {
        let Some(state) = link.next_state()? else {
            continue; // read timeout: the board is silent; keep waiting
        };
        let now = start.elapsed().as_secs_f64();
        let dt = last_cycle
            .replace(Instant::now())
            .map_or(1e-3, |t| t.elapsed().as_secs_f64());
        if seq == 0 {
            guard = CommandGuard::new(config.limits.unwrap_or_default(), link::positions_m(&state));
        }
        while let Ok(Some(request)) = lease_server.receive() {
            epoch += 1;
            let lease = Lease {
                instance_id: request.instance_id,
                epoch,
            };
            guard.grant(lease);
            tracing::info!(instance = lease.instance_id, epoch, "lease granted");
            let _ = request.send_copy(msgs::LeaseGrant {
                instance_id: lease.instance_id,
                lease_epoch: epoch,
            });
        }
        while let Ok(Some(sample)) = command_sub.receive() {
            if let Err(why) = guard.accept(now, &link::to_guard(&sample)) {
                tracing::debug!("command refused: {why}");
            }
        }
        let out = guard.output(now, dt);
        link.send_command(&out)?;
        seq += 1;
        let lease = guard.lease().unwrap_or_default();
        let message = link::motor_state(seq, node::monotonic_ns(), &state, out.holding, lease);
        if let Ok(s) = state_pub.loan_uninit() {
            let _ = s.write_payload(message).send();
        }
        let _ = state_ready.notify();
        watchdog.tick();
    }
    tracing::info!(guard = ?guard.stats(), link = ?link.stats(), "motor-io stopping");
    Ok(())
}
