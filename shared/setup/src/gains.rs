//! The gains shipped with Capstan, produced by `capstan tune`.

use control::Gains;

/// The shipped gains file.
pub const TUNED_GAINS_TOML: &str = include_str!("../../../data/gains.toml");

/// The shipped tuned gains.
pub fn shipped_gains() -> Result<Gains, control::FieldError> {
    Gains::from_toml(TUNED_GAINS_TOML)
}
