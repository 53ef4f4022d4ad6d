//! Every message of the live system, and nothing else: `#[repr(C)]`
//! zero-copy types whose iceoryx2 type names carry their version, the
//! service names and the QoS. Each sample starts with a [`Header`]: a
//! sequence number (gaps show loss) and the CLOCK_MONOTONIC time at which
//! its data was sampled. All types also serialise (serde) and describe
//! themselves (JSON Schema) so the logger writes them without glue.
//!
//! Units are SI and in the field names.

use iceoryx2::prelude::ZeroCopySend;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

pub mod commanding;
pub mod fault;
pub mod graph;
pub mod run;
pub mod topic;

pub use topic::{
    client, listener, notifier, open_event, open_request_response, open_topic, publisher, server,
    subscriber, topic_builder, Event, PortError, Qos, RequestResponse, Topic,
};

/// Bending DOFs driven at once.
pub const DOFS: usize = 2;
/// IMU modules the ADS reads (modules 1-2 on the bending section, 3 at the
/// proximal end of the insertion section, one spare along the tube).
pub const IMU_MODULES: usize = 4;

/// Starts every sample.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
pub struct Header {
    /// Per publisher, +1 per sample.
    pub seq: u64,
    /// CLOCK_MONOTONIC when the data was sampled, nanoseconds.
    pub sample_time_ns: u64,
}

/// One motor axis as `motor-io` reports it.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
pub struct MotorAxisState {
    pub chi_in_m: f64,
    pub t_in_n: f64,
    /// The position `motor-io` sent the board last cycle (after the
    /// guard): where a hold holds the tendon.
    pub setpoint_m: f64,
    /// The tension feed-forward sent with it: what a hold keeps, and what
    /// a controller taking over from a hold continues from. (Logs before
    /// v5 have none: read as 0.)
    #[serde(default)]
    pub tension_ff_n: f64,
    pub encoder_count: i64,
    pub torque_count: i32,
    /// The board's per-axis status bits.
    pub status: u8,
    /// The mode the axis is in (see [`AxisMode`]).
    pub mode: u8,
}

/// `motor/state`: the board's sample, converted to SI, at the board rate.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.MotorState.v6")]
#[repr(C)]
pub struct MotorState {
    pub header: Header,
    pub board_time_us: u32,
    /// Sequence number of the last command the board applied.
    pub ack_seq: u16,
    /// Board-level status bits.
    pub board_flags: u8,
    /// `motor-io`'s own flags ([`MotorState::HOLDING`], ...).
    pub io_flags: u8,
    /// Who may command this cycle (instance 0: nobody yet): each controller
    /// instance reads its role here.
    pub lease_instance_id: u64,
    pub lease_epoch: u64,
    /// Since `motor-io` started: board frames rejected (CRC, framing,
    /// payload) and board frames missing from the sequence.
    pub link_rejected_frames: u32,
    pub link_lost_frames: u32,
    /// The last cycle's answer, from its board frame read to the command
    /// frame written (through the controller), ns; 0 before the first.
    pub last_answer_ns: u32,
    /// Since `motor-io` started: cycles whose command frame went out
    /// without the lease holder's answer to that cycle's state (late, or
    /// no controller): the loop's deadline misses.
    pub missed_answers: u32,
    /// Since `motor-io` started: the lease holder's commands refused as
    /// invalid (non-finite, or far outside the stroke).
    pub rejected_commands: u32,
    /// For the newest operator input a command frame followed
    /// ([`MotorState::input_ns`]): from the input's arrival in `teleop` to
    /// the first frame written that followed it, ns.
    pub input_to_wire_ns: u32,
    /// When that input arrived, CLOCK_MONOTONIC ns (0: none yet).
    pub input_ns: u64,
    pub axes: [MotorAxisState; DOFS],
}

impl MotorState {
    /// `motor-io` holds: stale, non-finite or unleased commands.
    pub const HOLDING: u8 = 1 << 0;
    /// The serial link is down; `motor-io` is reconnecting.
    pub const LINK_DOWN: u8 = 1 << 1;
    /// Holding because the lease holder's latest command was invalid: the
    /// holder is alive but broken, and a standby takes over.
    pub const REJECTING: u8 = 1 << 2;
}

