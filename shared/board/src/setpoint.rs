//! The set-point in SI units: the one type from the controller through the
//! lease, the guard and `motor/command` to the board. Only the codec and
//! the board's own logic turn it into counts.

#[cfg(feature = "ipc")]
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// What one axis is to track: a position, and the load its servo feeds
/// forward.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[cfg_attr(
    feature = "ipc",
    derive(iceoryx2_bb_derive_macros::ZeroCopySend, schemars::JsonSchema)
)]
#[repr(C)]
pub struct AxisSetpoint {
    pub position_m: f64,
    /// Expected tendon load above pre-tension, fed forward by the servo.
    pub tension_ff_n: f64,
}

impl AxisSetpoint {
    pub fn is_finite(&self) -> bool {
        self.position_m.is_finite() && self.tension_ff_n.is_finite()
    }
}

/// What the board is told to do with one axis.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum AxisOrder {
    /// Motor unpowered.
    #[default]
    Off,
    /// Hold the current position.
    Hold,
    /// Track the set-point.
    Position(AxisSetpoint),
    /// Pull with this tendon tension.
    Tension { tension_n: f64 },
}
