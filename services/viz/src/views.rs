//! What the live view sends on its JSON channels, each with its JSON
//! Schema, made from the newest samples of the system's topics. Pure: the
//! shell hands in the samples and logs what comes out. Times are Foxglove
//! times (`{sec, nsec}` since the Unix epoch), 64-bit ids strings (a
//! JavaScript number holds 53 bits).

use control::lookup::LookupTable;
use msgs::DOFS;
use msgs::{AdsShape, ConfigState, ControllerStatus, MotorState, Reference, TeleopState, Truth};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

pub use node::UnixClock;

/// A time as Foxglove reads one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    pub fn from_unix_ns(ns: u64) -> Self {
        Self {
            sec: u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX),
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// Every sample's CLOCK_MONOTONIC stamp as a Foxglove time.
pub trait FoxgloveTime {
    fn time(&self, monotonic_ns: u64) -> Time;
}

impl FoxgloveTime for UnixClock {
    fn time(&self, monotonic_ns: u64) -> Time {
        Time::from_unix_ns(self.unix_ns(monotonic_ns))
    }
}

/// `/tip`: per DOF, where the tip should be and where it is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Tip {
    pub timestamp: Time,
    pub dofs: [TipDof; DOFS],
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TipDof {
    pub reference_m: f64,
    /// From the ADS's bending angle through the calibration's lookup table
    /// (what the ADS-based schemes see); null until a healthy sample.
    pub measured_m: Option<f64>,
    /// The simulator's truth; null on hardware.
    pub truth_m: Option<f64>,
    /// Reference minus measured.
    pub error_m: Option<f64>,
    /// Reference minus truth: the error the evaluation scores.
    pub truth_error_m: Option<f64>,
}

/// `/tendons`: per DOF, what `motor-io` reports of the tendon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Tendons {
    pub timestamp: Time,
    pub dofs: [Tendon; DOFS],
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Tendon {
    pub chi_in_m: f64,
    pub t_in_n: f64,
    pub setpoint_m: f64,
    pub tension_ff_n: f64,
}

/// `/shape`: the tube's configuration and the bending angles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Shape {
    pub timestamp: Time,
    /// The ADS's accumulated bend angle.
    pub phi_l_deg: f64,
    /// The simulator's; null on hardware.
    pub truth_phi_l_deg: Option<f64>,
    /// The change detector's view; null until it reports.
    pub settled: Option<bool>,
    pub theta_deg: [f64; DOFS],
    /// Bit `i`: module `i` failed.
    pub failed_modules: u8,
}

/// `/controller`: every controller instance heard from in the last second.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Controllers {
    pub timestamp: Time,
    pub instances: Vec<ControllerInstance>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ControllerInstance {
    pub name: String,
    pub instance_id: String,
    pub scheme: String,
    /// "active" (holds the lease) or "standby".
    pub role: String,
    pub lease_epoch: String,
    /// Healthy `ads/shape` samples arrive.
    pub sensing: bool,
}

/// `/guard`: `motor-io`'s guard and link, as its state reports them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Guard {
    pub timestamp: Time,
    pub holding: bool,
    pub link_down: bool,
    pub rejecting: bool,
    /// Who may command: the lease holder's instance id ("0": nobody).
    pub lease_instance_id: String,
    pub lease_epoch: String,
    pub missed_answers: u32,
    pub rejected_commands: u32,
    pub link_rejected_frames: u32,
    pub link_lost_frames: u32,
    /// Board frame in to command frame out, last cycle.
    pub last_answer_us: f64,
}

/// `/teleop`: where teleoperation stands.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Teleop {
    pub timestamp: Time,
    /// CRTK: DISABLED, ENABLED, PAUSED, FAULT.
    pub state: String,
    /// "rate" or "position".
    pub mode: String,
    /// Why the tip holds ("" while it may move).
    pub hold: String,
    pub deadman: bool,
    pub clutch: bool,
    /// Its reference is the system's.
    pub leading: bool,
    pub deflection: [f64; DOFS],
    pub reference_m: [f64; DOFS],
}

/// `/services`: `capstan status`'s report.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
pub struct Services {
    pub timestamp: Time,
    pub report: tap::status::StatusReport,
}