/// What an axis is told to do: the motor-board protocol's own modes, so
/// the two never disagree on a value.
pub use board::AxisMode;

/// One axis of `motor/command`: the set-point type from the controller to
/// the wire (always a position order; `motor-io` holds the rest).
pub use board::AxisSetpoint;

/// `motor/command`: from the controller instance that holds the lease.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.MotorCommand.v3")]
#[repr(C)]
pub struct MotorCommand {
    pub header: Header,
    /// The sender's instance id and lease epoch: `motor-io` obeys only the
    /// holder of the current lease.
    pub instance_id: u64,
    pub lease_epoch: u64,
    /// The `motor/state` sample this command answers.
    pub state_seq: u64,
    /// The operator input the reference it tracks follows, as
    /// [`Reference::input_ns`].
    pub input_ns: u64,
    pub axes: [AxisSetpoint; DOFS],
}

/// `motor/lease` request: a controller instance asks to command.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.LeaseRequest.v1")]
#[repr(C)]
pub struct LeaseRequest {
    pub instance_id: u64,
}

/// `motor/lease` response: the lease (and its epoch) now belongs to
/// `instance_id`; commands carrying any other pair are ignored.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.LeaseGrant.v1")]
#[repr(C)]
pub struct LeaseGrant {
    pub instance_id: u64,
    pub lease_epoch: u64,
}

/// `controller/switch` request, heard by every controller instance and
/// answered by the one it names.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.SwitchRequest.v2")]
#[repr(C)]
pub struct SwitchRequest {
    /// The instance addressed ([`InstanceName::id`]); 0: whichever holds the lease.
    pub instance_id: u64,
    /// Run this scheme from the next cycle on (0 feedback, 1 feedforward,
    /// 2 adaptive, 3 mixed; [`SwitchRequest::KEEP_SCHEME`]: keep the current one).
    pub scheme: u8,
    /// 1: take the lease (a standby becomes the active instance).
    pub take_lease: u8,
}

impl SwitchRequest {
    pub const KEEP_SCHEME: u8 = u8::MAX;
}

/// `controller/switch` response.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.SwitchReply.v1")]
#[repr(C)]
pub struct SwitchReply {
    /// 1 accepted (takes effect at the next cycle), 0 refused.
    pub accepted: u8,
    /// Why refused: see [`SwitchReply::NEEDS_SENSING`] and friends.
    pub reason: u8,
}

impl SwitchReply {
    pub const UNKNOWN_SCHEME: u8 = 1;
    /// The lease request to `motor-io` went unanswered.
    pub const NO_LEASE: u8 = 3;
    /// The scheme is known to be unsafe on the live system.
    pub const UNSAFE: u8 = 4;
    /// The scheme needs `ads/shape`, which nobody publishes yet.
    pub const NEEDS_SENSING: u8 = 2;
}

/// A name [`InstanceName::parse`] refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("instance name {0:?}: expected 1-16 characters of a-z, 0-9, '-', '_'")]
pub struct InstanceNameError(pub String);

/// A controller instance's name (`--instance`): 1-16 characters of
/// `a-z 0-9 - _`, fixed-size so it crosses shared memory.
#[derive(Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct InstanceName([u8; 16]);

impl InstanceName {
    pub fn parse(name: &str) -> Result<Self, InstanceNameError> {
        let valid = |c: char| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-' || c == '_';
        if name.is_empty() || name.len() > 16 || !name.chars().all(valid) {
            return Err(InstanceNameError(name.into()));
        }
        let mut bytes = [0u8; 16];
        bytes[..name.len()].copy_from_slice(name.as_bytes());
        Ok(Self(bytes))
    }

    pub fn as_str(&self) -> &str {
        let len = self.0.iter().position(|&b| b == 0).unwrap_or(16);
        std::str::from_utf8(&self.0[..len]).unwrap_or("?")
    }

    /// The id on the wire: FNV-1a of the name, never 0 (0 means "nobody").
    pub fn id(&self) -> u64 {
        let hash = self
            .as_str()
            .bytes()
            .fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
                (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
            });
        hash.max(1)
    }
}

impl std::fmt::Debug for InstanceName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

