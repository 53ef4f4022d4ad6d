//! What rig-sim talks to besides the board link and the I2C bus: truth and
//! the bench's instruments out, the experiment's runs and fault requests in.

use crate::{board_link, i2c_server};
use anyhow::Result;
use std::time::Duration;

pub type Node = iceoryx2::node::Node<iceoryx2::service::ipc::Service>;
type Publisher<T> = iceoryx2::port::publisher::Publisher<iceoryx2::service::ipc::Service, T, ()>;
type FaultServer = iceoryx2::port::server::Server<
    iceoryx2::service::ipc::Service,
    msgs::fault::FaultRequest,
    (),
    msgs::fault::FaultReply,
    (),
>;

/// What rig-sim talks to besides the board link and the I2C bus.
pub struct Ports {
    truth: Publisher<msgs::Truth>,
    /// The bench instruments, when laid out as the calibration bench.
    bench: Option<Publisher<msgs::BenchReading>>,
    /// The runs the endoscope follows; a bench stays where it is laid out.
    pub runs: Option<msgs::run::RunFollower>,
    pub faults: FaultServer,
}

impl Ports {
    pub fn open(node: &Node, bench: bool, epoch_ns: u64) -> Result<Self> {
        Ok(Self {
            truth: msgs::publisher(node, msgs::service::TRUTH)?,
            bench: match bench {
                true => Some(msgs::publisher(node, msgs::service::BENCH_READING)?),
                false => None,
            },
            runs: match bench {
                false => Some(msgs::run::RunFollower::open(node, epoch_ns)?),
                true => None,
            },
            faults: msgs::server(node, msgs::service::SIM_FAULT)?,
        })
    }

    /// This cycle's truth, and the bench's reading when there is a bench.
    pub fn publish(&self, sample: msgs::Truth, link: &mut board_link::BoardLink) {
        if let Ok(s) = self.truth.loan_uninit() {
            let _ = s.write_payload(sample).send();
        }
        if let Some(out) = &self.bench {
            let b = link.bench_reading();
            let _ = out.send_copy(msgs::BenchReading {
                header: sample.header,
                chi_out_m: b.chi_out_m,
                t_out_n: b.t_out_n,
            });
        }
    }
}

/// Applies every waiting `sim/fault` request and answers it.
pub fn inject_faults(
    server: &FaultServer,
    link: &mut board_link::BoardLink,
    sensors: &i2c_server::SimulatedAds,
    now: Duration,
) {
    use msgs::fault::SimFault;
    while let Ok(Some(request)) = server.receive() {
        let modules = imu_sim::emulator::MODULES as u8;
        let accepted = match SimFault::from_request(&request, modules) {
            Ok(SimFault::Imu { module, fault }) => {
                sensors.set_fault(module, fault);
                tracing::warn!(module, ?fault, "fault injected into an ADS module");
                true
            }
            Ok(SimFault::SerialUnplugged { for_ms }) => {
                link.unplug(now, Duration::from_millis(u64::from(for_ms)));
                true
            }
            Err(e) => {
                tracing::error!("sim/fault request refused: {e}");
                false
            }
        };
        let _ = request.send_copy(msgs::fault::FaultReply {
            accepted: u8::from(accepted),
        });
    }
}

pub fn truth_sample(
    seq: u64,
    sample_time_ns: u64,
    run_epoch_ns: u64,
    t: &plant::Truth,
) -> msgs::Truth {
    msgs::Truth {
        header: msgs::Header {
            seq,
            sample_time_ns,
        },
        run_epoch_ns,
        phi_l_rad: t.phi_l_rad,
        chi_in_m: t.chi_in_m,
        chi_out_m: t.chi_out_m,
        t_out_n: t.t_out_n,
        theta_rad: t.theta_rad,
    }
}
