//! `teleop`: the operator drives the tip from a master device. The
//! device's events (the Linux joystick interface, or a FIFO standing in
//! for it) become the operator's reference on `teleop/reference`, under
//! the CRTK operating states; `reference` makes it the system's while this
//! process holds the `reference/lease` (asked for on enable, given back on
//! disable). `capstan teleop enable|disable|status` commands it.

use anyhow::{Context, Result};
use clap::Parser;

mod core;
mod device;
mod evdev_device;
mod ports;

/// The loop's period: the controller's.
const PERIOD: std::time::Duration = std::time::Duration::from_millis(1);

#[derive(Parser)]
#[command(name = "teleop", about = "Teleoperation from a master device")]
struct Args {
    #[command(flatten)]
    service: node::ServiceArgs,
    /// The joystick device (`/dev/input/jsN`), or a FIFO a simulated
    /// master device writes to.
    #[arg(long, default_value = "/dev/input/js0")]
    device: std::path::PathBuf,
    /// Read an evdev gamepad (`/dev/input/eventN`) instead, its axes and
    /// buttons numbered as joydev numbers them, so the same mapping serves.
    #[arg(long, conflicts_with = "device")]
    evdev: Option<std::path::PathBuf>,
    /// The device's mapping (TOML); default: a generic gamepad's.
    #[arg(long)]
    mapping: Option<std::path::PathBuf>,
    /// How deflection becomes motion.
    #[arg(long, value_enum, default_value_t = ModeArg::Rate)]
    mode: ModeArg,
    /// Scenario whose reference range is the workspace; default: the paper's.
    #[arg(long)]
    scenario: Option<std::path::PathBuf>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ModeArg {
    Rate,
    Position,
}

fn main() -> Result<()> {
    node::init_tracing();
    let args = Args::parse();
    let mapping = teleop::Mapping::load(args.mapping.as_deref())?;
    let scenario = setup::Scenario::load(args.scenario.as_deref())?;
    let r = &scenario.reference;
    let limits = teleop::Limits::for_workspace(r.min_mm, r.max_mm);
    let mode = match args.mode {
        ModeArg::Rate => teleop::Mode::Rate,
        ModeArg::Position => teleop::Mode::Position,
    };
    let node = node::open_node(&args.service.domain()?, "teleop")?;
    let instance_id = msgs::InstanceName::parse("teleop")?.id();
    let news = match &args.evdev {
        Some(path) => {
            let name = format!("{} (evdev)", path.display());
            device::spawn(evdev_device::EvdevPath(path.clone()), name)
        }
        None => device::spawn(args.device.clone(), args.device.display().to_string()),
    }
    .context("starting the device's thread")?;
    let mut process = node::Process::new(
        core::TeleopCore::new(mapping, limits, mode, instance_id),
        ports::Ports::open(&node, news)?,
    );
    tracing::info!("teleop ready: DISABLED");
    // The device's input is taken as it comes, not at the next period.
    process.run_woken(&node, PERIOD, |p| &p.device_ready);
    Ok(())
}
