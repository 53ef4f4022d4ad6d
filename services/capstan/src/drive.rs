//! `capstan drive --csv FILE`: a CSV trajectory as a source of the system's
//! reference at runtime, beside the generator and teleop, through the same
//! `reference/lease`: it asks for the lease, leads from where the reference
//! stands (fading onto the trajectory), holds the trajectory's end, and
//! gives the lease back (the reference process fades to its generator).

use anyhow::{bail, Context, Result};
use control::reference::{raised_cosine, CsvTrajectory};
use iceoryx2::service::ipc::Service as Ipc;
use std::path::Path;
use std::time::{Duration, Instant};

/// The take-over's fade onto the trajectory, as the hand-back's.
const TAKE_OVER_S: f64 = 1.5;
/// The trajectory's end is held this long before the lease goes back.
const HOLD_END_S: f64 = 0.5;
/// The source's instance name on the lease.
const INSTANCE: &str = "csv";

/// The trajectory as this source leads it: offset at first by where the
/// system's reference stood, the offset fading out over [`TAKE_OVER_S`].
pub struct CsvLead {
    trajectory: CsvTrajectory,
    offset_m: [f64; 2],
}

impl CsvLead {
    pub fn new(trajectory: CsvTrajectory, from_m: [f64; 2]) -> Self {
        let start = trajectory.at(0.0);
        Self {
            offset_m: [0, 1].map(|d| from_m[d] - start[d].0),
            trajectory,
        }
    }

    /// Position and rate `t_s` into the lead, m and m/s.
    pub fn at(&self, t_s: f64) -> ([f64; 2], [f64; 2]) {
        let (share, rate) = raised_cosine(1.0, 0.0, t_s, TAKE_OVER_S);
        let r = self.trajectory.at(t_s);
        (
            [0, 1].map(|d| r[d].0 + self.offset_m[d] * share),
            [0, 1].map(|d| r[d].1 + self.offset_m[d] * rate),
        )
    }

    /// How long the lead lasts: the trajectory, then its end held.
    pub fn duration_s(&self) -> f64 {
        self.trajectory.duration_s().max(TAKE_OVER_S) + HOLD_END_S
    }
}

pub fn run(csv: &Path, domain: &node::Domain) -> Result<()> {
    let text = std::fs::read_to_string(csv)
        .with_context(|| format!("reading the reference CSV {}", csv.display()))?;
    let trajectory =
        CsvTrajectory::parse(&text).map_err(|e| anyhow::anyhow!("{}: {e}", csv.display()))?;
    let node = crate::live::observer(domain, "capstan-drive")?;
    let ports = Ports::open(&node)?;
    let from = ports
        .newest_reference(Duration::from_secs(2))
        .context("no reference on the system: is reference running?")?;
    let instance_id = msgs::InstanceName::parse(INSTANCE)?.id();
    let epoch = ports.lease(instance_id)?;
    let lead = CsvLead::new(trajectory, from.chi_ref_m);
    println!(
        "{} leads the reference for {:.1} s",
        csv.display(),
        lead.duration_s()
    );
    let outcome = ports.lead(&node, &lead, instance_id, epoch);
    // Given back in every case: the generator's reference fades back in.
    ports.lease(0)?;
    outcome?;
    println!("the lease is given back: the generated reference fades in");
    Ok(())
}

struct Ports {
    references: iceoryx2::port::subscriber::Subscriber<Ipc, msgs::Reference, ()>,
    operator: iceoryx2::port::publisher::Publisher<Ipc, msgs::OperatorReference, ()>,
    ready: iceoryx2::port::notifier::Notifier<Ipc>,
    leases: iceoryx2::port::client::Client<Ipc, msgs::LeaseRequest, (), msgs::LeaseGrant, ()>,
}