impl std::fmt::Display for InstanceName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for InstanceName {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for InstanceName {
    /// The name as [`Serialize`] writes it; "" is nobody (the default).
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        if name.is_empty() {
            return Ok(Self::default());
        }
        Self::parse(&name).map_err(serde::de::Error::custom)
    }
}

impl JsonSchema for InstanceName {
    fn schema_name() -> String {
        "InstanceName".into()
    }

    fn json_schema(generator: &mut schemars::gen::SchemaGenerator) -> schemars::schema::Schema {
        String::json_schema(generator)
    }
}

/// Bytes one simulated I2C transaction may write or read.
pub const I2C_MAX_BYTES: usize = 32;

/// `sim/i2c` request: one I2C transaction on the simulated bus (a write,
/// a read, or a write then a read with a repeated start).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[type_name("capstan.I2cRequest.v1")]
#[repr(C)]
pub struct I2cRequest {
    pub address: u8,
    pub write_len: u8,
    pub read_len: u8,
    pub write: [u8; I2C_MAX_BYTES],
}

impl Default for I2cRequest {
    fn default() -> Self {
        Self {
            address: 0,
            write_len: 0,
            read_len: 0,
            write: [0; I2C_MAX_BYTES],
        }
    }
}

/// `sim/i2c` response.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[type_name("capstan.I2cResponse.v1")]
#[repr(C)]
pub struct I2cResponse {
    /// See [`I2cResponse::ACK`] and friends.
    pub status: u8,
    pub read: [u8; I2C_MAX_BYTES],
}

impl I2cResponse {
    pub const ACK: u8 = 0;
    /// Nobody acknowledged the address.
    pub const NACK_ADDRESS: u8 = 1;
    /// The transaction does not fit one request.
    pub const TOO_LONG: u8 = 2;
}

impl Default for I2cResponse {
    fn default() -> Self {
        Self {
            status: Self::ACK,
            read: [0; I2C_MAX_BYTES],
        }
    }
}

/// `reference`: the desired distal displacement per DOF.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.Reference.v4")]
#[repr(C)]
pub struct Reference {
    pub header: Header,
    pub chi_ref_m: [f64; DOFS],
    pub chi_ref_rate_m_per_s: [f64; DOFS],
    /// Time 0 of the run this sample belongs to (see [`RunStart`]),
    /// CLOCK_MONOTONIC ns.
    pub run_epoch_ns: u64,
    /// When the operator input this sample follows arrived, CLOCK_MONOTONIC
    /// ns (0: the generator's, no operator's), so the input's way to the
    /// motors can be timed.
    pub input_ns: u64,
    /// Whose reference this is: the `reference/lease` holder's instance
    /// id, or 0 for the generator's. A teleop process that holds the lease
    /// and stops seeing its id here has lost it (the reference restarted).
    pub leader_id: u64,
}

/// `teleop/reference`: the operator's reference, which `reference`
/// forwards as the system's while the sender holds its lease.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.OperatorReference.v1")]
#[repr(C)]
pub struct OperatorReference {
    pub header: Header,
    pub chi_ref_m: [f64; DOFS],
    pub chi_ref_rate_m_per_s: [f64; DOFS],
    /// The sender and its `reference/lease` grant.
    pub instance_id: u64,
    pub lease_epoch: u64,
    /// When the newest input event this reference follows arrived,
    /// CLOCK_MONOTONIC ns (0: none yet).
    pub input_ns: u64,
}

/// `teleop/state`: where teleoperation stands, after CRTK.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.TeleopState.v1")]
#[repr(C)]
pub struct TeleopState {
    pub header: Header,
    /// 0 DISABLED, 1 ENABLED, 2 PAUSED, 3 FAULT.
    pub state: u8,
    /// 0 rate, 1 position.
    pub mode: u8,
    /// Why the tip holds: 0 it may move, 1 disabled, 2 the deadman is
    /// released, 3 the clutch is held, 4 stale input, 5 the device is gone.
    pub hold: u8,
    /// The limits that held the reference back: 1 speed, 2 acceleration,
    /// 4 the workspace.
    pub limited: u8,
    pub deadman: u8,
    pub clutch: u8,
    /// 1 while this process's reference is the system's (it holds the
    /// `reference/lease`).
    pub leading: u8,
    pub deflection: [f64; DOFS],
    pub reference_m: [f64; DOFS],
    /// Device bytes that began no event, skipped.
    pub skipped_bytes: u64,
    /// When the newest input event arrived, CLOCK_MONOTONIC ns (0: none).
    pub input_ns: u64,
}

