//! The truth plant of the simulated rig. This is physics, not a copy of the
//! controllers' models: a stick-slip chain per tendon (see [`chain`]), motor
//! servos, quantised and noisy sensors, and an ADS measurement model.
//!
//! Pure and deterministic: all randomness comes from seeded generators.

pub mod ads;
pub mod chain;
pub mod endoscope;
pub mod motor;
pub mod rig;
pub mod scenario;
pub mod schedule;
pub mod sensors;

pub use ads::{AdsParams, AdsSample};
pub use board::AxisSetpoint;
pub use endoscope::{Endoscope, EndoscopeKind, Subject, Tool, MAX_BATCH_SEED};
pub use rig::{BenchReading, BoardReading, Rig, RigOutput, Truth};
pub use scenario::RigScenario;
pub use schedule::{ConfigChange, ConfigSchedule};
