//! `gateway`: Capstan's edge to the network, on zenoh. Chosen topics go
//! out as JSON at a screen's rates; a console's master device and its
//! commands come in, each stamped by its sender and dropped when stale.
//! The session is mutually authenticated TLS with access control: any
//! certificate of the system's CA may watch, only the consoles named may
//! command. A normal-priority process: the real-time loop never waits on
//! it (iceoryx2 publishers do not wait for a slow subscriber).

use anyhow::{Context, Result};
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

mod commands;
mod counters;
mod device;
mod input;
mod queries;
mod refusals;
mod status;
mod telemetry;

/// Where the deployment keeps the gateway's config.
const DEPLOYED_CONFIG: &str = "/etc/capstan/gateway.toml";
/// The longest the loop sleeps with no motor state to wake it.
const IDLE: Duration = Duration::from_millis(10);

#[derive(Parser)]
#[command(
    name = "gateway",
    about = "Capstan's edge to the network (zenoh, mutual TLS)"
)]
struct Args {
    #[command(flatten)]
    service: node::ServiceArgs,
}

/// The exit status when the config or the certificates cannot be used
/// (sysexits' EX_CONFIG): the unit does not restart on it
/// (`RestartPreventExitStatus=`), since a restart would fail the same way.
const EX_CONFIG: u8 = 78;

fn main() -> ExitCode {
    let refusals = refusals::Refusals::default();
    node::init_tracing_with(refusals.layer());
    let args = Args::parse();
    let (config, zenoh_config) = match configure(&args) {
        Ok(configured) => configured,
        Err(e) => {
            eprintln!("Error: {e:?}");
            return ExitCode::from(EX_CONFIG);
        }
    };
    match run(&args, &config, zenoh_config, refusals) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {e:?}");
            ExitCode::FAILURE
        }
    }
}

/// The gateway's config and zenoh's, each field and certificate checked.
fn configure(args: &Args) -> Result<(remote::GatewayConfig, zlink::zenoh::Config)> {
    let path = args
        .service
        .config
        .clone()
        .unwrap_or_else(|| PathBuf::from(DEPLOYED_CONFIG));
    let config = load(&path)?;
    let zenoh_config = zlink::gateway_config(&config)
        .with_context(|| format!("{}: the zenoh session it describes", path.display()))?;
    Ok((config, zenoh_config))
}

fn run(
    args: &Args,
    config: &remote::GatewayConfig,
    zenoh_config: zlink::zenoh::Config,
    refusals: refusals::Refusals,
) -> Result<()> {
    let keys = config.keys();
    let domain = args.service.domain()?;
    let session = zlink::open(zenoh_config)
        .with_context(|| format!("listening on {}", config.listen.join(", ")))?;
    let counters = counters::Counters::default();
    status::spawn(domain.clone(), &session, keys.status())?;
    commands::spawn(domain.clone(), &session, config, counters.clone())?;
    input::spawn(session.clone(), config, counters.clone())?;
    let node = node::open_node(&domain, "gateway")?;
    let mut telemetry = telemetry::Telemetry::open(&node, &session, config)?;
    let mut report = counters::Report::open(&session, &keys, counters, refusals)?;
    let wake = msgs::listener(&node, msgs::service::MOTOR_STATE_READY)?;
    tracing::info!(
        "gateway for {} ready on {} ({} consoles may command)",
        config.system,
        config.listen.join(", "),
        config.access.consoles.len()
    );
    node::shell::run_loop(&node, || {
        // Woken by each motor state, so telemetry leaves as it is made.
        node::event::wait_for(&wake, IDLE);
        let now_ns = node::monotonic_ns();
        let sent = telemetry.pass(&node, now_ns);
        report.pass(now_ns, telemetry.lanes());
        Ok::<_, std::convert::Infallible>(node::shell::Pass::Cycled(sent))
    })
    .ok();
    Ok(())
}

fn load(path: &std::path::Path) -> Result<remote::GatewayConfig> {
    let config: remote::GatewayConfig = node::load_toml(path, |c: &remote::GatewayConfig| {
        c.validate().map_err(|e| (e.field, e.message))
    })?;
    Ok(config)
}
