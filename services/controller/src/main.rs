//! `controller`: runs one scheme of `control` on the live system. It takes
//! the lease from `motor-io`, then answers every `motor/state` sample with a
//! `motor/command` computed from it and the latest `reference`.
//!
//! `capstan switch SCHEME` swaps the scheme at the next cycle boundary,
//! bumpless (`Controller::take_over`).
//!
//! First part: feedback and feedforward (which need no ADS). The adaptive
//! and mixed schemes refuse to start, or to be switched to, until
//! `ads/shape` exists.

use anyhow::{bail, Context, Result};
use clap::Parser;
use control::{Measurements, Proximal, Reference, Scheme};
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(name = "controller", about = "A control scheme on the live system")]
struct Args {
    #[command(flatten)]
    service: node::ServiceArgs,
    #[arg(long, default_value = "feedback")]
    scheme: Scheme,
    /// This instance's id (the lease is granted to it).
    #[arg(long, default_value_t = 1)]
    instance: u64,
    /// Scenario whose endoscope and calibration protocol to use; default: the paper's.
    #[arg(long)]
    scenario: Option<std::path::PathBuf>,
}

/// How often the loop looks for a new `motor/state` sample.
const POLL: Duration = Duration::from_micros(200);

fn main() -> Result<()> {
    node::init_tracing();
    let args = Args::parse();
    if matches!(args.scheme, Scheme::Adaptive | Scheme::Mixed) {
        bail!(
            "scheme {}: needs ads/shape and config/state, which the live system does not publish yet (the sensing-path issue adds them)",
            args.scheme
        );
    }
    let domain = args.service.domain()?;
    let node = node::open_node(&domain, "controller")?;
    let states = msgs::open_topic::<msgs::MotorState>(&node, msgs::service::MOTOR_STATE)
        .map_err(anyhow::Error::msg)?
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("motor/state subscriber: {e:?}"))?;
    let references = msgs::open_topic::<msgs::Reference>(&node, msgs::service::REFERENCE)
        .map_err(anyhow::Error::msg)?
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("reference subscriber: {e:?}"))?;
    let commands = msgs::open_topic::<msgs::MotorCommand>(&node, msgs::service::MOTOR_COMMAND)
        .map_err(anyhow::Error::msg)?
        .publisher_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("motor/command publisher: {e:?}"))?;
    let switches = node
        .service_builder(&msgs::service::CONTROLLER_SWITCH.try_into()?)
        .request_response::<msgs::SwitchRequest, msgs::SwitchReply>()
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("controller/switch: {e:?}"))?
        .server_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("controller/switch server: {e:?}"))?;
    let lease = request_lease(&node, args.instance)?;
    tracing::info!(scheme = %args.scheme, instance = args.instance, epoch = lease.lease_epoch, "controller has the lease");

    let scenario = eval::Scenario::load(args.scenario.as_deref()).map_err(anyhow::Error::msg)?;
    let cal = eval::experiment::calibration_for(&scenario).context("calibration")?;
    let gains = eval::tune::shipped_gains().map_err(anyhow::Error::msg)?;
    let dt = scenario.control_period_s;
    let mut scheme = control::build(args.scheme, &cal, &gains, dt);
    let mut pending_switch: Option<Scheme> = None;
    let mut last_command = control::Command::default();
    node::systemd::notify_ready();
    let mut watchdog = node::Watchdog::from_env();
    let mut reference = Reference::default();
    let start_ns = node::monotonic_ns();
    let mut seq = 0u64;
    while node.wait(POLL).is_ok() {
        while let Ok(Some(request)) = switches.receive() {
            let reply = match switch_target(request.scheme) {
                Ok(target) => {
                    pending_switch = Some(target);
                    msgs::SwitchReply {
                        accepted: 1,
                        reason: 0,
                    }
                }
                Err(reason) => msgs::SwitchReply {
                    accepted: 0,
                    reason,
                },
            };
            let _ = request.send_copy(reply);
        }
        while let Ok(Some(r)) = references.receive() {
            reference = Reference {
                chi_ref_m: r.chi_ref_m,
                chi_ref_rate_m_per_s: r.chi_ref_rate_m_per_s,
            };
        }
        let mut latest = None;
        while let Ok(Some(s)) = states.receive() {
            latest = Some(*s);
        }
        let Some(state) = latest else {
            continue;
        };
        let m = Measurements {
            time_s: state.header.sample_time_ns.saturating_sub(start_ns) as f64 * 1e-9,
            proximal: state.axes.map(|a| Proximal {
                chi_in_m: a.chi_in_m,
                t_in_n: a.t_in_n,
            }),
            shape: None,
        };
        if let Some(target) = pending_switch.take() {
            // At the cycle boundary: the new scheme continues from the last
            // command (bumpless) and initialises its models from `m`.
            scheme = control::build(target, &cal, &gains, dt);
            scheme.take_over(&last_command);
            tracing::info!(scheme = %target, "switched");
        }
        let cmd = scheme.step(&m, &reference, dt);
        last_command = cmd;
        seq += 1;
        let sample = msgs::MotorCommand {
            header: msgs::Header {
                seq,
                sample_time_ns: node::monotonic_ns(),
            },
            instance_id: args.instance,
            lease_epoch: lease.lease_epoch,
            state_seq: state.header.seq,
            axes: cmd.axes.map(|a| msgs::MotorAxisCommand {
                position_m: a.position_m,
                tension_ff_n: a.tension_ff_n,
                mode: msgs::AxisMode::Position as u8,
            }),
        };
        if let Ok(s) = commands.loan_uninit() {
            let _ = s.write_payload(sample).send();
        }
        watchdog.tick();
    }
    Ok(())
}

/// The scheme a switch request names, or why it cannot run here.
fn switch_target(code: u8) -> Result<Scheme, u8> {
    match Scheme::ALL.get(usize::from(code)) {
        None => Err(msgs::SwitchReply::UNKNOWN_SCHEME),
        Some(Scheme::Adaptive | Scheme::Mixed) => Err(msgs::SwitchReply::NEEDS_SENSING),
        Some(&s) => Ok(s),
    }
}

/// Asks `motor-io` for the lease until it answers (10 s at most).
fn request_lease(
    node: &iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
    instance_id: u64,
) -> Result<msgs::LeaseGrant> {
    let client = node
        .service_builder(&msgs::service::MOTOR_LEASE.try_into()?)
        .request_response::<msgs::LeaseRequest, msgs::LeaseGrant>()
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("motor/lease: {e:?}"))?
        .client_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("motor/lease client: {e:?}"))?;
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        let pending = client
            .send_copy(msgs::LeaseRequest { instance_id })
            .map_err(|e| anyhow::anyhow!("lease request: {e:?}"))?;
        for _ in 0..50 {
            if let Ok(Some(grant)) = pending.receive() {
                return Ok(*grant);
            }
            if node.wait(Duration::from_millis(2)).is_err() {
                bail!("terminated while waiting for the lease");
            }
        }
    }
    bail!(
        "motor-io granted no lease within 10 s: is it running in domain {}?",
        node.config().global.prefix
    )
}
