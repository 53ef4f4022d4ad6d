//! The commands that look at a running system: `status` and `echo`.

use anyhow::{bail, Result};
use iceoryx2::node::{Node, NodeState, NodeView};
use iceoryx2::prelude::*;
use serde::Serialize;
use std::time::{Duration, Instant};
use tap::Open;

#[derive(Debug, Serialize)]
struct NodeReport {
    #[serde(skip)]
    id: Option<iceoryx2::identifiers::UniqueNodeId>,
    name: String,
    /// "alive", "dead" (crashed; its resources await clean-up) or "absent".
    state: &'static str,
    pid: Option<u32>,
}

#[derive(Debug, Serialize)]
struct TopicReport {
    topic: &'static str,
    type_name: Option<&'static str>,
    /// Publishers connected now; `None`: nobody created the topic.
    publishers: Option<usize>,
    rate_hz: f64,
    /// Since the newest sample was taken (CLOCK_MONOTONIC), ms.
    last_sample_age_ms: Option<f64>,
    /// The nodes publishing and subscribing now, by name (what the
    /// system graph, `msgs::graph`, says they should be).
    publisher_nodes: Vec<String>,
    subscriber_nodes: Vec<String>,
}

#[derive(Debug, Serialize)]
struct StatusReport {
    domain: String,
    nodes: Vec<NodeReport>,
    topics: Vec<TopicReport>,
}

/// How long `status` listens to each topic to measure its rate.
const LISTEN: Duration = Duration::from_millis(500);

pub fn status(domain: &node::Domain, json: bool) -> Result<()> {
    let node = node::open_node(domain, "capstan-status")?;
    let topics = topics(&node, &listed(&node)?)?;
    let nodes = nodes(&node)?;
    let report = StatusReport {
        domain: domain.to_string(),
        nodes,
        topics,
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", status_table(&report));
    }
    Ok(())
}

/// The Capstan services alive in `own`'s domain, by name.
pub(crate) fn alive_services(own: &Node<ipc::Service>) -> Result<Vec<String>> {
    let alive = nodes(own)?
        .into_iter()
        .filter(|n| n.state == "alive" && msgs::graph::process(&n.name).is_some());
    Ok(alive.map(|n| n.name).collect())
}

/// Every node of `own`'s domain, the CLI's own among them.
fn listed(own: &Node<ipc::Service>) -> Result<Vec<NodeReport>> {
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
                state: if alive { "alive" } else { "dead" },
                pid: Some(d.process_id().value() as u32),
            });
        }
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow::anyhow!("listing the nodes: {e:?}"))?;
    Ok(found)
}

fn nodes(own: &Node<ipc::Service>) -> Result<Vec<NodeReport>> {
    let mut found = listed(own)?;
    found.retain(|n| !n.name.starts_with("capstan-"));
    for name in msgs::graph::process_names() {
        if !found.iter().any(|n| n.name == name) {
            found.push(NodeReport {
                id: None,
                name: name.into(),
                state: "absent",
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

fn topics(node: &Node<ipc::Service>, nodes: &[NodeReport]) -> Result<Vec<TopicReport>> {
    let mut taps: Vec<_> = msgs::service::TOPICS
        .iter()
        .map(|t| (*t, tap::open(node, t, Open::Existing).ok()))
        .collect();
    let mut counts = vec![0u64; taps.len()];
    let mut newest = vec![None::<u64>; taps.len()];
    let start = Instant::now();
    while start.elapsed() < LISTEN {
        for ((_, t), (count, newest)) in taps.iter_mut().zip(counts.iter_mut().zip(&mut newest)) {
            if let Some(t) = t {
                t.drain(&mut |r| {
                    *count += 1;
                    *newest = Some(newest.unwrap_or(0).max(r.header.sample_time_ns));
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
            topic,
            type_name: t.as_ref().map(|t| t.type_name()),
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

fn status_table(r: &StatusReport) -> String {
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

/// `capstan echo`: a topic's samples as JSON lines.
pub fn echo(domain: &node::Domain, topic: &str, count: Option<u64>) -> Result<()> {
    let node = node::open_node(domain, "capstan-echo")?;
    let mut t = match tap::open(&node, topic, Open::Existing) {
        Ok(t) => t,
        Err(tap::TapError::UnknownTopic(_)) => bail!(tap::TapError::UnknownTopic(topic.into())),
        Err(e) => bail!("{e}: is a system running in domain {domain}?"),
    };
    let mut printed = 0u64;
    let mut stdout = std::io::stdout().lock();
    while node::keep_running(&node, Duration::from_millis(1)) {
        let mut result = Ok(());
        t.drain(&mut |r| {
            if count.is_some_and(|c| printed >= c) || result.is_err() {
                return;
            }
            use std::io::Write;
            result = stdout
                .write_all(r.json)
                .and_then(|_| stdout.write_all(b"\n"));
            printed += 1;
        })?;
        // A closed pipe (`| head`) ends the echo.
        if result.is_err() || count.is_some_and(|c| printed >= c) {
            break;
        }
    }
    Ok(())
}
