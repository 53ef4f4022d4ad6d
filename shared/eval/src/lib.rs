//! The paper's experiment and evaluation: scenarios, the calibration
//! protocol, runs, metrics, gain tuning, the study with its ANOVA, and plots.

pub mod calibrate;
pub mod metrics;
pub mod operator;
pub mod pace;
pub mod run;
pub mod sensing;
pub mod session;

pub use metrics::Metrics;
pub use plant::RigScenario;
pub use setup::{calibration_file, scenario, Scenario};
pub mod anova;
pub mod experiment;
pub mod plots;
pub mod results;
pub mod study;
pub mod tune;
