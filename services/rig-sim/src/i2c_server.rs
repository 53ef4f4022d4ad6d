//! The simulated ADS hardware inside `rig-sim`: the MPU-9250 register maps
//! of every module on a simulated bus, driven by the truth plant's shape
//! through the IMU emulator, and a thread that answers `sim/i2c`
//! transactions from that bus at once (so the `ads` service's transaction
//! latency is the IPC's, not the plant's 1 ms period).

use anyhow::Result;
use embedded_hal::i2c::{I2c, Operation};
use imu_sim::emulator::{EmulatorParams, ImuEmulator};
use imu_sim::SimBus;
use msgs::{I2cRequest, I2cResponse};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

/// The bus and what drives it.
pub struct SimulatedAds {
    bus: Arc<Mutex<SimBus>>,
    emulator: ImuEmulator,
}

/// Module `i` sits on multiplexer channel `i`, at 0x68.
impl SimulatedAds {
    pub fn new(seed: u64) -> Self {
        Self {
            bus: Arc::new(Mutex::new(SimBus::ads_modules(seed))),
            emulator: ImuEmulator::new(EmulatorParams::default(), seed),
        }
    }

    /// Moves the modules to the plant's true shape at `time_s`.
    pub fn update(&mut self, time_s: f64, truth: &plant::Truth) {
        let felt = self.emulator.feel(time_s, truth.theta_rad, truth.phi_l_rad);
        self.bus
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .set_felt(time_s, &felt);
    }

    /// Gives ADS module `module` (on the bus) `fault` from now on.
    pub fn set_fault(&self, module: u8, fault: msgs::fault::ImuFault) {
        use msgs::fault::ImuFault;
        let mut bus = self.bus.lock().unwrap_or_else(PoisonError::into_inner);
        let Some(m) = bus.modules.get_mut(usize::from(module)) else {
            return;
        };
        m.faults = match fault {
            ImuFault::Healthy => imu_sim::Faults::default(),
            ImuFault::Unplugged => imu_sim::Faults {
                absent: true,
                ..Default::default()
            },
            ImuFault::Frozen => imu_sim::Faults {
                stuck: true,
                ..Default::default()
            },
            ImuFault::Saturated => imu_sim::Faults {
                saturated: true,
                ..Default::default()
            },
            ImuFault::Nacks { per_mille } => imu_sim::Faults {
                nack_probability: f64::from(per_mille) / 1000.0,
                ..Default::default()
            },
        };
    }

    /// Starts the thread that answers `sim/i2c` in `domain` until `stop`.
    /// (The main loop sets `stop`: on SIGTERM, and when its node fails.)
    pub fn serve(&self, domain: node::Domain, stop: Arc<AtomicBool>) -> JoinHandle<Result<()>> {
        let bus = Arc::clone(&self.bus);
        std::thread::spawn(move || serve(&domain, &bus, &stop))
    }
}

fn serve(domain: &node::Domain, bus: &Mutex<SimBus>, stop: &AtomicBool) -> Result<()> {
    let node = node::open_node(domain, "rig-sim-i2c")?;
    let server = msgs::server::<I2cRequest, I2cResponse>(&node, msgs::service::SIM_I2C)?;
    let wake = msgs::listener(&node, msgs::service::SIM_I2C_REQUEST)?;
    while !stop.load(Ordering::Relaxed) {
        let _ = wake.timed_wait(|_| {}, Duration::from_millis(50));
        while let Ok(Some(request)) = server.receive() {
            let mut bus = bus.lock().unwrap_or_else(PoisonError::into_inner);
            let _ = request.send_copy(answer(&mut bus, &request));
        }
    }
    Ok(())
}

/// One transaction on the simulated bus.
pub fn answer(bus: &mut SimBus, r: &I2cRequest) -> I2cResponse {
    let (w, n) = (usize::from(r.write_len), usize::from(r.read_len));
    let mut response = I2cResponse::default();
    if w > r.write.len() || n > response.read.len() {
        response.status = I2cResponse::TOO_LONG;
        return response;
    }
    let mut read = [0u8; msgs::I2C_MAX_BYTES];
    let result = match (w, n) {
        (0, _) => bus.transaction(r.address, &mut [Operation::Read(&mut read[..n])]),
        (_, 0) => bus.transaction(r.address, &mut [Operation::Write(&r.write[..w])]),
        _ => bus.transaction(
            r.address,
            &mut [
                Operation::Write(&r.write[..w]),
                Operation::Read(&mut read[..n]),
            ],
        ),
    };
    match result {
        Ok(()) => response.read = read,
        Err(_) => response.status = I2cResponse::NACK_ADDRESS,
    }
    response
}
