//! Teleoperation's pure core: what turns a master device's input into the
//! reference the controller tracks. No I/O here: the `teleop` process
//! reads the device and publishes; this crate decides.
//!
//! The conventions are the surgical-robotics stacks' (dVRK, CRTK): the
//! operating states DISABLED, ENABLED, PAUSED and FAULT, a deadman that
//! must be held for the tip to move, a clutch that lets the operator
//! re-centre the stick, and motion scaled from deflection in a rate or a
//! position mode, inside velocity, acceleration and workspace limits.

pub mod device;
pub mod evdev;
pub mod holds;
pub mod js_event;
pub mod keys;
pub mod mapping;
pub mod master;
pub mod motion;
pub mod replay;
pub mod state;
pub mod trace;

pub use js_event::{JsDecoder, JsEvent, JsKind};
pub use mapping::{AxisMap, Mapping, MappingError, MappingFileError};
pub use master::Master;
pub use motion::{Hold, Limits, Mode, Motion, Step};
pub use state::{Command, OperatingState, Refused};
pub use trace::{OperatorTrace, TraceError, TraceRow};

/// Bending DOFs the stick drives: x the first, y the second.
pub const DOFS: usize = 2;
