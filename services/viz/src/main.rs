//! `viz`: the live view. The running system as Foxglove channels on a
//! WebSocket (the Foxglove SDK's server): the tip against its reference,
//! the tendons, `Phi_L`, the controller, guard and teleop state, the
//! services, a 3D scene and a log of what changed, decimated to a
//! screen's rates; the operator's scheme switch and teleop enable as
//! Foxglove services. A normal-priority process: iceoryx2 publishers never
//! wait for it, and each client's queue is bounded (the oldest dropped).

use anyhow::{Context, Result};
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicU64;
use std::sync::Arc;
use std::time::Duration;

mod actions;
mod channels;
mod config;
mod events;
mod feeds;
mod live;
mod scene;
mod status;
mod views;

/// The view's pace: twice its fastest channel's rate, so a wake-up a
/// little early never skips a send. (Woken by every motor state, 1 kHz,
/// it used a tenth of a core for a screen's 100 Hz.) The subscribers'
/// 64-sample buffers hold more than a period of the 1 kHz topics.
fn pace(config: &config::VizConfig) -> Duration {
    Duration::from_secs_f64(0.5 / config.rate_hz.max(config.scene_rate_hz))
}

/// The exit status when the config, scenario, calibration or certificate
/// cannot be used (sysexits' EX_CONFIG): the unit does not restart on it.
const EX_CONFIG: u8 = 78;

#[derive(Parser)]
#[command(name = "viz", about = "Capstan's live view for Foxglove (WebSocket)")]
struct Args {
    #[command(flatten)]
    service: node::ServiceArgs,
    /// HOST:PORT to serve on, over the config's `addr`.
    #[arg(long)]
    viz_addr: Option<String>,
    /// The scenario: which endoscope the scene draws.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// The calibration whose lookup tables turn bending angles into tip
    /// displacement, as the controller's do (default: the shipped one).
    #[arg(long)]
    calibration: Option<PathBuf>,
}

/// Everything read from files before the server starts.
struct Setup {
    config: config::VizConfig,
    lookup: [control::lookup::LookupTable; msgs::DOFS],
    dims: scene::Dimensions,
    tls: Option<foxglove::websocket::TlsIdentity>,
}

fn main() -> ExitCode {
    node::init_tracing();
    let args = Args::parse();
    let setup = match configure(&args) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("Error: {e:?}");
            return ExitCode::from(EX_CONFIG);
        }
    };
    match run(&args, setup) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {e:?}");
            ExitCode::FAILURE
        }
    }
}

fn configure(args: &Args) -> Result<Setup> {
    let mut config = match &args.service.config {
        Some(path) => node::load_toml(path, |c: &config::VizConfig| {
            c.validate().map_err(|e| (e.field, e.message))
        })?,
        None => config::VizConfig::default(),
    };
    if let Some(addr) = &args.viz_addr {
        config.addr = addr.clone();
        config
            .validate()
            .map_err(|e| anyhow::anyhow!("--viz-addr {addr}: {e}"))?;
    }
    let scenario = setup::Scenario::load(args.scenario.as_deref())?;
    let file = setup::CalibrationFile::load_checked(args.calibration.as_deref(), &scenario)?;
    let lookup = file.calibration.dofs.map(|d| d.lookup);
    let tls = match &config.tls {
        Some(t) => {
            let read =
                |p: &PathBuf| std::fs::read(p).with_context(|| format!("tls: {}", p.display()));
            Some(foxglove::websocket::TlsIdentity {
                cert: read(&t.certificate)?,
                key: read(&t.key)?,
            })
        }
        None => None,
    };
    Ok(Setup {
        config,
        lookup,
        dims: scene::Dimensions::of(scenario.endoscope),
        tls,
    })
}

fn run(args: &Args, setup: Setup) -> Result<()> {
    let domain = args.service.domain()?;
    let requests_refused = Arc::new(AtomicU64::new(0));
    let services = actions::start(domain.clone(), requests_refused.clone())?;
    let addr = setup.config.socket_addr()?;
    let mut server = foxglove::WebSocketServer::new()
        .name(format!("capstan ({domain})"))
        .bind(addr.ip().to_string(), addr.port())
        .message_backlog_size(setup.config.backlog)
        .services(services);
    if let Some(tls) = setup.tls {
        server = server.tls(tls);
    }
    let server = server
        .start_blocking()
        .with_context(|| format!("serving on {addr}"))?;
    let node = node::open_node(&domain, "viz")?;
    let mut view = live::LiveView::open(
        &node,
        &setup.config,
        setup.lookup,
        setup.dims,
        requests_refused,
    )?;
    status::spawn(domain.clone())?;
    let mut ticker = node::Ticker::new(pace(&setup.config));
    let scheme = if setup.config.tls.is_some() {
        "wss"
    } else {
        "ws"
    };
    tracing::info!(
        "live view on {scheme}://{addr} at {} Hz (scene {} Hz)",
        setup.config.rate_hz,
        setup.config.scene_rate_hz
    );
    node::shell::run_loop(&node, || {
        ticker.wait();
        let sent = view.pass(node::monotonic_ns(), server.client_count());
        Ok::<_, std::convert::Infallible>(node::shell::Pass::Cycled(sent))
    })
    .ok();
    server.stop().wait_blocking();
    Ok(())
}
