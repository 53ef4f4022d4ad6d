//! The motor-board protocol, shared by `motor-io` (PC side) and the board
//! emulator in `rig-sim`: COBS framing with a CRC-16 and sequence numbers.
//! PC -> board: per-axis order (a set-point in SI units, converted to
//! counts here and nowhere else), or a heartbeat; board -> PC:
//! board time, per-axis multi-turn encoder count, torque, status, and the
//! last command acknowledged. Default link: 921600 baud, 1 kHz each way.
//!
//! Pure and allocation-free: both sides can run it in their real-time loop.

pub mod cobs;
pub mod crc;
pub mod emulator;
pub mod frame;
pub mod message;
pub mod scale;
mod setpoint;

pub use frame::{encode, DecodeStats, FrameDecoder, FrameError, MAX_WIRE};
pub use message::{AxisMode, AxisState, AxisStatus, BoardFlags, BoardState, Message, AXES};
pub use setpoint::{AxisOrder, AxisSetpoint};

/// The link's default baud rate.
pub const DEFAULT_BAUD: u32 = 921_600;
/// The rate of commands and states.
pub const DEFAULT_RATE_HZ: u32 = 1_000;
