//! What `capstan status` reports of a running system, built where the
//! system runs (by the CLI on the SBC, or the gateway for a remote one)
//! and printed the same way anywhere.

use crate::{Open, TapError};
use iceoryx2::node::{Node, NodeState, NodeView};
use iceoryx2::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
pub struct NodeReport {
    #[serde(skip)]
    id: Option<iceoryx2::identifiers::UniqueNodeId>,
    pub name: String,
    /// "alive", "dead" (crashed; its resources await clean-up) or "absent".
    pub state: String,
    pub pid: Option<u32>,
}

#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
pub struct TopicReport {
    pub topic: String,
    pub type_name: Option<String>,
    /// Publishers connected now; `None`: nobody created the topic.
    pub publishers: Option<usize>,
    pub rate_hz: f64,
    /// Since the newest sample was taken (CLOCK_MONOTONIC), ms.
    pub last_sample_age_ms: Option<f64>,
    /// The nodes publishing and subscribing now, by name (what the
    /// system graph, `msgs::graph`, says they should be).
    pub publisher_nodes: Vec<String>,
    pub subscriber_nodes: Vec<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
pub struct StatusReport {
    pub domain: String,
    pub nodes: Vec<NodeReport>,
    pub topics: Vec<TopicReport>,
}

/// How long `status` listens to each topic to measure its rate.
const LISTEN: Duration = Duration::from_millis(500);

/// The report `capstan status` prints: every node of `own`'s domain (the
/// graph's processes absent among them), each topic's rate over half a
/// second, and its last sample's age.
pub fn report(own: &Node<ipc::Service>, domain: &str) -> Result<StatusReport, TapError> {
    let topics = topics(own, &listed(own)?)?;
    Ok(StatusReport {
        domain: domain.to_string(),
        nodes: nodes(own)?,
        topics,
    })
}

/// The Capstan services alive in `own`'s domain, by name.
pub fn alive_services(own: &Node<ipc::Service>) -> Result<Vec<String>, TapError> {
    let alive = nodes(own)?
        .into_iter()
        .filter(|n| n.state == "alive" && msgs::graph::process(&n.name).is_some());
    Ok(alive.map(|n| n.name).collect())
}

/// Every node of `own`'s domain, the CLI's own among them.
fn listed(own: &Node<ipc::Service>) -> Result<Vec<NodeReport>, TapError> {
    let mut found = vec![];
    Node::<ipc::Service>::list(own.config(), |state| {
        let (alive, details) = match &state {
            NodeState::Alive(v) => (Some(true), v.details().clone()),
            NodeState::Dead(v) => (Some(false), v.details().clone()),
            _ => (None, None),
        };
        if let (Some(alive), Some(d)) = (alive, details) {
            found.push(NodeReport {
                id: Some(*state_id(&state)),
                name: d.name().as_str().to_string(),
                state: if alive { "alive" } else { "dead" }.into(),
                pid: Some(d.process_id().value() as u32),
            });
        }
        CallbackProgression::Continue
    })
    .map_err(|e| TapError::Nodes(format!("{e:?}")))?;
    Ok(found)
}

fn nodes(own: &Node<ipc::Service>) -> Result<Vec<NodeReport>, TapError> {
    let mut found = listed(own)?;
    found.retain(|n| !n.name.starts_with("capstan-"));
    for name in msgs::graph::process_names() {
        if !found.iter().any(|n| n.name == name) {
            found.push(NodeReport {
                id: None,
                name: name.into(),
                state: "absent".into(),
                pid: None,
            });
        }
    }
    found.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(found)
}

fn state_id(state: &NodeState<ipc::Service>) -> &iceoryx2::identifiers::UniqueNodeId {
    match state {
        NodeState::Alive(v) => v.id(),
        NodeState::Dead(v) => v.id(),
        NodeState::Inaccessible(id) | NodeState::Undefined(id) => id,
    }
}

/// The names of the nodes among `nodes` with the ids `ids`, sorted.
fn names(ids: &[iceoryx2::identifiers::UniqueNodeId], nodes: &[NodeReport]) -> Vec<String> {
    let mut names: Vec<String> = ids
        .iter()
        .map(|id| {
            nodes
                .iter()
                .find(|n| n.id.as_ref() == Some(id))
                .map_or_else(|| format!("node {id}"), |n| n.name.clone())
        })
        .collect();
    names.sort();
    names.dedup();
    names
}

fn topics(node: &Node<ipc::Service>, nodes: &[NodeReport]) -> Result<Vec<TopicReport>, TapError> {
    let mut taps: Vec<_> = msgs::service::TOPICS
        .iter()
        .map(|t| (*t, crate::open(node, t, Open::Existing).ok()))
        .collect();
    let mut counts = vec![0u64; taps.len()];
    let mut newest = vec![None::<u64>; taps.len()];
    let start = Instant::now();
    while start.elapsed() < LISTEN {
        for ((_, t), (count, newest)) in taps.iter_mut().zip(counts.iter_mut().zip(&mut newest)) {
            if let Some(t) = t {
                // Counted, not serialised: a report listens to every 1 kHz topic.
                t.take(&mut |header, _| {
                    *count += 1;
                    *newest = Some(newest.unwrap_or(0).max(header.sample_time_ns));
                })?;
            }
        }
        if !node::keep_running(node, Duration::from_millis(2)) {
            break;
        }
    }
    let listened_s = start.elapsed().as_secs_f64();
    let now = node::monotonic_ns();
    Ok(taps
        .iter()
        .zip(counts.iter().zip(&newest))
        .map(|((topic, t), (count, newest))| TopicReport {
            topic: topic.to_string(),
            type_name: t.as_ref().map(|t| t.type_name().to_string()),
            publishers: t.as_ref().map(|t| t.publishers()),
            // History of one sample arrives at once: do not count it as rate.
            rate_hz: count.saturating_sub(1) as f64 / listened_s,
            last_sample_age_ms: newest.map(|n| now.saturating_sub(n) as f64 * 1e-6),
            publisher_nodes: t
                .as_ref()
                .map_or_else(Vec::new, |t| names(&t.port_nodes().publishers, nodes)),
            subscriber_nodes: t
                .as_ref()
                .map_or_else(Vec::new, |t| names(&t.port_nodes().subscribers, nodes)),
        })
        .collect())
}

pub fn table(r: &StatusReport) -> String {
    let mut out = format!("domain {}\n", r.domain);
    for n in &r.nodes {
        let pid = n.pid.map_or(String::new(), |p| format!(" (pid {p})"));
        out.push_str(&format!("  {:<12} {}{pid}\n", n.name, n.state));
    }
    for t in &r.topics {
        let line = match (t.publishers, t.last_sample_age_ms) {
            (None, _) => "absent".to_string(),
            (Some(p), None) => format!("{p} publisher(s), no samples"),
            (Some(p), Some(age)) => format!(
                "{p} publisher(s), {:.0} Hz, last sample {age:.1} ms ago",
                t.rate_hz
            ),
        };
        out.push_str(&format!("  {:<28} {line}\n", t.topic));
    }
    out
}
