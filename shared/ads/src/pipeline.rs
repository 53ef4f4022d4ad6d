//! The whole angle-detecting system for one sample: read every module
//! through its driver, fuse, and turn the orientations into the shape. A
//! module that fails is reported in the sample's flags (its last
//! orientation stands in); its supervisor resets it after repeated failures
//! and it rejoins when it answers again.

use crate::calibration::ModuleCalibration;
use crate::fusion::{BiasKalmanParams, Filter, LearntBias, ModuleFusion};
use crate::shape::{bending_angles_rad, PhiUnwrapper};
use embedded_hal::delay::DelayNs;
use embedded_hal::i2c::I2c;
use imu::{Magnetic, Mpu9250, Supervisor};
use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3, Vector4};

/// Module indices: the tip, the base of the bending section, the proximal
/// end of the insertion section.
pub const TIP: usize = 0;
pub const BASE: usize = 1;
pub const PROXIMAL: usize = 2;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineConfig {
    pub filter: Filter,
    pub bias: BiasKalmanParams,
    /// The nominal sample rate (each sample says how much time it covers).
    pub rate_hz: f64,
    /// Consecutive failed reads before a module is reset.
    pub failures_before_reset: u32,
    /// The configuration known at start (calibration), which fixes the
    /// whole turns of `Phi_L`.
    pub initial_phi_l_rad: f64,
    /// Readings (with a fresh field) averaged, against the gyro, for how
    /// far a module's orientation is off: after its first reading's, and
    /// after the rotation it missed while reset. One noisy reading would
    /// start it a degree off.
    pub warm_up_readings: u32,
    /// After its first orientation a module still counts as failed for
    /// this long, while the filter and the bias estimate settle.
    pub settle_s: f64,
    /// Gravity and the field disagreeing with the fused orientation by
    /// more than this, `reseed_after` samples in a row, restart the
    /// module from them (the gyro's integral is lost after a stall).
    pub reseed_above_rad: f64,
    pub reseed_after: u32,
    /// The modules' hard-iron offsets and the `Phi_L` offset.
    pub modules: ModuleCalibration,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            filter: Filter::default(),
            bias: BiasKalmanParams::default(),
            rate_hz: 100.0,
            failures_before_reset: 5,
            initial_phi_l_rad: 160f64.to_radians(),
            warm_up_readings: 20,
            settle_s: 0.5,
            reseed_above_rad: 10f64.to_radians(),
            reseed_after: 3,
            modules: ModuleCalibration::default(),
        }
    }
}

/// One output sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeSample {
    pub theta_rad: [f64; 2],
    pub phi_l_rad: f64,
    /// Bit `i`: module `i` failed (or is still warming up) this sample.
    pub failed_modules: u8,
    pub orientations: [UnitQuaternion<f64>; 3],
    /// What each module read this sample (`None` if it failed).
    pub readings: [Option<Reading>; 3],
    /// Why each failed module's last read failed (`None`: it read fine).
    pub faults: [Option<&'static str>; 3],
}

/// One module's raw reading in SI units (the field before the hard-iron
/// correction, what calibrating it needs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    pub gyro_rad_per_s: Vector3<f64>,
    pub accel_m_per_s2: Vector3<f64>,
    /// `None` when the magnetometer had no new sample (or overflowed).
    pub field_ut: Option<Vector3<f64>>,
    pub temperature_c: f64,
}

/// A module's fusion, from its first readings on.
enum Fusion {
    WarmingUp(WarmUp),
    Rejoining(Rejoin),
    Running(Run),
}

/// Before a module's first orientation.
struct WarmUp {
    /// Where the gyro bias estimate starts: learnt by the service's
    /// previous run, or none (zero, with the full initial uncertainty).
    prior: Option<LearntBias>,
}

/// Reset after failed reads, the fusion and its gyro bias estimate kept:
/// the gyro missed the module's motion while it was away, so from its
/// first readings on gravity and the field differ from the propagated
/// orientation by one rotation (fixed in the world frame), averaged here.
/// Starting over instead took 0.7 s: the warm-up, and the settling of a
/// bias learnt again from zero. A first start goes through here too, from
/// its first reading's orientation.
struct Rejoin {
    fusion: ModuleFusion,
    age_s: f64,
    /// Sum of the world-frame offsets' quaternions, signs aligned.
    offset_sum: Vector4<f64>,
    readings: u32,
}

