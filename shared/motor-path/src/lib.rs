//! The motor path's pure cores: the controller's cycle and motor-io's
//! guarded answer to each board frame. The `controller` and `motor-io`
//! services run them between their ports; the offline experiment runs
//! them on the in-process plant, so live and offline agree by
//! construction. No I/O, clock or iceoryx2 inside: every time is given.

pub mod controller;
pub mod motor_io;

pub use controller::{ControllerCore, Identity};
pub use motor_io::MotorIoCore;
