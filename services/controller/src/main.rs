//! `controller`: runs one scheme of `control` on the live system. It sleeps
//! on `motor-io`'s state-ready event (the listener's timed wait: no busy
//! spin; iceoryx2 0.10's WaitSet allocates on every wait, the listener does
//! not) and answers every `motor/state` sample with a `motor/command`
//! computed from it and the latest `reference` — published only while
//! `motor-io` names this instance as the lease holder. Otherwise it runs as
//! a shadow: same measurements, same scheme, commands not sent, ready to
//! take over bumplessly (`capstan switch --instance NAME`, or on its own
//! when a `--standby` sees the active instance fall silent).
//!
//! `capstan switch SCHEME` swaps the scheme at the next cycle boundary,
//! bumpless (`Controller::take_over`). The adaptive and mixed schemes
//! refuse to start, or to be switched to, until `ads/shape` exists.

mod ports;
mod startup;

use anyhow::{Context, Result};
use clap::Parser;
use control::Scheme;

use std::time::Duration;

#[derive(Parser)]
#[command(name = "controller", about = "A control scheme on the live system")]
struct Args {
    #[command(flatten)]
    service: node::ServiceArgs,
    #[arg(long, default_value = "feedback")]
    scheme: Scheme,
    /// This instance's name: the lease, `capstan switch --instance` and
    /// `controller/status` know it by it.
    #[arg(long, default_value = "main")]
    instance: String,
    /// Start as a shadow; take the lease when asked or when the active
    /// instance falls silent.
    #[arg(long)]
    standby: bool,
    /// Scenario (control period, ADS rate, the endoscope the calibration
    /// must fit); default: the paper's.
    #[arg(long)]
    scenario: Option<std::path::PathBuf>,
    /// Calibration file (`capstan calibrate` writes one); default: the
    /// simulated rig's, shipped in `data/calibration-sim.toml`.
    #[arg(long)]
    calibration: Option<std::path::PathBuf>,
    /// How long adaptive and mixed wait at start for `ads/shape`.
    #[arg(long, default_value_t = 10.0)]
    sensing_timeout_s: f64,
}

#[global_allocator]
static ALLOCATOR: node::alloc::CountingAllocator = node::alloc::CountingAllocator;

/// No `motor/state` for this long: say so (the loop and the watchdog go on).
const STATE_DEADLINE: Duration = Duration::from_millis(100);

fn main() -> Result<()> {
    node::init_tracing();
    let args = Args::parse();
    let name = msgs::InstanceName::parse(&args.instance)?;
    let domain = args.service.domain()?;
    let node = node::open_node(&domain, "controller")?;
    let ports = ports::Ports::open(&node, name)?;
    if args.scheme.needs_shape() {
        startup::wait_for_sensing(
            &node,
            &ports,
            Duration::from_secs_f64(args.sensing_timeout_s),
        )
        .with_context(|| format!("scheme {}", args.scheme))?;
    }
    let identity = motor_path::Identity {
        name,
        primary: !args.standby,
    };
    let core = startup::core(
        identity,
        args.scheme,
        args.scenario.as_deref(),
        args.calibration.as_deref(),
    )?;
    let mut process = node::Process::new(core, ports);
    tracing::info!(instance = %name, scheme = %args.scheme, standby = args.standby, domain = %domain, "controller ready");
    let pace = node::shell::OnEvent {
        announces: "motor/state (is motor-io running?)",
        silence: STATE_DEADLINE,
    };
    pace.run(&node, &mut process, |p| &p.motor.state_ready)?;
    tracing::info!("controller stopping");
    Ok(())
}
