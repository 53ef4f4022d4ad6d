//! The messages between the PC and the motor board, and their byte layout
//! (little endian). Every frame on the wire is
//! `COBS(kind u8, seq u16, payload, crc16 u16) 0x00`.

use crate::scale;
use crate::setpoint::{AxisOrder, AxisSetpoint};

/// Motor axes on the board: DOF-1 and DOF-2 bending, and a third axis.
pub const AXES: usize = 3;

pub(crate) const KIND_COMMAND: u8 = 0x01;
pub(crate) const KIND_HEARTBEAT: u8 = 0x02;
pub(crate) const KIND_STATE: u8 = 0x81;

/// Per axis: mode, value (i32) and load feed-forward (i16).
pub(crate) const COMMAND_PAYLOAD: usize = AXES * 7;
pub(crate) const STATE_PAYLOAD: usize = 4 + 2 + 1 + AXES * 7;

/// What an axis is told to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum AxisMode {
    /// Motor unpowered.
    #[default]
    Off = 0,
    /// Hold the current position.
    Hold = 1,
    /// Track `value` in encoder counts.
    Position = 2,
    /// Track `value` in millinewtons of tendon tension.
    Tension = 3,
}

impl AxisMode {
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            0 => Some(Self::Off),
            1 => Some(Self::Hold),
            2 => Some(Self::Position),
            3 => Some(Self::Tension),
            _ => None,
        }
    }
}

/// One axis of a command frame as the wire has it: the mode, the value
/// (encoder counts in position mode, millinewtons in tension mode) and, in
/// position mode, the load fed forward in millinewtons (+/-32.7 N).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct WireAxis {
    mode: AxisMode,
    value: i32,
    load_ff_mn: i16,
}

impl WireAxis {
    /// The order in counts: saturated, never wrapped (the guard has clamped
    /// what it passes; this only keeps a wrap from reaching the board).
    fn of(order: &AxisOrder) -> Self {
        let (mode, value, load_ff_mn) = match *order {
            AxisOrder::Off => (AxisMode::Off, 0, 0),
            AxisOrder::Hold => (AxisMode::Hold, 0, 0),
            AxisOrder::Position(s) => (
                AxisMode::Position,
                saturate_i32(scale::encoder_count(s.position_m)),
                millinewtons_i16(s.tension_ff_n),
            ),
            AxisOrder::Tension { tension_n } => (
                AxisMode::Tension,
                saturate_i32((tension_n * 1e3).round() as i64),
                0,
            ),
        };
        Self {
            mode,
            value,
            load_ff_mn,
        }
    }

    fn order(&self) -> AxisOrder {
        match self.mode {
            AxisMode::Off => AxisOrder::Off,
            AxisMode::Hold => AxisOrder::Hold,
            AxisMode::Position => AxisOrder::Position(AxisSetpoint {
                position_m: scale::chi_in_m(i64::from(self.value)),
                tension_ff_n: f64::from(self.load_ff_mn) * 1e-3,
            }),
            AxisMode::Tension => AxisOrder::Tension {
                tension_n: f64::from(self.value) * 1e-3,
            },
        }
    }
}

fn saturate_i32(v: i64) -> i32 {
    v.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
}

