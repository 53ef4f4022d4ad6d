//! Telemetry out: each chosen topic read through a tap (its samples as
//! JSON), the newest sent at the topic's configured rate. Each message
//! carries a `remote::message::TelemetryStamp` as the zenoh attachment
//! (the send count on its key, so a receiver counts what the network
//! lost; the put's time); samples lost before the gateway are counted here
//! by their sequence numbers.

use anyhow::Result;
use remote::Decimator;
use serde_json::json;
use tap::{Open, SeqTracker, Tap};
use zlink::zenoh::Wait;

/// How often a topic nobody publishes yet is looked for again.
const RETRY_NS: u64 = 1_000_000_000;

pub struct Lane {
    topic: &'static str,
    tap: Option<Box<dyn Tap>>,
    retry_ns: u64,
    publisher: zlink::zenoh::pubsub::Publisher<'static>,
    decimator: Decimator,
    fresh: bool,
    seq: SeqTracker,
    sent: u64,
    put_errors: u64,
}

impl Lane {
    pub fn short(&self) -> &'static str {
        self.topic.trim_start_matches("capstan/")
    }

    pub fn counts(&self) -> serde_json::Value {
        json!({
            "received": self.seq.received(),
            "lost_before": self.seq.lost(),
            "sent": self.sent,
            "put_errors": self.put_errors,
        })
    }
}

pub struct Telemetry {
    lanes: Vec<Lane>,
}

impl Telemetry {
    pub fn open(
        node: &node::IpcNode,
        session: &zlink::zenoh::Session,
        config: &remote::GatewayConfig,
    ) -> Result<Self> {
        let keys = config.keys();
        let mut lanes = vec![];
        for (topic, hz) in config.telemetry_topics() {
            let key = keys.telemetry(topic);
            let publisher = zlink::telemetry_publisher(session, key)?;
            lanes.push(Lane {
                topic,
                tap: tap::open(node, topic, Open::OrCreate).ok(),
                retry_ns: 0,
                publisher,
                decimator: Decimator::new(hz),
                fresh: false,
                seq: SeqTracker::default(),
                sent: 0,
                put_errors: 0,
            });
        }
        Ok(Self { lanes })
    }

    pub fn lanes(&self) -> &[Lane] {
        &self.lanes
    }

    /// Takes what every topic has, and sends what is due; returns how
    /// many went out.
    pub fn pass(&mut self, node: &node::IpcNode, now_ns: u64) -> u64 {
        let mut sent = 0;
        for lane in &mut self.lanes {
            if lane.tap.is_none() && now_ns >= lane.retry_ns {
                lane.retry_ns = now_ns + RETRY_NS;
                lane.tap = tap::open(node, lane.topic, Open::OrCreate).ok();
            }
            let Some(t) = lane.tap.as_mut() else { continue };
            let seq = &mut lane.seq;
            let mut count = |header: msgs::Header, publisher| {
                seq.observe(publisher, header.seq);
            };
            match t.take(&mut count) {
                Ok(taken) => lane.fresh |= taken > 0,
                Err(e) => {
                    tracing::warn!("{e}: reopening the topic");
                    lane.tap = None;
                    continue;
                }
            }
            // Only the sample sent is turned into JSON, straight into the
            // buffer the put takes.
            let mut json = Vec::new();
            if lane.fresh && lane.decimator.due(now_ns) && t.newest_json(&mut json) {
                lane.fresh = false;
                lane.sent += 1;
                let stamp = remote::message::TelemetryStamp {
                    sent: lane.sent,
                    put_monotonic_ns: node::monotonic_ns(),
                };
                let put = lane
                    .publisher
                    .put(json)
                    .attachment(stamp.encode().to_vec())
                    .wait();
                match put {
                    Ok(()) => sent += 1,
                    Err(_) => lane.put_errors += 1,
                }
            }
        }
        sent
    }
}