struct Run {
    fusion: ModuleFusion,
    age_s: f64,
    disagreeing: u32,
}

impl Fusion {
    fn new() -> Self {
        Self::warming_up(None)
    }

    fn warming_up(prior: Option<LearntBias>) -> Self {
        Self::WarmingUp(WarmUp { prior })
    }

    /// What a reset module starts from.
    fn reset(self) -> Self {
        match self {
            Self::Running(Run { fusion, age_s, .. })
            | Self::Rejoining(Rejoin { fusion, age_s, .. }) => Self::Rejoining(Rejoin {
                fusion,
                age_s,
                offset_sum: Vector4::zeros(),
                readings: 0,
            }),
            Self::WarmingUp(w) => Self::warming_up(w.prior),
        }
    }

    fn running(&self) -> Option<&Run> {
        match self {
            Self::Running(run) => Some(run),
            Self::WarmingUp(_) | Self::Rejoining(_) => None,
        }
    }
}

struct Slot<D> {
    driver: Mpu9250<D>,
    hard_iron_ut: Vector3<f64>,
    fusion: Fusion,
    supervisor: Supervisor,
    ready: bool,
    fault: Option<&'static str>,
    /// Time since the last fused reading: after a failed read the gyro's
    /// next step covers the gap (one sample's time lost 10 ms of motion).
    unfused_s: f64,
}

pub struct Pipeline<D> {
    slots: [Slot<D>; 3],
    unwrapper: PhiUnwrapper,
    config: PipelineConfig,
    last: [UnitQuaternion<f64>; 3],
    phi_l_rad: f64,
}

impl<D: I2c> Pipeline<D> {
    pub fn new(drivers: [Mpu9250<D>; 3], config: PipelineConfig) -> Self {
        let mut module = 0;
        Self {
            slots: drivers.map(|driver| {
                module += 1;
                Slot {
                    driver,
                    hard_iron_ut: config.modules.hard_iron(module - 1),
                    fusion: Fusion::new(),
                    supervisor: Supervisor::new(config.failures_before_reset),
                    ready: false,
                    fault: None,
                    unfused_s: 0.0,
                }
            }),
            // The unwrapper sees the modules' turn, offset included.
            unwrapper: PhiUnwrapper::starting_at(
                config.initial_phi_l_rad + config.modules.phi_l_offset_rad,
            ),
            config,
            last: [UnitQuaternion::identity(); 3],
            phi_l_rad: config.initial_phi_l_rad,
        }
    }

    /// The drivers, e.g. for a simulation to reach the bus.
    pub fn driver_mut(&mut self, module: usize) -> Option<&mut Mpu9250<D>> {
        self.slots.get_mut(module).map(|s| &mut s.driver)
    }

    /// How long before a read the modules moved as it shows: their
    /// filters' delay (the gyro's, which the fused motion follows). A
    /// sample's stamp is its read's time less this.
    pub fn motion_age_s(&self) -> f64 {
        self.slots
            .iter()
            .map(|s| s.driver.config().dlpf.gyro_delay_s())
            .fold(0.0, f64::max)
    }

    /// What each settled module's gyro bias estimate has learnt (`None`
    /// for a module still warming up, settling or away), for a restarted
    /// service to [`resume`](Self::resume) from.
    pub fn learnt_biases(&self) -> [Option<LearntBias>; 3] {
        let config = &self.config;
        [0, 1, 2].map(|i| match &self.slots[i].fusion {
            Fusion::Running(run) if run.age_s >= config.settle_s => Some(run.fusion.learnt_bias()),
            _ => None,
        })
    }

    /// How the gyro bias estimates learn (and what a resumed one's age
    /// costs it in certainty).
    pub fn bias_params(&self) -> &BiasKalmanParams {
        &self.config.bias
    }

    /// Starts each module still warming up from the gyro bias learnt before
    /// (the caller ages it for the time between), instead of from zero: a
    /// fresh estimate learns only while its module turns slowly, and a tip
    /// that keeps moving left the bending angles off by up to a degree for
    /// tens of seconds after a restart.
    pub fn resume(&mut self, learnt: [Option<LearntBias>; 3]) {
        for (slot, learnt) in self.slots.iter_mut().zip(learnt) {
            if let Fusion::WarmingUp(w) = &mut slot.fusion {
                w.prior = learnt;
            }
        }
    }

