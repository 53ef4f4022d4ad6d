//! Models of a tendon-sheath system (TSS), in SI units throughout.
//!
//! - [`capstan`]: the discrete static model (the paper's eq. (1)): tension
//!   profile, transmission point, dead zone, elongation, length penalty.
//! - [`hysteresis`]: the continuous backlash-hysteresis model (2)-(3) and its
//!   causal inverse.
//! - [`dahl`]: the simplified Dahl friction model, coupled to the capstan
//!   model through the Coulomb level.
//! - [`identify`]: fitting all of the above from calibration sweeps.
//! - [`servo`]: the motor board servo as a second-order loop, identified
//!   from set-point steps, and its settling time.
//!
//! Everything here is pure: no I/O, no clocks, no randomness.

pub mod capstan;
pub mod dahl;
pub mod hysteresis;
pub mod identify;
pub mod optimize;
pub mod servo;

pub use capstan::{CapstanModel, Direction, LengthPenalty};
pub use dahl::Dahl;
pub use hysteresis::{Hysteresis, HysteresisInverse, HysteresisParams};
