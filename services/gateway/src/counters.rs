//! What the gateway did, counted, and published once a second as its own
//! telemetry (`capstan/<system>/telemetry/gateway/status`): what went out
//! per topic and what was lost before it, the input applied and dropped,
//! the commands answered, and the peers refused.

use crate::refusals::{Refusals, Refused};
use crate::telemetry::Lane;
use anyhow::Result;
use serde_json::json;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::Arc;
use zlink::zenoh::Wait;

const EVERY_NS: u64 = 1_000_000_000;

#[derive(Debug, Default)]
pub struct Inner {
    pub input_applied: AtomicU64,
    pub input_stale: AtomicU64,
    pub input_out_of_order: AtomicU64,
    pub input_invalid: AtomicU64,
    /// The oldest input applied, by its sender's stamp (ns).
    pub input_max_age_ns: AtomicU64,
    pub plugs: AtomicU64,
    pub unplugs: AtomicU64,
    pub device_errors: AtomicU64,
    pub commands_answered: AtomicU64,
    pub commands_stale: AtomicU64,
    pub commands_unanswered: AtomicU64,
    pub commands_invalid: AtomicU64,
}

#[derive(Debug, Clone, Default)]
pub struct Counters(Arc<Inner>);

impl std::ops::Deref for Counters {
    type Target = Inner;
    fn deref(&self) -> &Inner {
        &self.0
    }
}

impl Counters {
    /// Adds one to `c`; returns the new count.
    pub fn count(&self, c: &AtomicU64) -> u64 {
        c.fetch_add(1, Relaxed) + 1
    }

    pub fn applied(&self, age_ns: u64) {
        self.input_applied.fetch_add(1, Relaxed);
        self.input_max_age_ns.fetch_max(age_ns, Relaxed);
    }
}

pub struct Report {
    publisher: zlink::zenoh::pubsub::Publisher<'static>,
    counters: Counters,
    refusals: Refusals,
    last_refused: Refused,
    next_ns: u64,
}

impl Report {
    pub fn open(
        session: &zlink::zenoh::Session,
        keys: &remote::Keys,
        counters: Counters,
        refusals: Refusals,
    ) -> Result<Self> {
        let key = keys.gateway_status();
        let publisher = session
            .declare_publisher(key.clone())
            .wait()
            .map_err(|e| anyhow::anyhow!("publishing {key}: {e}"))?;
        Ok(Self {
            publisher,
            counters,
            refusals,
            last_refused: Refused::default(),
            next_ns: 0,
        })
    }

    /// Publishes the counts when a second has passed, and logs refusals.
    pub fn pass(&mut self, now_ns: u64, lanes: &[Lane]) {
        if now_ns < self.next_ns {
            return;
        }
        self.next_ns = now_ns + EVERY_NS;
        for line in self.refusals.take_log() {
            tracing::warn!("{line}");
        }
        let refused = self.refusals.refused();
        if refused.commands > self.last_refused.commands {
            tracing::warn!(
                "access control denied {} command message(s) from {} peer(s) without a console certificate",
                refused.commands - self.last_refused.commands,
                refused.peers
            );
        }
        self.last_refused = refused;
        let c = &self.counters;
        let get = |a: &AtomicU64| a.load(Relaxed);
        let telemetry: serde_json::Map<String, serde_json::Value> = lanes
            .iter()
            .map(|l| (l.short().to_string(), l.counts()))
            .collect();
        let report = json!({
            "sample_time_ns": now_ns,
            "telemetry": telemetry,
            "input": {
                "applied": get(&c.input_applied),
                "stale": get(&c.input_stale),
                "out_of_order": get(&c.input_out_of_order),
                "invalid": get(&c.input_invalid),
                "max_applied_age_ns": get(&c.input_max_age_ns),
                "plugs": get(&c.plugs),
                "unplugs": get(&c.unplugs),
                "device_errors": get(&c.device_errors),
            },
            "commands": {
                "answered": get(&c.commands_answered),
                "stale": get(&c.commands_stale),
                "unanswered": get(&c.commands_unanswered),
                "invalid": get(&c.commands_invalid),
            },
            "refused": refused,
        });
        if let Err(e) = self.publisher.put(report.to_string()).wait() {
            tracing::warn!("publishing the gateway's status: {e}");
        }
    }
}
