//! Capstan across machines, without I/O: what the gateway on the SBC and a
//! console or monitor elsewhere agree on. The keys (`capstan/<system>/...`)
//! and who may write them ([`acl`]), the JSON messages ([`message`]), the
//! rule that late operator input is dropped, never applied late
//! ([`Freshness`]), the console's joystick rebuilt on the SBC from its
//! snapshots ([`RemoteMaster`]), and the per-topic rates ([`Decimator`]).

pub mod acl;
pub mod config;
mod decimate;
mod freshness;
mod keys;
mod master;
pub mod message;
pub mod operator;

pub use config::{GatewayConfig, GatewayConfigError};
pub use decimate::Decimator;
pub use freshness::{unix_now_ns, Freshness, Stale};
pub use keys::{Keys, SystemNameError};
pub use master::{Dropped, MasterOutput, RemoteMaster};
