//! What rig-sim's core is read from and written to: the board's wire, the
//! modules' register maps, truth and the bench's instruments out, the
//! experiment's runs and fault requests in.

use crate::rig::{Inputs, Outputs, RigCore};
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

pub struct Ports {
    pub link: board_link::BoardLink,
    sensors: i2c_server::SimulatedAds,
    truth: Publisher<msgs::Truth>,
    /// The bench instruments, when laid out as the calibration bench.
    bench: Option<Publisher<msgs::BenchReading>>,
    /// The runs the endoscope follows; a bench stays where it is laid out.
    runs: Option<msgs::run::RunFollower>,
    faults: FaultServer,
    epoch_ns: u64,
    /// CLOCK_MONOTONIC of the rig's time 0, and the rig's time at the
    /// last read.
    start_ns: u64,
    now: Duration,
}

impl Ports {
    pub fn open(
        node: &Node,
        bench: bool,
        epoch_ns: u64,
        link: board_link::BoardLink,
        sensors: i2c_server::SimulatedAds,
        start_ns: u64,
    ) -> Result<Self> {
        Ok(Self {
            link,
            sensors,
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
            epoch_ns,
            start_ns,
            now: Duration::ZERO,
        })
    }
}

impl node::Ports<RigCore> for Ports {
    fn read(&mut self, inputs: &mut Inputs) {
        let now_ns = node::monotonic_ns();
        self.now = Duration::from_nanos(now_ns.saturating_sub(self.start_ns));
        inputs.messages.clear();
        inputs.rerun_in_s = self
            .runs
            .as_mut()
            .and_then(|r| r.poll())
            .map(|epoch_ns| -node::scenario_time_s(epoch_ns, now_ns));
        inputs.run_epoch_ns = self.runs.as_ref().map_or(self.epoch_ns, |r| r.epoch_ns());
        inject_faults(&self.faults, &mut self.link, &self.sensors, self.now);
        self.link.read(self.now, &mut inputs.messages);
    }

    /// The state frame to the client, the shape to the modules, the truth
    /// (and the bench's reading) out.
    fn write(&mut self, out: &Outputs) {
        self.link.send(&out.frame);
        self.sensors.update(self.now.as_secs_f64(), &out.truth);
        if let Ok(s) = self.truth.loan_uninit() {
            let _ = s.write_payload(out.truth_sample).send();
        }
        if let (Some(publisher), Some(b)) = (&self.bench, out.bench) {
            let _ = publisher.send_copy(msgs::BenchReading {
                header: out.truth_sample.header,
                chi_out_m: b.chi_out_m,
                t_out_n: b.t_out_n,
            });
        }
    }

    fn published(&self) -> u64 {
        1
    }
}

/// Applies every waiting `sim/fault` request and answers it.
fn inject_faults(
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