/// `/viz/stats`: the live view's own health.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Stats {
    pub timestamp: Time,
    pub clients: usize,
    /// Samples of the system's topics the view never saw (its subscriber
    /// buffers overflowed), since it started.
    pub samples_lost: u64,
    /// Operator requests refused because the queue to the system was full.
    pub requests_refused: u64,
    /// Messages queued per client; beyond it the server drops the oldest.
    pub backlog: usize,
}

/// The newest sample of each topic the views are made from.
#[derive(Debug, Clone, Default)]
pub struct Latest {
    pub reference: Option<Reference>,
    pub shape: Option<AdsShape>,
    pub truth: Option<Truth>,
    pub motor: Option<MotorState>,
    pub config: Option<ConfigState>,
    pub teleop: Option<TeleopState>,
    /// Per instance id, its newest status.
    pub controllers: std::collections::BTreeMap<u64, ControllerStatus>,
}

/// An instance not heard from for this long has gone.
const CONTROLLER_SILENCE_NS: u64 = 1_000_000_000;

impl Latest {
    /// Where the tip is, per the ADS, against the reference.
    pub fn tip(&self, clock: &UnixClock, lookup: &[LookupTable; DOFS]) -> Option<Tip> {
        let reference = self.reference?;
        let measured = self.shape.filter(AdsShape::is_healthy);
        let dof = |d: usize| {
            let reference_m = reference.chi_ref_m[d];
            let measured_m = measured.map(|s| lookup[d].chi_out_m(s.theta_rad[d]));
            let truth_m = self.truth.map(|t| t.chi_out_m[d]);
            TipDof {
                reference_m,
                measured_m,
                truth_m,
                error_m: measured_m.map(|m| reference_m - m),
                truth_error_m: truth_m.map(|t| reference_m - t),
            }
        };
        Some(Tip {
            timestamp: clock.time(reference.header.sample_time_ns),
            dofs: [dof(0), dof(1)],
        })
    }

    pub fn tendons(&self, clock: &UnixClock) -> Option<Tendons> {
        let motor = self.motor?;
        let tendon = |d: usize| {
            let a = motor.axes[d];
            Tendon {
                chi_in_m: a.chi_in_m,
                t_in_n: a.t_in_n,
                setpoint_m: a.setpoint_m,
                tension_ff_n: a.tension_ff_n,
            }
        };
        Some(Tendons {
            timestamp: clock.time(motor.header.sample_time_ns),
            dofs: [tendon(0), tendon(1)],
        })
    }

    pub fn shape(&self, clock: &UnixClock) -> Option<Shape> {
        let shape = self.shape?;
        Some(Shape {
            timestamp: clock.time(shape.header.sample_time_ns),
            phi_l_deg: shape.phi_l_rad.to_degrees(),
            truth_phi_l_deg: self.truth.map(|t| t.phi_l_rad.to_degrees()),
            settled: self.config.map(|c| c.settled == 1),
            theta_deg: shape.theta_rad.map(f64::to_degrees),
            failed_modules: shape.failed_modules,
        })
    }

    /// Forgets instances silent for a second; the rest, by name.
    pub fn controllers(&mut self, clock: &UnixClock, now_ns: u64) -> Controllers {
        self.controllers
            .retain(|_, s| now_ns.saturating_sub(s.header.sample_time_ns) < CONTROLLER_SILENCE_NS);
        let mut instances: Vec<_> = self.controllers.values().map(instance).collect();
        instances.sort_by(|a, b| a.name.cmp(&b.name));
        Controllers {
            timestamp: clock.time(now_ns),
            instances,
        }
    }

    pub fn guard(&self, clock: &UnixClock) -> Option<Guard> {
        let m = self.motor?;
        Some(Guard {
            timestamp: clock.time(m.header.sample_time_ns),
            holding: m.io_flags & MotorState::HOLDING != 0,
            link_down: m.io_flags & MotorState::LINK_DOWN != 0,
            rejecting: m.io_flags & MotorState::REJECTING != 0,
            lease_instance_id: m.lease_instance_id.to_string(),
            lease_epoch: m.lease_epoch.to_string(),
            missed_answers: m.missed_answers,
            rejected_commands: m.rejected_commands,
            link_rejected_frames: m.link_rejected_frames,
            link_lost_frames: m.link_lost_frames,
            last_answer_us: f64::from(m.last_answer_ns) * 1e-3,
        })
    }

