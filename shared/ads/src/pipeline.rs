//! The whole angle-detecting system for one sample: read every module
//! through its driver, fuse, and turn the orientations into the shape. A
//! module that fails is reported in the sample's flags (its last
//! orientation stands in); its supervisor resets it after repeated failures
//! and it rejoins when it answers again.

use crate::fusion::{BiasKalmanParams, Filter, ModuleFusion};
use crate::shape::{bending_angles_rad, PhiUnwrapper};
use embedded_hal::delay::DelayNs;
use embedded_hal::i2c::I2c;
use imu::{Magnetic, Mpu9250, Supervisor};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// Module indices: the tip, the base of the bending section, the proximal
/// end of the insertion section.
pub const TIP: usize = 0;
pub const BASE: usize = 1;
pub const PROXIMAL: usize = 2;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineConfig {
    pub filter: Filter,
    pub bias: BiasKalmanParams,
    pub rate_hz: f64,
    /// Consecutive failed reads before a module is reset.
    pub failures_before_reset: u32,
    /// The configuration known at start (calibration), which fixes the
    /// whole turns of `Phi_L`.
    pub initial_phi_l_rad: f64,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            filter: Filter::default(),
            bias: BiasKalmanParams::default(),
            rate_hz: 100.0,
            failures_before_reset: 5,
            initial_phi_l_rad: 160f64.to_radians(),
        }
    }
}

/// One output sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeSample {
    pub theta_rad: [f64; 2],
    pub phi_l_rad: f64,
    /// Bit `i`: module `i` failed this sample.
    pub failed_modules: u8,
    pub orientations: [UnitQuaternion<f64>; 3],
}

struct Slot<D> {
    driver: Mpu9250<D>,
    fusion: Option<ModuleFusion>,
    supervisor: Supervisor,
    ready: bool,
}

pub struct Pipeline<D> {
    slots: [Slot<D>; 3],
    unwrapper: PhiUnwrapper,
    config: PipelineConfig,
}

impl<D: I2c> Pipeline<D> {
    pub fn new(drivers: [Mpu9250<D>; 3], config: PipelineConfig) -> Self {
        Self {
            slots: drivers.map(|driver| Slot {
                driver,
                fusion: None,
                supervisor: Supervisor::new(config.failures_before_reset),
                ready: false,
            }),
            unwrapper: PhiUnwrapper::starting_at(config.initial_phi_l_rad),
            config,
        }
    }

    /// The drivers, e.g. for a simulation to reach the bus.
    pub fn driver_mut(&mut self, module: usize) -> Option<&mut Mpu9250<D>> {
        self.slots.get_mut(module).map(|s| &mut s.driver)
    }

    /// Reads, fuses and measures once.
    pub fn sample(&mut self, delay: &mut impl DelayNs) -> ShapeSample {
        let dt_s = 1.0 / self.config.rate_hz;
        let mut failed = 0u8;
        for (i, slot) in self.slots.iter_mut().enumerate() {
            if !slot.step(delay, &self.config, dt_s) {
                failed |= 1 << i;
            }
        }
        let q = self.slots.each_ref().map(|s| {
            s.fusion
                .as_ref()
                .map_or(UnitQuaternion::identity(), |f| f.orientation())
        });
        ShapeSample {
            theta_rad: bending_angles_rad(&q[BASE], &q[TIP]),
            phi_l_rad: self.unwrapper.update(&q[PROXIMAL], &q[BASE]),
            failed_modules: failed,
            orientations: q,
        }
    }
}

impl<D: I2c> Slot<D> {
    /// One module's read and fusion; false if it failed.
    fn step(&mut self, delay: &mut impl DelayNs, config: &PipelineConfig, dt_s: f64) -> bool {
        if !self.ready {
            match self.driver.init(delay) {
                Ok(_) => self.ready = true,
                Err(_) => {
                    self.supervisor.failure();
                    return false;
                }
            }
        }
        let read = self
            .driver
            .read_inertial()
            .and_then(|i| self.driver.read_magnetic().map(|m| (i, m)));
        let (inertial, magnetic) = match read {
            Ok(r) => r,
            Err(_) => {
                if self.supervisor.failure() {
                    self.ready = false;
                }
                return false;
            }
        };
        self.supervisor.success();
        let v = |a: [f32; 3]| Vector3::from(a.map(f64::from));
        let (gyro, accel) = (v(inertial.gyro_rad_per_s), v(inertial.accel_m_per_s2));
        let mag = match magnetic {
            Magnetic::Field(m) => Some(v(m)),
            Magnetic::NotReady | Magnetic::Overflow => None,
        };
        match (&mut self.fusion, mag) {
            (Some(f), m) => {
                f.update(&gyro, &accel, m.as_ref());
            }
            (None, Some(m)) => {
                if let Some(q) = initial_orientation(&accel, &m) {
                    self.fusion = Some(ModuleFusion::new(config.filter, config.bias, dt_s, q));
                }
            }
            (None, None) => {}
        }
        true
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
