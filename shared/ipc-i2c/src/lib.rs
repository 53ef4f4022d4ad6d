//! An `embedded_hal::i2c::I2c` bus whose transactions go, over iceoryx2
//! request-response, to the simulated rig's bus (`rig-sim` answers them
//! from its MPU-9250 register maps). The `ads` service drives it exactly as
//! it drives `/dev/i2c-N`.

use embedded_hal::i2c::{ErrorKind, ErrorType, I2c, NoAcknowledgeSource, Operation};
use iceoryx2::port::client::Client;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use msgs::{I2cRequest, I2cResponse, I2C_MAX_BYTES};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IpcI2cError {
    /// Nobody acknowledged the address.
    Nack,
    /// The simulated rig did not answer in time.
    Timeout,
    /// A transaction longer than one request carries.
    TooLong,
    /// iceoryx2 refused the request.
    Ipc,
}

impl embedded_hal::i2c::Error for IpcI2cError {
    fn kind(&self) -> ErrorKind {
        match self {
            Self::Nack => ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address),
            Self::Timeout | Self::TooLong | Self::Ipc => ErrorKind::Other,
        }
    }
}

pub struct IpcI2c {
    client: Client<ipc::Service, I2cRequest, (), I2cResponse, ()>,
    wake: Notifier<ipc::Service>,
    timeout: Duration,
}

impl IpcI2c {
    pub fn open(node: &Node<ipc::Service>, timeout: Duration) -> Result<Self, msgs::PortError> {
        let client = msgs::client(node, msgs::service::SIM_I2C)?;
        let wake = msgs::notifier(node, msgs::service::SIM_I2C_REQUEST)?;
        Ok(Self {
            client,
            wake,
            timeout,
        })
    }

    fn exchange(&mut self, address: u8, write: &[u8], read: &mut [u8]) -> Result<(), IpcI2cError> {
        if write.len() > I2C_MAX_BYTES || read.len() > I2C_MAX_BYTES {
            return Err(IpcI2cError::TooLong);
        }
        let mut request = I2cRequest {
            address,
            write_len: write.len() as u8,
            read_len: read.len() as u8,
            ..I2cRequest::default()
        };
        request.write[..write.len()].copy_from_slice(write);
        let pending = self
            .client
            .send_copy(request)
            .map_err(|_| IpcI2cError::Ipc)?;
        let _ = self.wake.notify();
        let deadline = Instant::now() + self.timeout;
        loop {
            if let Ok(Some(response)) = pending.receive() {
                return match response.status {
                    I2cResponse::ACK => {
                        read.copy_from_slice(&response.read[..read.len()]);
                        Ok(())
                    }
                    I2cResponse::TOO_LONG => Err(IpcI2cError::TooLong),
                    _ => Err(IpcI2cError::Nack),
                };
            }
            if Instant::now() > deadline {
                return Err(IpcI2cError::Timeout);
            }
            std::thread::sleep(Duration::from_micros(20));
        }
    }
}

impl ErrorType for IpcI2c {
    type Error = IpcI2cError;
}

impl I2c for IpcI2c {
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [Operation<'_>],
    ) -> Result<(), IpcI2cError> {
        let mut i = 0;
        while i < operations.len() {
            // A write followed by a read is one repeated-start transaction.
            let (head, tail) = operations.split_at_mut(i + 1);
            match (&mut head[i], tail.first_mut()) {
                (Operation::Write(w), Some(Operation::Read(r))) => {
                    self.exchange(address, w, r)?;
                    i += 2;
                }
                (Operation::Write(w), _) => {
                    self.exchange(address, w, &mut [])?;
                    i += 1;
                }
                (Operation::Read(r), _) => {
                    self.exchange(address, &[], r)?;
                    i += 1;
                }
            }
        }
        Ok(())
    }
}