impl Ports {
    fn open(node: &iceoryx2::node::Node<Ipc>) -> Result<Self> {
        use msgs::service::*;
        Ok(Self {
            references: msgs::subscriber(node, REFERENCE)?,
            operator: msgs::publisher(node, OPERATOR_REFERENCE)?,
            ready: msgs::notifier(node, OPERATOR_REFERENCE_READY)?,
            leases: msgs::client(node, REFERENCE_LEASE)?,
        })
    }

    fn newest_reference(&self, within: Duration) -> Option<msgs::Reference> {
        let deadline = Instant::now() + within;
        while Instant::now() < deadline {
            let mut newest = None;
            while let Ok(Some(r)) = self.references.receive() {
                newest = Some(*r);
            }
            if newest.is_some() {
                return newest;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        None
    }

    /// Asks for the lease for `instance_id` (0: gives it back); its epoch.
    fn lease(&self, instance_id: u64) -> Result<u64> {
        let pending = self
            .leases
            .send_copy(msgs::LeaseRequest { instance_id })
            .map_err(|e| anyhow::anyhow!("asking for the reference lease: {e:?}"))?;
        let deadline = Instant::now() + Duration::from_secs(2);
        while Instant::now() < deadline {
            if let Ok(Some(grant)) = pending.receive() {
                return Ok(grant.lease_epoch);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        bail!("reference did not answer the lease request within 2 s")
    }

    /// Publishes the lead at 1 kHz to its end, or until Ctrl-C, or until
    /// the system's reference names another leader (the lease was taken).
    fn lead(
        &self,
        node: &iceoryx2::node::Node<Ipc>,
        lead: &CsvLead,
        instance_id: u64,
        epoch: u64,
    ) -> Result<()> {
        let start = Instant::now();
        let mut ticker = node::Ticker::new(Duration::from_millis(1));
        let mut seq = 0;
        while node::keep_running(node, Duration::ZERO) {
            let t_s = start.elapsed().as_secs_f64();
            if t_s > lead.duration_s() {
                return Ok(());
            }
            let (chi_ref_m, chi_ref_rate_m_per_s) = lead.at(t_s);
            seq += 1;
            let sample = msgs::OperatorReference {
                header: msgs::Header {
                    seq,
                    sample_time_ns: node::monotonic_ns(),
                },
                chi_ref_m,
                chi_ref_rate_m_per_s,
                instance_id,
                lease_epoch: epoch,
                input_ns: 0,
            };
            if self.operator.send_copy(sample).is_ok() {
                let _ = self.ready.notify();
            }
            let mut led_by = None;
            while let Ok(Some(r)) = self.references.receive() {
                led_by = Some(r.leader_id);
            }
            if t_s > 0.1 && led_by.is_some_and(|id| id != instance_id) {
                bail!("the reference lease was taken by another source");
            }
            ticker.wait();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lead_starts_where_the_reference_stands_and_fades_onto_the_trajectory() {
        let csv = "time_s,chi_ref_dof1_mm,chi_ref_dof2_mm\n0,2,3\n4,6,3\n";
        let lead = CsvLead::new(CsvTrajectory::parse(csv).unwrap(), [5e-3, 1e-3]);
        let (p0, _) = lead.at(0.0);
        assert!((p0[0] - 5e-3).abs() < 1e-12 && (p0[1] - 1e-3).abs() < 1e-12);
        let (p, _) = lead.at(TAKE_OVER_S);
        let on = CsvTrajectory::parse(csv).unwrap().at(TAKE_OVER_S);
        assert!((p[0] - on[0].0).abs() < 1e-12 && (p[1] - on[1].0).abs() < 1e-12);
        // No step anywhere on the way: 1 ms apart, never more than the
        // trajectory's 1 mm/s and the fade's own rate allow.
        let steps = (1..5000).map(|k| {
            let (a, b) = (lead.at((k - 1) as f64 * 1e-3).0, lead.at(k as f64 * 1e-3).0);
            (a[0] - b[0]).abs().max((a[1] - b[1]).abs())
        });
        assert!(steps.fold(0.0, f64::max) < 5e-6);
        assert!((lead.duration_s() - 4.5).abs() < 1e-12);
    }
}