fn millinewtons_i16(n: f64) -> i16 {
    // A NaN saturates to 0 here; the guard never passes one.
    (n * 1e3)
        .round()
        .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

/// Board-level status bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BoardFlags(pub u8);

impl BoardFlags {
    /// No valid command for 50 ms: the board relaxed the tendons.
    pub const HEARTBEAT_TIMEOUT: u8 = 1 << 0;
    /// Emergency stop pressed.
    pub const ESTOP: u8 = 1 << 1;

    pub fn has(self, bit: u8) -> bool {
        self.0 & bit != 0
    }
}

/// Per-axis status bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AxisStatus(pub u8);

impl AxisStatus {
    pub const LIMIT: u8 = 1 << 0;
    pub const OVERCURRENT: u8 = 1 << 1;
    pub const ENCODER_FAULT: u8 = 1 << 2;
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AxisState {
    /// Multi-turn encoder count.
    pub encoder_count: i32,
    /// Torque in units of the sensor's resolution.
    pub torque_count: i16,
    pub status: AxisStatus,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BoardState {
    pub seq: u16,
    pub board_time_us: u32,
    /// Sequence number of the last valid command the board applied.
    pub ack_seq: u16,
    pub flags: BoardFlags,
    pub axes: [AxisState; AXES],
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Message {
    /// PC -> board: an order for every axis.
    Command { seq: u16, axes: [AxisOrder; AXES] },
    /// PC -> board: alive, nothing to change.
    Heartbeat { seq: u16 },
    /// Board -> PC: one sample.
    State(BoardState),
}

impl Message {
    pub fn seq(&self) -> u16 {
        match self {
            Message::Command { seq, .. } | Message::Heartbeat { seq } => *seq,
            Message::State(s) => s.seq,
        }
    }

    pub(crate) fn kind(&self) -> u8 {
        match self {
            Message::Command { .. } => KIND_COMMAND,
            Message::Heartbeat { .. } => KIND_HEARTBEAT,
            Message::State(_) => KIND_STATE,
        }
    }

    /// Writes the payload into `out`; returns its length.
    pub(crate) fn write_payload(&self, out: &mut [u8]) -> usize {
        match self {
            Message::Command { axes, .. } => {
                for (chunk, order) in out.chunks_exact_mut(7).zip(axes) {
                    let a = WireAxis::of(order);
                    chunk[0] = a.mode as u8;
                    chunk[1..5].copy_from_slice(&a.value.to_le_bytes());
                    chunk[5..7].copy_from_slice(&a.load_ff_mn.to_le_bytes());
                }
                COMMAND_PAYLOAD
            }
            Message::Heartbeat { .. } => 0,
            Message::State(s) => {
                out[0..4].copy_from_slice(&s.board_time_us.to_le_bytes());
                out[4..6].copy_from_slice(&s.ack_seq.to_le_bytes());
                out[6] = s.flags.0;
                for (chunk, a) in out[7..STATE_PAYLOAD].chunks_exact_mut(7).zip(&s.axes) {
                    chunk[0..4].copy_from_slice(&a.encoder_count.to_le_bytes());
                    chunk[4..6].copy_from_slice(&a.torque_count.to_le_bytes());
                    chunk[6] = a.status.0;
                }
                STATE_PAYLOAD
            }
        }
    }
}

/// Why a well-framed message was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PayloadError {
    UnknownKind(u8),
    WrongLength {
        kind: u8,
        expected: usize,
        got: usize,
    },
    BadMode {
        axis: usize,
        value: u8,
    },
}

impl std::fmt::Display for PayloadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::UnknownKind(k) => write!(
                f,
                "unknown message kind 0x{k:02x} (expected 0x01, 0x02 or 0x81)"
            ),
            Self::WrongLength {
                kind,
                expected,
                got,
            } => {
                write!(
                    f,
                    "message kind 0x{kind:02x}: payload of {got} bytes, expected {expected}"
                )
            }
            Self::BadMode { axis, value } => write!(f, "axis {axis}: mode {value} (expected 0-3)"),
        }
    }
}

fn le_i32(b: &[u8]) -> i32 {
    i32::from_le_bytes([b[0], b[1], b[2], b[3]])
}

/// Parses a payload of `kind`.
pub(crate) fn parse(kind: u8, seq: u16, payload: &[u8]) -> Result<Message, PayloadError> {
    let expect = |expected: usize| {
        if payload.len() == expected {
            Ok(())
        } else {
            Err(PayloadError::WrongLength {
                kind,
                expected,
                got: payload.len(),
            })
        }
    };
    match kind {
        KIND_COMMAND => {
            expect(COMMAND_PAYLOAD)?;
            let mut axes = [AxisOrder::default(); AXES];
            for (axis, (a, chunk)) in axes.iter_mut().zip(payload.chunks_exact(7)).enumerate() {
                let wire = WireAxis {
                    mode: AxisMode::from_u8(chunk[0]).ok_or(PayloadError::BadMode {
                        axis,
                        value: chunk[0],
                    })?,
                    value: le_i32(&chunk[1..5]),
                    load_ff_mn: i16::from_le_bytes([chunk[5], chunk[6]]),
                };
                *a = wire.order();
            }
            Ok(Message::Command { seq, axes })
        }
        KIND_HEARTBEAT => {
            expect(0)?;
            Ok(Message::Heartbeat { seq })
        }
        KIND_STATE => {
            expect(STATE_PAYLOAD)?;
            let mut s = BoardState {
                seq,
                board_time_us: u32::from_le_bytes([payload[0], payload[1], payload[2], payload[3]]),
                ack_seq: u16::from_le_bytes([payload[4], payload[5]]),
                flags: BoardFlags(payload[6]),
                axes: [AxisState::default(); AXES],
            };
            for (a, chunk) in s.axes.iter_mut().zip(payload[7..].chunks_exact(7)) {
                a.encoder_count = le_i32(&chunk[0..4]);
                a.torque_count = i16::from_le_bytes([chunk[4], chunk[5]]);
                a.status = AxisStatus(chunk[6]);
            }
            Ok(Message::State(s))
        }
        other => Err(PayloadError::UnknownKind(other)),
    }
}