    pub fn teleop(&self, clock: &UnixClock) -> Option<Teleop> {
        let t = self.teleop?;
        Some(Teleop {
            timestamp: clock.time(t.header.sample_time_ns),
            state: remote::operator::teleop_state_name(t.state).into(),
            mode: if t.mode == 1 { "position" } else { "rate" }.into(),
            hold: hold_reason(t.hold).into(),
            deadman: t.deadman != 0,
            clutch: t.clutch != 0,
            leading: t.leading != 0,
            deflection: t.deflection,
            reference_m: t.reference_m,
        })
    }
}

fn instance(s: &ControllerStatus) -> ControllerInstance {
    let scheme = control::Scheme::ALL
        .get(usize::from(s.scheme))
        .map_or_else(|| format!("unknown ({})", s.scheme), |k| k.to_string());
    ControllerInstance {
        name: s.instance_name.as_str().into(),
        instance_id: s.instance_id.to_string(),
        scheme,
        role: if s.active == 1 { "active" } else { "standby" }.into(),
        lease_epoch: s.lease_epoch.to_string(),
        sensing: s.sensing == 1,
    }
}

/// [`TeleopState::hold`] in words.
fn hold_reason(code: u8) -> &'static str {
    match code {
        0 => "",
        1 => "disabled",
        2 => "deadman released",
        3 => "clutch held",
        4 => "stale input",
        5 => "device gone",
        _ => "unknown",
    }
}

/// The JSON Schema of a view, as its channel advertises it.
pub fn schema_of<T: JsonSchema>() -> Vec<u8> {
    serde_json::to_vec(&schemars::schema_for!(T)).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lookup() -> LookupTable {
        LookupTable::new(vec![0.0, 1.0], vec![0.0, 4e-3], vec![8.0, 9.0]).unwrap()
    }

    #[test]
    fn the_tip_s_error_is_the_reference_minus_the_measurement() {
        let clock = UnixClock::with_offset(1_000_000_000_000);
        let mut latest = Latest::default();
        assert!(latest.tip(&clock, &[lookup(), lookup()]).is_none());
        latest.reference = Some(Reference {
            chi_ref_m: [2e-3, -1e-3],
            header: msgs::Header {
                seq: 1,
                sample_time_ns: 5,
            },
            ..Default::default()
        });
        let tip = latest.tip(&clock, &[lookup(), lookup()]).unwrap();
        assert_eq!(tip.dofs[0].measured_m, None);
        assert_eq!(tip.timestamp, Time { sec: 1000, nsec: 5 });
        latest.shape = Some(AdsShape {
            theta_rad: [0.25, 0.0],
            ..Default::default()
        });
        latest.truth = Some(Truth {
            chi_out_m: [1.5e-3, 0.0],
            ..Default::default()
        });
        let tip = latest.tip(&clock, &[lookup(), lookup()]).unwrap();
        assert_eq!(tip.dofs[0].measured_m, Some(1e-3));
        assert_eq!(tip.dofs[0].error_m, Some(1e-3));
        assert!((tip.dofs[0].truth_error_m.unwrap() - 0.5e-3).abs() < 1e-15);
        // A failed module's sample is not a measurement.
        latest.shape.as_mut().unwrap().failed_modules = 1;
        let tip = latest.tip(&clock, &[lookup(), lookup()]).unwrap();
        assert_eq!(tip.dofs[0].measured_m, None);
    }

    #[test]
    fn ids_beyond_53_bits_go_as_strings_and_silent_instances_go() {
        let clock = UnixClock::with_offset(0);
        let mut latest = Latest::default();
        let name = msgs::InstanceName::parse("a").unwrap();
        let status = ControllerStatus {
            header: msgs::Header {
                seq: 1,
                sample_time_ns: 1_000,
            },
            instance_id: u64::MAX - 1,
            instance_name: name,
            scheme: 3,
            active: 1,
            ..Default::default()
        };
        latest.controllers.insert(status.instance_id, status);
        let c = latest.controllers(&clock, 2_000);
        assert_eq!(c.instances[0].instance_id, (u64::MAX - 1).to_string());
        assert_eq!(
            (c.instances[0].scheme.as_str(), c.instances[0].role.as_str()),
            ("mixed", "active")
        );
        assert!(latest
            .controllers(&clock, 2_000_000_000)
            .instances
            .is_empty());
    }

    #[test]
    fn a_time_is_seconds_and_nanoseconds() {
        assert_eq!(
            Time::from_unix_ns(1_500_000_000),
            Time {
                sec: 1,
                nsec: 500_000_000
            }
        );
    }
}
