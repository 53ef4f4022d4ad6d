//! `capstan fault`: breaks a running system on purpose, to see it cope.
//! Hardware faults go to the simulated rig (`sim/fault`); a broken
//! controller, a rogue publisher and a broken angle-detecting system are
//! played by this process, which prints what `motor-io` did meanwhile.

use anyhow::{anyhow, bail, Result};
use iceoryx2::node::Node;
use iceoryx2::service::ipc::Service as Ipc;
use msgs::commanding::{position_command, CommandPorts};
use msgs::fault::{FaultReply, FaultRequest, ImuFault, SimFault};
use serde::Serialize;
use std::time::{Duration, Instant};

#[derive(clap::Subcommand)]
pub enum FaultCommand {
    /// An ADS module on the simulated rig's I2C bus: unplugged, frozen
    /// (constant data), saturated (full scale), NACKing, or healthy again.
    Imu {
        #[arg(value_enum)]
        module: Module,
        #[arg(value_enum)]
        fault: ImuKind,
        /// For `nacks`: the share of transactions refused, per mille.
        #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u16).range(0..=1000))]
        per_mille: u16,
    },
    /// Pull the motor board's serial cable on the simulated rig for this
    /// long, then plug it back in.
    Serial {
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..=i64::from(msgs::fault::MAX_UNPLUGGED_MS)))]
        unplug_ms: u32,
    },
    /// Play a broken controller that takes the lease and sends non-finite
    /// (`nan`) or absurd (`absurd`: 1 m) commands, or a rogue publisher
    /// that sends plausible commands without the lease (`rogue`); prints
    /// what `motor-io` reported meanwhile, as JSON.
    Commands {
        #[arg(value_enum)]
        kind: CommandKind,
        #[arg(long, default_value_t = 1.0, value_parser = seconds)]
        for_s: f64,
    },
    /// Play a broken angle-detecting system: publish `ads/shape` samples
    /// with non-finite angles (flagged healthy) at 200 Hz beside the real one.
    Shape {
        #[arg(long, default_value_t = 1.0, value_parser = seconds)]
        for_s: f64,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum Module {
    Tip,
    Base,
    Proximal,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ImuKind {
    Healthy,
    Unplugged,
    Frozen,
    Saturated,
    Nacks,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CommandKind {
    Nan,
    Absurd,
    Rogue,
}

fn seconds(s: &str) -> Result<f64, node::RangeError> {
    node::parse_in_range(s, 0.01, 600.0, "a duration in s")
}

pub fn run(command: FaultCommand, domain: &node::Domain) -> Result<()> {
    let node = node::open_node(domain, "capstan-fault")?;
    match command {
        FaultCommand::Imu {
            module,
            fault,
            per_mille,
        } => {
            let fault = match fault {
                ImuKind::Healthy => ImuFault::Healthy,
                ImuKind::Unplugged => ImuFault::Unplugged,
                ImuKind::Frozen => ImuFault::Frozen,
                ImuKind::Saturated => ImuFault::Saturated,
                ImuKind::Nacks => ImuFault::Nacks { per_mille },
            };
            let module = module as u8;
            inject(&node, SimFault::Imu { module, fault })
        }
        FaultCommand::Serial { unplug_ms } => {
            inject(&node, SimFault::SerialUnplugged { for_ms: unplug_ms })
        }
        FaultCommand::Commands { kind, for_s } => {
            let report = bad_commands(&node, kind, Duration::from_secs_f64(for_s))?;
            println!("{}", serde_json::to_string_pretty(&report)?);
            Ok(())
        }
        FaultCommand::Shape { for_s } => {
            let sent = bad_shapes(&node, Duration::from_secs_f64(for_s))?;
            println!("{}", serde_json::json!({ "shapes_sent": sent }));
            Ok(())
        }
    }
}

/// Asks the simulated rig for `fault` and waits for its answer.
fn inject(node: &Node<Ipc>, fault: SimFault) -> Result<()> {
    let client = msgs::client::<FaultRequest, FaultReply>(node, msgs::service::SIM_FAULT)?;
    let pending = client
        .send_copy(fault.to_request())
        .map_err(|e| anyhow!("sending the fault request: {e:?}"))?;
    let deadline = Instant::now() + Duration::from_secs(2);
    while Instant::now() < deadline {
        if let Some(reply) = pending.receive().map_err(|e| anyhow!("{e:?}"))? {
            if reply.accepted == 1 {
                return Ok(());
            }
            bail!("rig-sim refused {fault:?} (its log says why)");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    bail!("no simulated rig answered sim/fault within 2 s: is rig-sim running (sim profile)?")
}

/// What `motor-io` reported while the bad commands went out.
#[derive(Debug, Default, Serialize)]
pub struct CommandsReport {
    pub kind: &'static str,
    pub commands_sent: u64,
    pub states_seen: u64,
    /// Whether `motor-io` granted this process the lease.
    pub lease_granted: bool,
    /// States that named this process as the holder.
    pub states_holding_lease: u64,
    pub states_holding: u64,
    pub states_rejecting: u64,
    /// The holder's commands `motor-io` refused as invalid, during the run.
    pub rejected_commands: u64,
    /// From the first command until the lease went to another instance
    /// (a standby or the restarted controller took over).
    pub lease_lost_after_s: Option<f64>,
    /// The largest distance either tendon moved from where it was when the
    /// first command went out, while this process held the lease.
    pub largest_motion_while_holding_m: f64,
}

fn bad_commands(node: &Node<Ipc>, kind: CommandKind, span: Duration) -> Result<CommandsReport> {
    let ports = CommandPorts::open(node)?;
    let name = match kind {
        CommandKind::Rogue => "fault-rogue",
        _ => "fault-broken",
    };
    let me = msgs::InstanceName::parse(name)?.id();
    let epoch = match kind {
        // A rogue makes up a lease it was never granted.
        CommandKind::Rogue => 1,
        CommandKind::Nan | CommandKind::Absurd => take_lease(node, &ports, me)?,
    };
    let position_m = match kind {
        CommandKind::Nan => f64::NAN,
        CommandKind::Absurd => 1.0,
        CommandKind::Rogue => 5e-3,
    };
    let mut report = CommandsReport {
        kind: match kind {
            CommandKind::Nan => "nan",
            CommandKind::Absurd => "absurd",
            CommandKind::Rogue => "rogue",
        },
        lease_granted: kind != CommandKind::Rogue,
        ..CommandsReport::default()
    };
    let start = Instant::now();
    let mut first: Option<(u32, [f64; 2])> = None;
    while start.elapsed() < span {
        if !node::keep_running(node, Duration::ZERO) {
            bail!("interrupted");
        }
        node::event::wait_for(&ports.state_ready, Duration::from_millis(10));
        while let Some(state) = ports.states.receive().map_err(|e| anyhow!("{e:?}"))? {
            let (rejected_at_start, from_m) =
                *first.get_or_insert((state.rejected_commands, state.axes.map(|a| a.chi_in_m)));
            observe(&mut report, &state, (me, epoch), from_m, start);
            report.rejected_commands =
                u64::from(state.rejected_commands.saturating_sub(rejected_at_start));
            report.commands_sent += 1;
            let cmd = position_command(
                &state,
                (me, epoch),
                report.commands_sent,
                node::monotonic_ns(),
                [position_m; 2],
            );
            ports.send(cmd);
        }
    }
    Ok(report)
}

fn observe(
    report: &mut CommandsReport,
    state: &msgs::MotorState,
    lease: (u64, u64),
    from_m: [f64; 2],
    start: Instant,
) {
    report.states_seen += 1;
    let holds_lease = (state.lease_instance_id, state.lease_epoch) == lease;
    if holds_lease {
        report.states_holding_lease += 1;
        for (a, from) in state.axes.iter().zip(from_m) {
            let moved = (a.chi_in_m - from).abs();
            report.largest_motion_while_holding_m =
                report.largest_motion_while_holding_m.max(moved);
        }
    } else if report.lease_granted && report.states_holding_lease > 0 {
        report
            .lease_lost_after_s
            .get_or_insert(start.elapsed().as_secs_f64());
    }
    report.states_holding += u64::from(state.io_flags & msgs::MotorState::HOLDING != 0);
    report.states_rejecting += u64::from(state.io_flags & msgs::MotorState::REJECTING != 0);
}

/// Asks `motor-io` for the lease; its epoch.
fn take_lease(node: &Node<Ipc>, ports: &CommandPorts, me: u64) -> Result<u64> {
    let deadline = Instant::now() + Duration::from_secs(2);
    let alive = || {
        node::keep_running(node, Duration::ZERO)
            .then_some(())
            .ok_or_else(|| "interrupted".to_string())
    };
    ports
        .take_lease(me, deadline, alive)
        .map_err(|e| anyhow!("{e} (waited 2 s)"))
}

/// Publishes non-finite `ads/shape` samples flagged healthy for `span`.
fn bad_shapes(node: &Node<Ipc>, span: Duration) -> Result<u64> {
    let shapes = msgs::publisher::<msgs::AdsShape>(node, msgs::service::ADS_SHAPE)?;
    let mut ticker = node::Ticker::new(Duration::from_millis(5));
    let start = Instant::now();
    let mut sent = 0u64;
    while start.elapsed() < span && node::keep_running(node, Duration::ZERO) {
        sent += 1;
        let shape = msgs::AdsShape {
            header: msgs::Header {
                seq: sent,
                sample_time_ns: node::monotonic_ns(),
            },
            theta_rad: [f64::NAN, f64::INFINITY],
            phi_l_rad: f64::NAN,
            failed_modules: 0,
        };
        if shapes.send_copy(shape).is_err() {
            bail!("publishing on ads/shape failed");
        }
        ticker.wait();
    }
    Ok(sent)
}
