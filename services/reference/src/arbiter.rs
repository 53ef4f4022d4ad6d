//! Whose reference is the system's: the generator's, or a teleop
//! process's while it holds the `reference/lease`, the lease pattern of the
//! motor path. Only the holder's samples count. A holder that falls silent
//! holds the tip where its last sample left it; a lease given back hands
//! the reference to the generator through a fade, so neither change of
//! source is a jump.

use msgs::{LeaseGrant, OperatorReference, Reference};

/// The holder's samples older than this no longer move the tip: it holds.
const SILENT_AFTER_NS: u64 = 50_000_000;
/// How long the hand-back to the generator fades: about the generator's
/// own slowest segment, well within its rates.
const HANDBACK_S: f64 = 1.5;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Holder {
    instance_id: u64,
    epoch: u64,
}

/// The fade from where the operator left the reference to the generator's.
#[derive(Debug, Clone, Copy)]
struct Handback {
    /// The operator's last reference less the generator's then, per DOF.
    offset_m: [f64; 2],
    start_ns: u64,
}

#[derive(Debug, Default)]
pub struct Arbiter {
    holder: Option<Holder>,
    epoch: u64,
    handback: Option<Handback>,
    /// The last reference sent, what a silent holder holds.
    last: Option<Reference>,
}

impl Arbiter {
    /// A lease request from `instance_id`; 0 gives the lease back to the
    /// generator (from `now_ns`, through the fade).
    pub fn request(&mut self, instance_id: u64, now_ns: u64, generated: &Reference) -> LeaseGrant {
        // The holder asking again (a request resent, its answer late) keeps
        // its epoch: whichever grant it takes, its samples count.
        if let Some(h) = self.holder.filter(|h| h.instance_id == instance_id) {
            return LeaseGrant {
                instance_id,
                lease_epoch: h.epoch,
            };
        }
        self.epoch += 1;
        if instance_id == 0 {
            if self.holder.take().is_some() {
                let last = self.last.unwrap_or(*generated);
                self.handback = Some(Handback {
                    offset_m: [0, 1].map(|d| last.chi_ref_m[d] - generated.chi_ref_m[d]),
                    start_ns: now_ns,
                });
                tracing::info!("reference lease given back: the generator's again");
            }
        } else {
            self.holder = Some(Holder {
                instance_id,
                epoch: self.epoch,
            });
            self.handback = None;
            tracing::info!(
                instance = instance_id,
                epoch = self.epoch,
                "reference lease granted"
            );
        }
        LeaseGrant {
            instance_id,
            lease_epoch: self.epoch,
        }
    }

    /// The system's reference at `now_ns`, of the generator's and the
    /// newest operator sample.
    pub fn choose(
        &mut self,
        now_ns: u64,
        generated: &Reference,
        operator: Option<&OperatorReference>,
    ) -> Reference {
        let chosen = match self.holder {
            Some(h) => {
                let fresh = operator.filter(|o| {
                    (o.instance_id, o.lease_epoch) == (h.instance_id, h.epoch)
                        && now_ns.saturating_sub(o.header.sample_time_ns) <= SILENT_AFTER_NS
                });
                let led = match (fresh, self.last) {
                    (Some(o), _) => Reference {
                        chi_ref_m: o.chi_ref_m,
                        chi_ref_rate_m_per_s: o.chi_ref_rate_m_per_s,
                        input_ns: o.input_ns,
                        ..*generated
                    },
                    (None, Some(last)) => Reference {
                        chi_ref_rate_m_per_s: [0.0; 2],
                        ..with_header(last, generated)
                    },
                    (None, None) => *generated,
                };
                Reference {
                    leader_id: h.instance_id,
                    ..led
                }
            }
            None => match self.handback {
                Some(b) => self.faded(b, now_ns, generated),
                None => *generated,
            },
        };
        self.last = Some(chosen);
        chosen
    }

    fn faded(&mut self, b: Handback, now_ns: u64, generated: &Reference) -> Reference {
        let elapsed_s = node::scenario_time_s(b.start_ns, now_ns);
        if elapsed_s >= HANDBACK_S {
            self.handback = None;
            return *generated;
        }
        let mut r = *generated;
        for d in 0..2 {
            let (share, rate) = control::reference::raised_cosine(1.0, 0.0, elapsed_s, HANDBACK_S);
            r.chi_ref_m[d] += b.offset_m[d] * share;
            r.chi_ref_rate_m_per_s[d] += b.offset_m[d] * rate;
        }
        r
    }
}

