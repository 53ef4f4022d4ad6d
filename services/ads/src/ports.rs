//! ads's ports: `ads/shape` and `ads/imu` out, and the state file the
//! modules' learnt biases are kept in.

use crate::sampling::{Outputs, Sampling};
use crate::state_file::StateFile;
use anyhow::Result;
use embedded_hal::i2c::I2c;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;

type Ipc = ipc::Service;

pub struct Ports {
    shapes: Publisher<Ipc, msgs::AdsShape, ()>,
    raw: Publisher<Ipc, msgs::AdsImu, ()>,
    state: Option<StateFile>,
}

impl Ports {
    pub fn open(node: &Node<Ipc>, state: Option<StateFile>) -> Result<Self> {
        Ok(Self {
            shapes: msgs::publisher(node, msgs::service::ADS_SHAPE)?,
            raw: msgs::publisher(node, msgs::service::ADS_IMU)?,
            state,
        })
    }
}

impl<D: I2c> node::Ports<Sampling<D>> for Ports {
    /// The core reads its modules itself, through their drivers.
    fn read(&mut self, _: &mut ()) {}

    fn write(&mut self, out: &Outputs) {
        let _ = self.raw.send_copy(out.imu);
        let _ = self.shapes.send_copy(out.shape);
        if let (Some(file), Some((now_ns, learnt))) = (self.state.as_mut(), out.learnt) {
            file.save(now_ns, learnt);
        }
    }

    fn published(&self) -> u64 {
        2
    }
}
