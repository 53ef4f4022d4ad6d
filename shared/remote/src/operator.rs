//! The operator's commands as a person gives them and reads their answers:
//! a switch request from a scheme's name, and each process's reply in
//! words. The CLI (on the SBC or through the gateway) and the live view's
//! services say the same, and the checks stay the answering process's own.

use control::Scheme;
use msgs::{SwitchReply, SwitchRequest, TeleopCommand, TeleopReply};

/// A switch request that cannot be made.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RequestError {
    #[error("say what to switch: a scheme, or an instance to take the lease")]
    Nothing,
    #[error(transparent)]
    Instance(#[from] msgs::InstanceNameError),
}

/// The `controller/switch` request for `scheme` (or none: keep it) and the
/// instance that should take the lease (or none: whichever holds it).
pub fn switch_request(
    scheme: Option<Scheme>,
    instance: Option<&str>,
) -> Result<SwitchRequest, RequestError> {
    let instance_id = match instance {
        Some(name) => msgs::InstanceName::parse(name)?.id(),
        None if scheme.is_none() => return Err(RequestError::Nothing),
        None => 0,
    };
    Ok(SwitchRequest {
        instance_id,
        scheme: scheme.map_or(SwitchRequest::KEEP_SCHEME, Scheme::code),
        take_lease: u8::from(instance.is_some()),
    })
}

/// Whether `who` took `request`, and why not.
pub fn switch_outcome(reply: SwitchReply, request: SwitchRequest, who: &str) -> Result<(), String> {
    let scheme = Scheme::ALL
        .get(usize::from(request.scheme))
        .map_or("the scheme".into(), |s| s.to_string());
    match (reply.accepted, reply.reason) {
        (1, _) => Ok(()),
        (_, SwitchReply::NEEDS_SENSING) => Err(format!(
            "{scheme} needs ads/shape, which this system does not publish yet"
        )),
        (_, SwitchReply::UNSAFE) => Err(format!(
            "{who} refused: {scheme} is known to be unsafe on the live system"
        )),
        (_, r) => Err(format!("{who} refused (reason {r})")),
    }
}

/// The teleop command an action names (`enable`, `disable`, `status`).
pub fn teleop_command(action: &str) -> Option<TeleopCommand> {
    let command = match action {
        "enable" => TeleopCommand::ENABLE,
        "disable" => TeleopCommand::DISABLE,
        "status" => TeleopCommand::STATUS,
        _ => return None,
    };
    Some(TeleopCommand { command })
}

/// The CRTK name of a `teleop/state` state code.
pub fn teleop_state_name(code: u8) -> &'static str {
    teleop::OperatingState::from_code(code).map_or("UNKNOWN", teleop::OperatingState::crtk)
}

/// Teleop's state after the command, or why it refused.
pub fn teleop_outcome(reply: TeleopReply) -> Result<&'static str, String> {
    let state = teleop_state_name(reply.state);
    if reply.accepted == 0 {
        return Err(format!(
            "teleop refused: it is {state} (the master device is gone: reconnect it, then enable)"
        ));
    }
    Ok(state)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_switch_names_a_scheme_or_an_instance() {
        assert_eq!(switch_request(None, None), Err(RequestError::Nothing));
        let r = switch_request(Some(Scheme::Mixed), None).unwrap();
        assert_eq!((r.instance_id, r.scheme, r.take_lease), (0, 3, 0));
        let r = switch_request(None, Some("b")).unwrap();
        assert_eq!(r.scheme, SwitchRequest::KEEP_SCHEME);
        assert_eq!(r.take_lease, 1);
        assert!(switch_request(None, Some("Not A Name")).is_err());
    }

    #[test]
    fn a_refusal_says_why() {
        let request = switch_request(Some(Scheme::Adaptive), None).unwrap();
        let refused = |reason| SwitchReply {
            accepted: 0,
            reason,
        };
        let unsafe_ = switch_outcome(refused(SwitchReply::UNSAFE), request, "the controller");
        assert!(unsafe_
            .unwrap_err()
            .contains("adaptive is known to be unsafe"));
        let sensing = switch_outcome(refused(SwitchReply::NEEDS_SENSING), request, "c");
        assert!(sensing.unwrap_err().contains("needs ads/shape"));
        let ok = SwitchReply {
            accepted: 1,
            reason: 0,
        };
        assert_eq!(switch_outcome(ok, request, "c"), Ok(()));
        let gone = TeleopReply {
            state: 3,
            accepted: 0,
        };
        assert!(teleop_outcome(gone).unwrap_err().contains("FAULT"));
        assert_eq!(teleop_command("pause"), None);
    }
}