/// `last`'s reference with `now`'s header and run.
fn with_header(last: Reference, now: &Reference) -> Reference {
    Reference {
        header: now.header,
        run_epoch_ns: now.run_epoch_ns,
        ..last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn generated(at_ns: u64, x_m: f64) -> Reference {
        Reference {
            header: msgs::Header {
                seq: at_ns / MS,
                sample_time_ns: at_ns,
            },
            chi_ref_m: [x_m, x_m],
            chi_ref_rate_m_per_s: [0.001, 0.001],
            run_epoch_ns: 1,
            input_ns: 0,
            leader_id: 0,
        }
    }

    fn operator(at_ns: u64, x_m: f64, grant: LeaseGrant) -> OperatorReference {
        OperatorReference {
            header: msgs::Header {
                seq: 1,
                sample_time_ns: at_ns,
            },
            chi_ref_m: [x_m, x_m],
            chi_ref_rate_m_per_s: [0.0; 2],
            instance_id: grant.instance_id,
            lease_epoch: grant.lease_epoch,
            input_ns: at_ns - MS / 2,
        }
    }

    #[test]
    fn only_the_lease_holders_samples_count() {
        let mut a = Arbiter::default();
        let g = generated(10 * MS, 3e-3);
        let stranger = operator(
            10 * MS,
            5e-3,
            LeaseGrant {
                instance_id: 9,
                lease_epoch: 1,
            },
        );
        assert_eq!(a.choose(10 * MS, &g, Some(&stranger)).chi_ref_m, [3e-3; 2]);
        let grant = a.request(7, 10 * MS, &g);
        let holder = operator(11 * MS, 4e-3, grant);
        let chosen = a.choose(11 * MS, &generated(11 * MS, 3e-3), Some(&holder));
        assert_eq!(chosen.chi_ref_m, [4e-3; 2]);
        assert_eq!(chosen.input_ns, holder.input_ns, "its input can be timed");
        assert_eq!(chosen.leader_id, 7, "and says whose it is");
        assert_eq!(g.leader_id, 0, "the generator's is nobody's");
        // The holder asking again keeps its epoch.
        assert_eq!(a.request(7, 11 * MS, &g), grant);
        // Another asks and is granted: the first's samples no longer count.
        let second = a.request(8, 12 * MS, &g);
        assert_ne!(second.lease_epoch, grant.lease_epoch);
        let late = operator(12 * MS, 6e-3, grant);
        let held = a.choose(12 * MS, &generated(12 * MS, 3e-3), Some(&late));
        assert_eq!(
            held.chi_ref_m, [4e-3; 2],
            "held where the last holder left it"
        );
        assert_eq!(held.chi_ref_rate_m_per_s, [0.0; 2]);
    }

    #[test]
    fn a_silent_holder_holds_the_tip() {
        let mut a = Arbiter::default();
        let grant = a.request(7, 0, &generated(0, 3e-3));
        let o = operator(MS, 4e-3, grant);
        a.choose(MS, &generated(MS, 3e-3), Some(&o));
        let later = a.choose(100 * MS, &generated(100 * MS, 2e-3), Some(&o));
        assert_eq!(
            (later.chi_ref_m, later.chi_ref_rate_m_per_s),
            ([4e-3; 2], [0.0; 2])
        );
        assert_eq!(later.header.sample_time_ns, 100 * MS);
    }

    #[test]
    fn a_lease_given_back_fades_to_the_generator_without_a_jump() {
        let mut a = Arbiter::default();
        let grant = a.request(7, 0, &generated(0, 3e-3));
        let o = operator(MS, 5e-3, grant);
        let before = a.choose(MS, &generated(MS, 3e-3), Some(&o));
        a.request(0, 2 * MS, &generated(2 * MS, 3e-3));
        let mut last = before.chi_ref_m[0];
        for k in 2..1600u64 {
            let r = a.choose(k * MS, &generated(k * MS, 3e-3), None);
            assert!((r.chi_ref_m[0] - last).abs() < 5e-6, "a jump at {k} ms");
            last = r.chi_ref_m[0];
        }
        assert_eq!(last, 3e-3);
    }
}