    /// Reads, fuses and measures once; `elapsed_s` is the time since the
    /// previous sample, as the caller's clock measured it.
    pub fn sample(&mut self, delay: &mut impl DelayNs, elapsed_s: f64) -> ShapeSample {
        let dt_s = if elapsed_s.is_finite() && elapsed_s > 0.0 {
            elapsed_s
        } else {
            1.0 / self.config.rate_hz
        };
        let mut failed = 0u8;
        let mut readings = [None; 3];
        let mut faults = [None; 3];
        for (i, slot) in self.slots.iter_mut().enumerate() {
            readings[i] = slot.step(delay, &self.config, dt_s);
            let healthy = readings[i].is_some() && slot.settled(&self.config);
            match (healthy, slot.orientation()) {
                (true, Some(q)) if q.coords.iter().all(|c| c.is_finite()) => self.last[i] = q,
                (true, Some(_)) => {
                    // Never expected; never passed on either: start over.
                    slot.fusion = Fusion::new();
                    slot.fault = Some("non-finite orientation");
                    failed |= 1 << i;
                }
                _ => failed |= 1 << i,
            }
            faults[i] = slot.fault;
        }
        // The turn counter sees fused orientations only: a stand-in would
        // count a whole turn that never happened.
        let ends = (1 << PROXIMAL) | (1 << BASE);
        if failed & ends == 0 {
            self.phi_l_rad = self
                .unwrapper
                .update(&self.last[PROXIMAL], &self.last[BASE])
                - self.config.modules.phi_l_offset_rad;
        }
        ShapeSample {
            theta_rad: bending_angles_rad(&self.last[BASE], &self.last[TIP]),
            phi_l_rad: self.phi_l_rad,
            failed_modules: failed,
            orientations: self.last,
            readings,
            faults,
        }
    }
}

impl<D: I2c> Slot<D> {
    fn orientation(&self) -> Option<UnitQuaternion<f64>> {
        self.fusion.running().map(|run| run.fusion.orientation())
    }

    fn settled(&self, config: &PipelineConfig) -> bool {
        self.fusion
            .running()
            .is_some_and(|run| run.age_s >= config.settle_s)
    }

    /// One module's read and fusion; `None` if it failed.
    fn step(
        &mut self,
        delay: &mut impl DelayNs,
        config: &PipelineConfig,
        dt_s: f64,
    ) -> Option<Reading> {
        self.unfused_s += dt_s;
        if !self.ready {
            if let Err(e) = self.driver.init(delay) {
                self.fault = Some(fault_name(&e));
                self.supervisor.failure();
                return None;
            }
            self.ready = true;
        }
        let (inertial, magnetic) = match self.driver.read_sample() {
            Ok(sample) => sample,
            Err(e) => {
                self.fault = Some(fault_name(&e));
                if self.supervisor.failure() {
                    self.ready = false;
                    self.fusion = std::mem::replace(&mut self.fusion, Fusion::new()).reset();
                }
                return None;
            }
        };
        self.supervisor.success();
        self.fault = None;
        let v = |a: [f32; 3]| Vector3::from(a.map(f64::from));
        let reading = Reading {
            gyro_rad_per_s: v(inertial.gyro_rad_per_s),
            accel_m_per_s2: v(inertial.accel_m_per_s2),
            field_ut: match magnetic {
                Magnetic::Field(m) => Some(v(m)),
                Magnetic::NotReady | Magnetic::Overflow => None,
            },
            temperature_c: f64::from(inertial.temp_c),
        };
        let covered_s = std::mem::take(&mut self.unfused_s);
        self.fuse(&reading, config, covered_s);
        Some(reading)
    }

    fn fuse(&mut self, raw: &Reading, config: &PipelineConfig, dt_s: f64) {
        let r = Reading {
            field_ut: raw.field_ut.map(|f| f - self.hard_iron_ut),
            ..*raw
        };
        let fusion = std::mem::replace(&mut self.fusion, Fusion::new());
        self.fusion = fusion.fused(&r, config, dt_s);
    }
}

impl Fusion {
    /// The next state after one reading (field hard-iron corrected).
    fn fused(self, r: &Reading, config: &PipelineConfig, dt_s: f64) -> Self {
        let absolute = r
            .field_ut
            .and_then(|field| initial_orientation(&r.accel_m_per_s2, &field));
        match self {
            Self::WarmingUp(w) => w.next(absolute, config, dt_s),
            Self::Rejoining(j) => j.next(r, absolute, config, dt_s),
            Self::Running(run) => Self::Running(run.next(r, absolute, config, dt_s)),
        }
    }
}

