//! `capstan teleop enable|disable|status`: the operator's commands to the
//! teleop process, answered with the CRTK state after them.

use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::time::Duration;

/// The deployed system's master device FIFO (the sim profile makes it).
const DEPLOYED_DEVICE: &str = "/run/capstan/master.fifo";

/// The FIFO a teleop process reads: `given`, else the one `capstan up`
/// made for `domain`, else the deployed one.
pub fn master_device(given: Option<PathBuf>, domain: &node::Domain) -> Result<PathBuf> {
    if let Some(path) = given {
        return Ok(path);
    }
    use std::os::unix::fs::FileTypeExt;
    let up = crate::system::run_dir(domain.name()).join("master.fifo");
    let candidates = [up, PathBuf::from(DEPLOYED_DEVICE)];
    let fifo = |p: &&PathBuf| std::fs::metadata(p).is_ok_and(|m| m.file_type().is_fifo());
    match candidates.iter().find(fifo) {
        Some(p) => Ok(p.clone()),
        None => bail!(
            "no master device FIFO at {} or {}: start the system (capstan up) or give --device",
            candidates[0].display(),
            candidates[1].display()
        ),
    }
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Action {
    /// ENABLED: the tip follows the master device while the deadman is held.
    Enable,
    /// DISABLED: the tip holds, and the generated reference takes over again.
    Disable,
    /// Print the state.
    Status,
}

pub fn command(action: Action, via: crate::remote::Via) -> Result<()> {
    let command = msgs::TeleopCommand {
        command: match action {
            Action::Enable => msgs::TeleopCommand::ENABLE,
            Action::Disable => msgs::TeleopCommand::DISABLE,
            Action::Status => msgs::TeleopCommand::STATUS,
        },
    };
    let reply = match via {
        crate::remote::Via::Local(domain) => {
            let node = crate::live::observer(domain, "capstan-teleop")?;
            ask(&node, command).with_context(|| format!("in domain {domain}"))?
        }
        crate::remote::Via::Remote(link) => {
            match link.command(remote::message::Request::Teleop(command))? {
                remote::message::Reply::Teleop(r) => r,
                remote::message::Reply::Refused(why) => bail!("teleop: {why}"),
                other => bail!("teleop: the gateway answered {other:?}"),
            }
        }
    };
    let state = remote::operator::teleop_outcome(reply).map_err(anyhow::Error::msg)?;
    println!("{state}");
    Ok(())
}

/// Sends `command` and waits up to 2 s for teleop's reply.
fn ask(
    node: &iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>,
    command: msgs::TeleopCommand,
) -> Result<msgs::TeleopReply> {
    let client = msgs::client::<msgs::TeleopCommand, msgs::TeleopReply>(
        node,
        msgs::service::TELEOP_COMMAND,
    )?;
    node::ask(&client, command, Duration::from_secs(2))
        .map_err(|e| anyhow::anyhow!("sending the teleop command: {e}"))?
        .ok_or_else(|| anyhow::anyhow!("teleop did not answer within 2 s: is it running?"))
}