/// `teleop/command` request: `capstan teleop enable|disable|status`.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.TeleopCommand.v1")]
#[repr(C)]
pub struct TeleopCommand {
    /// [`TeleopCommand::STATUS`], [`TeleopCommand::ENABLE`] or
    /// [`TeleopCommand::DISABLE`].
    pub command: u8,
}

impl TeleopCommand {
    pub const STATUS: u8 = 0;
    pub const ENABLE: u8 = 1;
    pub const DISABLE: u8 = 2;
}

/// `teleop/command` response: the state after the command.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.TeleopReply.v1")]
#[repr(C)]
pub struct TeleopReply {
    /// As [`TeleopState::state`].
    pub state: u8,
    /// 1 carried out, 0 refused (enable while the device is gone).
    pub accepted: u8,
}

/// `ads/shape`: bending angles and the accumulated angle of the tube.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.AdsShape.v1")]
#[repr(C)]
pub struct AdsShape {
    pub header: Header,
    pub theta_rad: [f64; DOFS],
    pub phi_l_rad: f64,
    /// Bit `i` set: module `i` failed and its contribution is missing.
    pub failed_modules: u8,
}

impl AdsShape {
    /// Every module healthy and every value finite: a sample to act on.
    /// (Consumers check both: a publisher may be broken.)
    pub fn is_healthy(&self) -> bool {
        self.failed_modules == 0
            && self.phi_l_rad.is_finite()
            && self.theta_rad.iter().all(|t| t.is_finite())
    }
}

#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[repr(C)]
pub struct ImuSample {
    pub accel_m_per_s2: [f32; 3],
    pub gyro_rad_per_s: [f32; 3],
    pub mag_ut: [f32; 3],
    pub temp_c: f32,
    /// Bit 0 ([`ImuSample::INERTIAL`]): accelerometer, gyro and
    /// temperature were read this cycle; bit 1 ([`ImuSample::FIELD`]): the
    /// magnetometer had a new measurement. 0: the module failed.
    pub valid: u8,
}

impl ImuSample {
    pub const INERTIAL: u8 = 1 << 0;
    pub const FIELD: u8 = 1 << 1;
}

/// `ads/imu`: the raw samples, for logs.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.AdsImu.v1")]
#[repr(C)]
pub struct AdsImu {
    pub header: Header,
    pub modules: [ImuSample; IMU_MODULES],
}

/// `config/state`: the change detector's view of the configuration.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.ConfigState.v1")]
#[repr(C)]
pub struct ConfigState {
    pub header: Header,
    pub phi_l_rad: f64,
    /// 1 settled, 0 changing.
    pub settled: u8,
    /// Onset of the current or last change, CLOCK_MONOTONIC ns.
    pub onset_time_ns: u64,
    pub magnitude_rad: f64,
}

/// `controller/status`: what an instance runs and whether it commands.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.ControllerStatus.v3")]
#[repr(C)]
pub struct ControllerStatus {
    pub header: Header,
    pub instance_id: u64,
    pub instance_name: InstanceName,
    pub lease_epoch: u64,
    /// 0 feedback, 1 feedforward, 2 adaptive, 3 mixed.
    pub scheme: u8,
    /// 1 holds the lease, 0 standby.
    pub active: u8,
    /// 1: healthy `ads/shape` samples arrive (one within the last 100 ms);
    /// 0: none do, and the ADS-based schemes run on their last estimates
    /// (the last `Phi_L`, distal correction and model).
    pub sensing: u8,
}

/// `truth/*`: the simulator's ground truth, for evaluation only.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.Truth.v2")]
#[repr(C)]
pub struct Truth {
    pub header: Header,
    /// Time 0 of the run whose configuration schedule the rig follows
    /// (see [`RunStart`]), CLOCK_MONOTONIC ns.
    pub run_epoch_ns: u64,
    pub phi_l_rad: f64,
    pub chi_in_m: [f64; DOFS],
    pub chi_out_m: [f64; DOFS],
    pub t_out_n: [f64; DOFS],
    pub theta_rad: [f64; DOFS],
}

