//! `sim/fault`: the faults the simulated rig injects on request, so tests
//! (and `capstan fault`) can break the hardware of a running system, the
//! deployed one too, and watch it cope. On the wire a plain request; in
//! code a [`SimFault`], which only holds faults that exist.

use iceoryx2::prelude::ZeroCopySend;
use schemars::JsonSchema;
use serde::Serialize;

/// What an ADS module does wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImuFault {
    /// Back to normal.
    Healthy,
    /// Unplugged: nothing answers on its multiplexer channel.
    Unplugged,
    /// Its data registers stop updating (a constant reading).
    Frozen,
    /// Its accelerometer and gyro read full scale.
    Saturated,
    /// This share (per mille) of its transactions is not acknowledged.
    Nacks { per_mille: u16 },
}

/// A fault of the simulated rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimFault {
    /// ADS module `module` (0 tip, 1 base, 2 proximal).
    Imu { module: u8, fault: ImuFault },
    /// The motor board's serial cable pulled for `for_ms`, then plugged
    /// back in (the port disappears and comes back, as a USB adapter's).
    SerialUnplugged { for_ms: u32 },
}

/// `sim/fault` request; see [`SimFault`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, JsonSchema)]
#[type_name("capstan.FaultRequest.v1")]
#[repr(C)]
pub struct FaultRequest {
    /// [`FaultRequest::IMU`] or [`FaultRequest::SERIAL`].
    pub target: u8,
    pub module: u8,
    /// IMU: 0 healthy, 1 unplugged, 2 frozen, 3 saturated, 4 NACKs.
    pub kind: u8,
    pub per_mille: u16,
    pub for_ms: u32,
}

impl FaultRequest {
    pub const IMU: u8 = 0;
    pub const SERIAL: u8 = 1;
}

/// `sim/fault` response.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, JsonSchema)]
#[type_name("capstan.FaultReply.v1")]
#[repr(C)]
pub struct FaultReply {
    /// 1 injected, 0 refused (the rig logs why).
    pub accepted: u8,
}

/// The longest cable pull one request asks for.
pub const MAX_UNPLUGGED_MS: u32 = 60_000;

impl SimFault {
    pub fn to_request(self) -> FaultRequest {
        match self {
            Self::Imu { module, fault } => {
                let (kind, per_mille) = match fault {
                    ImuFault::Healthy => (0, 0),
                    ImuFault::Unplugged => (1, 0),
                    ImuFault::Frozen => (2, 0),
                    ImuFault::Saturated => (3, 0),
                    ImuFault::Nacks { per_mille } => (4, per_mille),
                };
                FaultRequest {
                    target: FaultRequest::IMU,
                    module,
                    kind,
                    per_mille,
                    for_ms: 0,
                }
            }
            Self::SerialUnplugged { for_ms } => FaultRequest {
                target: FaultRequest::SERIAL,
                for_ms,
                ..FaultRequest::default()
            },
        }
    }

    /// The fault `r` asks for, on a rig with `modules` ADS modules; the
    /// error names the field that is wrong.
    pub fn from_request(r: &FaultRequest, modules: u8) -> Result<Self, FaultRequestError> {
        match r.target {
            FaultRequest::IMU => {
                if r.module >= modules {
                    return Err(FaultRequestError::Module {
                        module: r.module,
                        last: modules.saturating_sub(1),
                    });
                }
                let fault = match (r.kind, r.per_mille) {
                    (0, _) => ImuFault::Healthy,
                    (1, _) => ImuFault::Unplugged,
                    (2, _) => ImuFault::Frozen,
                    (3, _) => ImuFault::Saturated,
                    (4, p @ 0..=1000) => ImuFault::Nacks { per_mille: p },
                    (4, p) => return Err(FaultRequestError::PerMille(p)),
                    (k, _) => return Err(FaultRequestError::Kind(k)),
                };
                Ok(Self::Imu {
                    module: r.module,
                    fault,
                })
            }
            FaultRequest::SERIAL => match r.for_ms {
                1..=MAX_UNPLUGGED_MS => Ok(Self::SerialUnplugged { for_ms: r.for_ms }),
                ms => Err(FaultRequestError::ForMs(ms)),
            },
            t => Err(FaultRequestError::Target(t)),
        }
    }
}

/// A [`FaultRequest`] field out of its range, by name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FaultRequestError {
    #[error("module {module}: expected 0-{last} (tip, base, proximal)")]
    Module { module: u8, last: u8 },
    #[error("per_mille {0}: expected 0-1000")]
    PerMille(u16),
    #[error("kind {0}: expected 0-4")]
    Kind(u8),
    #[error("for_ms {0}: expected 1-{MAX_UNPLUGGED_MS}")]
    ForMs(u32),
    #[error("target {0}: expected 0 (IMU) or 1 (serial)")]
    Target(u8),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_fault_survives_the_wire() {
        let faults = [
            ImuFault::Healthy,
            ImuFault::Unplugged,
            ImuFault::Frozen,
            ImuFault::Saturated,
            ImuFault::Nacks { per_mille: 250 },
        ]
        .map(|fault| SimFault::Imu { module: 2, fault });
        for f in faults
            .into_iter()
            .chain([SimFault::SerialUnplugged { for_ms: 500 }])
        {
            assert_eq!(SimFault::from_request(&f.to_request(), 3), Ok(f));
        }
    }

    #[test]
    fn a_wrong_request_names_its_field() {
        let e = |r: FaultRequest| SimFault::from_request(&r, 3).unwrap_err().to_string();
        let imu = SimFault::Imu {
            module: 0,
            fault: ImuFault::Frozen,
        }
        .to_request();
        assert!(e(FaultRequest { module: 3, ..imu }).starts_with("module 3"));
        assert!(e(FaultRequest { kind: 9, ..imu }).starts_with("kind 9"));
        assert!(e(FaultRequest {
            kind: 4,
            per_mille: 1001,
            ..imu
        })
        .starts_with("per_mille 1001"));
        let serial = SimFault::SerialUnplugged { for_ms: 1 }.to_request();
        assert!(e(FaultRequest {
            for_ms: 0,
            ..serial
        })
        .starts_with("for_ms 0"));
        assert!(e(FaultRequest {
            target: 7,
            ..serial
        })
        .starts_with("target 7"));
    }
}
