//! What a console and the gateway send each other, as JSON: small, rare
//! next to telemetry, and readable on the wire when something is wrong.

use serde::{Deserialize, Serialize};

/// The most axes and buttons a snapshot may carry (joydev numbers them
/// in a u8; a gamepad has far fewer).
pub const MAX_AXES: usize = 16;
pub const MAX_BUTTONS: usize = 32;

/// The console's master device as it stands: every axis and button, sent
/// on each change and at a steady rate between, so that a lost or late
/// snapshot is made good by the next and silence means the console is gone.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputSnapshot {
    /// Counts up from 0 for each console session.
    pub seq: u64,
    /// The console's wall clock when the state was read (UNIX ns).
    pub sent_unix_ns: u64,
    /// By joydev number: -32767..=32767.
    pub axes: Vec<i16>,
    /// By joydev number: 0 or 1.
    pub buttons: Vec<u8>,
}

/// An operator command, stamped by its sender.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Command {
    pub sent_unix_ns: u64,
    pub request: Request,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Request {
    /// `capstan teleop enable|disable|status`.
    Teleop(msgs::TeleopCommand),
    /// `capstan switch`.
    Switch(msgs::SwitchRequest),
}

/// The gateway's answer: the process's own reply, or why none was asked.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reply {
    Teleop(msgs::TeleopReply),
    Switch(msgs::SwitchReply),
    /// Not passed on (stale, or the process did not answer): why.
    Refused(String),
}

/// A message that is not what its key carries.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MessageError {
    #[error("{what}: not JSON of its kind: {message}")]
    Decode { what: &'static str, message: String },
    #[error("input snapshot: {count} {what}, at most {max} expected")]
    TooMany {
        what: &'static str,
        count: usize,
        max: usize,
    },
    #[error("input snapshot: button {number} is {value}, expected 0 or 1")]
    Button { number: usize, value: u8 },
}

fn decode<T: for<'de> Deserialize<'de>>(
    what: &'static str,
    bytes: &[u8],
) -> Result<T, MessageError> {
    serde_json::from_slice(bytes).map_err(|e| MessageError::Decode {
        what,
        message: e.to_string(),
    })
}

impl InputSnapshot {
    pub fn decode(bytes: &[u8]) -> Result<Self, MessageError> {
        let s: Self = decode("input snapshot", bytes)?;
        let too_many = |what, count, max| MessageError::TooMany { what, count, max };
        if s.axes.len() > MAX_AXES {
            return Err(too_many("axes", s.axes.len(), MAX_AXES));
        }
        if s.buttons.len() > MAX_BUTTONS {
            return Err(too_many("buttons", s.buttons.len(), MAX_BUTTONS));
        }
        if let Some((number, &value)) = s.buttons.iter().enumerate().find(|(_, &v)| v > 1) {
            return Err(MessageError::Button { number, value });
        }
        Ok(s)
    }

    pub fn encode(&self) -> Vec<u8> {
        serde_json::to_vec(self).expect("a snapshot is plain data")
    }
}

impl Command {
    pub fn decode(bytes: &[u8]) -> Result<Self, MessageError> {
        decode("command", bytes)
    }

    pub fn encode(&self) -> Vec<u8> {
        serde_json::to_vec(self).expect("a command is plain data")
    }
}

impl Reply {
    pub fn decode(bytes: &[u8]) -> Result<Self, MessageError> {
        decode("reply", bytes)
    }

    pub fn encode(&self) -> Vec<u8> {
        serde_json::to_vec(self).expect("a reply is plain data")
    }
}

/// The zenoh attachment of each telemetry message: the gateway's count of
/// what it sent on the key (a receiver counts what the network lost), and
/// its CLOCK_MONOTONIC just before the put (on one machine, a receiver
/// splits a sample's age into the SBC's part and the network's).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TelemetryStamp {
    pub sent: u64,
    pub put_monotonic_ns: u64,
}

impl TelemetryStamp {
    pub fn encode(&self) -> [u8; 16] {
        let mut out = [0; 16];
        out[..8].copy_from_slice(&self.sent.to_le_bytes());
        out[8..].copy_from_slice(&self.put_monotonic_ns.to_le_bytes());
        out
    }

    /// `None` unless `bytes` is one stamp.
    pub fn decode(bytes: &[u8]) -> Option<Self> {
        let bytes: [u8; 16] = bytes.try_into().ok()?;
        let word = |i: usize| u64::from_le_bytes(bytes[i..i + 8].try_into().unwrap_or_default());
        Some(Self {
            sent: word(0),
            put_monotonic_ns: word(8),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_telemetry_stamp_round_trips_and_nothing_else_decodes() {
        let s = TelemetryStamp {
            sent: 42,
            put_monotonic_ns: u64::MAX - 1,
        };
        assert_eq!(TelemetryStamp::decode(&s.encode()), Some(s));
        assert_eq!(TelemetryStamp::decode(&[0; 8]), None);
        assert_eq!(TelemetryStamp::decode(&[]), None);
    }

    #[test]
    fn messages_round_trip() {
        let s = InputSnapshot {
            seq: 7,
            sent_unix_ns: 1,
            axes: vec![0, -32767, 32767],
            buttons: vec![0, 1],
        };
        assert_eq!(InputSnapshot::decode(&s.encode()), Ok(s));
        let c = Command {
            sent_unix_ns: 5,
            request: Request::Teleop(msgs::TeleopCommand {
                command: msgs::TeleopCommand::ENABLE,
            }),
        };
        assert_eq!(Command::decode(&c.encode()), Ok(c));
        let r = Reply::Refused("stale".into());
        assert_eq!(Reply::decode(&r.encode()), Ok(r));
    }

    #[test]
    fn a_bad_snapshot_is_refused_by_name() {
        let e = InputSnapshot::decode(b"{\"seq\":1}").unwrap_err();
        assert!(e.to_string().starts_with("input snapshot:"), "{e}");
        let big = format!(
            "{{\"seq\":1,\"sent_unix_ns\":1,\"axes\":{:?},\"buttons\":[]}}",
            vec![0; 17]
        );
        let e = InputSnapshot::decode(big.as_bytes()).unwrap_err();
        assert!(e.to_string().contains("17 axes"), "{e}");
        let e =
            InputSnapshot::decode(b"{\"seq\":1,\"sent_unix_ns\":1,\"axes\":[],\"buttons\":[0,2]}")
                .unwrap_err();
        assert!(e.to_string().contains("button 1 is 2"), "{e}");
        assert!(Command::decode(b"not json").is_err());
    }
}