/// `bench/reading`: the calibration bench's instruments on the detached
/// bending section (a displacement sensor and a load cell where the tendon
/// enters it). Only a rig laid out as a bench publishes it.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.BenchReading.v1")]
#[repr(C)]
pub struct BenchReading {
    pub header: Header,
    pub chi_out_m: [f64; DOFS],
    pub t_out_n: [f64; DOFS],
}

/// `experiment/run`: a new run of the experiment starts at `epoch_ns`
/// (its scenario time 0, CLOCK_MONOTONIC ns), so the next scheme runs on
/// the same system without a restart. Until then the reference returns
/// to its start and holds, and the simulated rig returns the tube to the
/// initial configuration; `header.seq` numbers the runs.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("capstan.RunStart.v1")]
#[repr(C)]
pub struct RunStart {
    pub header: Header,
    pub epoch_ns: u64,
}

/// Every service of the system, typed: topics with their payload, events,
/// and request-response services with their request and response.
pub mod service {
    use crate::topic::{Event, RequestResponse, Topic};
    use crate::*;

    /// The system's publish-subscribe topics, each listed once: the
    /// constants, [`TOPICS`] and [`visit_topics`] all come from here.
    macro_rules! topics {
        ($($(#[$doc:meta])* $name:ident: $payload:ty = $path:literal;)*) => {
            $($(#[$doc])* pub const $name: Topic<$payload> = Topic::new($path);)*

            /// Every publish-subscribe topic's name, for the logger and
            /// `capstan status`.
            pub const TOPICS: &[&str] = &[$($path),*];

            /// Calls `visit` with every topic, typed.
            pub fn visit_topics<V: VisitTopic>(visit: &mut V) {
                $(visit.topic($name);)*
            }
        };
    }

    /// What to do with each topic, for [`visit_topics`].
    pub trait VisitTopic {
        fn topic<T: Stamped>(&mut self, topic: Topic<T>);
    }

    topics! {
        MOTOR_STATE: MotorState = "capstan/motor/state";
        MOTOR_COMMAND: MotorCommand = "capstan/motor/command";
        REFERENCE: Reference = "capstan/reference";
        ADS_SHAPE: AdsShape = "capstan/ads/shape";
        ADS_IMU: AdsImu = "capstan/ads/imu";
        CONFIG_STATE: ConfigState = "capstan/config/state";
        CONTROLLER_STATUS: ControllerStatus = "capstan/controller/status";
        /// The simulator's ground truth, for evaluation only.
        TRUTH: Truth = "capstan/truth/state";
        BENCH_READING: BenchReading = "capstan/bench/reading";
        EXPERIMENT_RUN: RunStart = "capstan/experiment/run";
        TELEOP_STATE: TeleopState = "capstan/teleop/state";
        OPERATOR_REFERENCE: OperatorReference = "capstan/teleop/reference";
    }

    /// Who may command the motors.
    pub const MOTOR_LEASE: RequestResponse<LeaseRequest, LeaseGrant> =
        RequestResponse::new("capstan/motor/lease");
    /// Whose reference is the system's: the generator's, or a teleop
    /// process's while it holds this lease (a request for instance 0
    /// gives it back).
    pub const REFERENCE_LEASE: RequestResponse<LeaseRequest, LeaseGrant> =
        RequestResponse::new("capstan/reference/lease");
    /// Enable, disable or read teleoperation.
    pub const TELEOP_COMMAND: RequestResponse<TeleopCommand, TeleopReply> =
        RequestResponse::new("capstan/teleop/command");
    /// Switch the running scheme.
    pub const CONTROLLER_SWITCH: RequestResponse<SwitchRequest, SwitchReply> =
        RequestResponse::new("capstan/controller/switch");
    /// The simulated rig's I2C bus (the ADS modules).
    pub const SIM_I2C: RequestResponse<I2cRequest, I2cResponse> =
        RequestResponse::new("capstan/sim/i2c");
    /// Inject a fault into the simulated rig.
    pub const SIM_FAULT: RequestResponse<fault::FaultRequest, fault::FaultReply> =
        RequestResponse::new("capstan/sim/fault");

    /// A configuration change began or settled ([`crate::config_change`]).
    pub const CONFIG_CHANGE: Event = Event::new("capstan/config/change");
    /// `motor-io` published a `motor/state` sample. The controller sleeps on
    /// it, so each cycle starts when the board's frame arrives.
    pub const MOTOR_STATE_READY: Event = Event::new("capstan/motor/state/ready");
    /// A `sim/i2c` request is waiting.
    pub const SIM_I2C_REQUEST: Event = Event::new("capstan/sim/i2c/request");
    /// `teleop` published a `teleop/reference` sample. `reference` wakes
    /// on it, so the operator's input does not wait for its next cycle.
    pub const OPERATOR_REFERENCE_READY: Event = Event::new("capstan/teleop/reference/ready");
    /// A controller published a `motor/command` sample. `motor-io` waits on
    /// it to send the answer to a state in the same board cycle.
    pub const MOTOR_COMMAND_READY: Event = Event::new("capstan/motor/command/ready");
}

/// The `config/change` event's ids.
pub mod config_change {
    /// A change of the configuration began (its onset is in `config/state`).
    pub const ONSET: usize = 1;
    /// The tube settled again.
    pub const SETTLED: usize = 2;
}

/// A message that starts with a [`Header`].
pub trait Stamped:
    Copy
    + std::fmt::Debug
    + ZeroCopySend
    + Serialize
    + serde::de::DeserializeOwned
    + JsonSchema
    + 'static
{
    fn header(&self) -> &Header;

    /// Moves every CLOCK_MONOTONIC stamp the message carries by `by_ns`
    /// (a stamp of 0, "none", stays 0): a replayed log, re-timed onto this
    /// boot's clock, keeps its samples' ages and run epochs consistent.
    fn shift_clock(&mut self, by_ns: i64);

    /// The versioned type name (`capstan.X.vN`), as iceoryx2 and the logs
    /// know it.
    fn versioned_name() -> &'static str {
        // SAFETY: only reads the name given in `#[type_name]`; nothing here
        // relies on the layout guarantee the trait's safety contract is about.
        unsafe { <Self as ZeroCopySend>::type_name() }
    }
}

fn shift_stamp(stamp_ns: &mut u64, by_ns: i64) {
    if *stamp_ns != 0 {
        *stamp_ns = stamp_ns.saturating_add_signed(by_ns);
    }
}

/// `Stamped` for each type, naming its stamps besides the header's.
macro_rules! stamped {
    ($($t:ty $(: $($stamp:ident),+)?);* $(;)?) => {$(
        impl Stamped for $t {
            fn header(&self) -> &Header {
                &self.header
            }

            fn shift_clock(&mut self, by_ns: i64) {
                shift_stamp(&mut self.header.sample_time_ns, by_ns);
                $($(shift_stamp(&mut self.$stamp, by_ns);)+)?
            }
        }
    )*};
}

stamped!(
    MotorState: input_ns;
    MotorCommand: input_ns;
    Reference: run_epoch_ns, input_ns;
    AdsShape;
    AdsImu;
    ConfigState: onset_time_ns;
    ControllerStatus;
    Truth: run_epoch_ns;
    BenchReading;
    RunStart: epoch_ns;
    TeleopState: input_ns;
    OperatorReference: input_ns;
);

/// Quality of service, all in one place.
pub mod qos {
    /// Samples a late subscriber receives on connecting.
    pub const HISTORY: usize = 1;
    /// Samples a subscriber buffers before the oldest is dropped: the
    /// logger's margin for a slow disk before it counts losses.
    pub const SUBSCRIBER_BUFFER: usize = 64;
    /// Publishers per topic: an active and a standby controller, the CLI,
    /// and room for one rogue (ignored without the lease, not refused).
    pub const MAX_PUBLISHERS: usize = 4;
    /// Subscribers per topic: the consumers, the logger, `capstan` tools.
    pub const MAX_SUBSCRIBERS: usize = 8;
    /// Servers per request-response service: `controller/switch` has one
    /// per controller instance.
    pub const MAX_SERVERS: usize = 4;
    /// Clients per request-response service: controller instances and the CLI.
    pub const MAX_CLIENTS: usize = 8;
}