/// Whether `readings` averaged are enough to start from.
fn enough(readings: u32, config: &PipelineConfig) -> bool {
    readings >= config.warm_up_readings.max(1)
}

impl WarmUp {
    /// The first reading that fixes an orientation starts the fusion there;
    /// the readings after it average that one reading's noise out as a
    /// rejoining module does, against the gyro, so a tip that moves
    /// meanwhile does not bias the start.
    fn next(
        self,
        absolute: Option<UnitQuaternion<f64>>,
        config: &PipelineConfig,
        dt_s: f64,
    ) -> Fusion {
        let Some(q) = absolute else {
            return Fusion::WarmingUp(self);
        };
        let fusion = ModuleFusion::new(config.filter, config.bias, dt_s, q);
        Fusion::Rejoining(Rejoin {
            fusion: match &self.prior {
                Some(learnt) => fusion.starting_from(learnt),
                None => fusion,
            },
            age_s: 0.0,
            offset_sum: Vector4::zeros(),
            readings: 0,
        })
    }
}

impl Rejoin {
    fn next(
        mut self,
        r: &Reading,
        absolute: Option<UnitQuaternion<f64>>,
        config: &PipelineConfig,
        dt_s: f64,
    ) -> Fusion {
        let q = self.fusion.propagate(&r.gyro_rad_per_s, dt_s);
        if let Some(absolute) = absolute {
            let offset = (absolute * q.inverse()).into_inner().coords;
            let aligned = if offset.dot(&self.offset_sum) < 0.0 {
                -offset
            } else {
                offset
            };
            self.offset_sum += aligned;
            self.readings += 1;
        }
        if !enough(self.readings, config) {
            return Fusion::Rejoining(self);
        }
        let offset = UnitQuaternion::from_quaternion(Quaternion::from(self.offset_sum));
        let mut fusion = self.fusion;
        fusion.reseed(offset * fusion.orientation());
        Fusion::Running(Run {
            fusion,
            age_s: self.age_s + dt_s,
            disagreeing: 0,
        })
    }
}

impl Run {
    /// Fuses the reading; reseeds from gravity and the field when the
    /// fused orientation has disagreed with them for too long (a stall).
    fn next(
        mut self,
        r: &Reading,
        absolute: Option<UnitQuaternion<f64>>,
        config: &PipelineConfig,
        dt_s: f64,
    ) -> Self {
        let field = r.field_ut.as_ref();
        let q = self
            .fusion
            .update(&r.gyro_rad_per_s, &r.accel_m_per_s2, field, dt_s)
            .orientation;
        if let Some(a) = absolute {
            self.disagreeing = if a.angle_to(&q) > config.reseed_above_rad {
                self.disagreeing + 1
            } else {
                0
            };
            if self.disagreeing >= config.reseed_after {
                self.fusion.reseed(a);
                self.disagreeing = 0;
            }
        }
        self.age_s += dt_s;
        self
    }
}

/// What a failed read says, for the logs.
fn fault_name<E>(e: &imu::Error<E>) -> &'static str {
    match e {
        imu::Error::Bus(_) => "no answer on the bus",
        imu::Error::Mpu6500NoMagnetometer | imu::Error::WrongPart { .. } => "wrong part",
        imu::Error::WrongMagnetometer { .. } => "wrong magnetometer",
        imu::Error::NotInitialised => "not initialised",
        imu::Error::Saturated => "saturated",
        imu::Error::Frozen => "frozen",
    }
}

/// The orientation (body to world: x north, y west, z up) that gravity and
/// the field fix on their own; `None` if they are degenerate.
pub fn initial_orientation(
    accel: &Vector3<f64>,
    mag: &Vector3<f64>,
) -> Option<UnitQuaternion<f64>> {
    let up = accel.try_normalize(1e-9)?;
    let north = (mag - up * mag.dot(&up)).try_normalize(1e-9)?;
    let west = up.cross(&north);
    // Rows: the world's axes in body coordinates.
    let m = Matrix3::from_rows(&[north.transpose(), west.transpose(), up.transpose()]);
    Some(UnitQuaternion::from_rotation_matrix(
        &Rotation3::from_matrix_unchecked(m),
    ))
}
