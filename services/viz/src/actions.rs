//! The operator's actions as Foxglove services: switch the scheme, and
//! enable or disable teleoperation. Each call goes, as `capstan switch`
//! and `capstan teleop` do, to the process that decides it
//! (`controller/switch`, `teleop/command`), so the checks are that
//! process's own; its answer goes back in the words the CLI prints. Calls
//! wait in a short queue for a thread with an iceoryx2 node of its own:
//! the server's tasks never block on the system.

use foxglove::websocket::service::{Handler, Request, Responder, Service, ServiceSchema};
use foxglove::Schema;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::Duration;

pub const SWITCH_SCHEME: &str = "/capstan/switch_scheme";
pub const TELEOP: &str = "/capstan/teleop";

/// Calls waiting for the system; more are refused, not queued.
const QUEUE: usize = 4;
/// As long as the CLI waits for an answer.
const ANSWER_WITHIN: Duration = Duration::from_secs(2);

/// `/capstan/switch_scheme` request.
#[derive(Debug, Clone, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SwitchScheme {
    /// feedback, feedforward, adaptive or mixed.
    pub scheme: Option<String>,
    /// The instance that takes the lease (omit: whichever holds it).
    pub instance: Option<String>,
}

/// `/capstan/teleop` request.
#[derive(Debug, Clone, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TeleopAction {
    /// enable, disable or status.
    pub action: String,
}

/// Every service's response.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
pub struct Outcome {
    pub accepted: bool,
    /// What the CLI would print.
    pub message: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Switch,
    Teleop,
}

struct Call {
    kind: Kind,
    payload: Vec<u8>,
    responder: Responder,
}

#[derive(Clone)]
struct Queue {
    kind: Kind,
    calls: SyncSender<Call>,
    refused: Arc<AtomicU64>,
}

impl Handler for Queue {
    fn call(&self, request: Request, responder: Responder) {
        let call = Call {
            kind: self.kind,
            payload: request.payload().to_vec(),
            responder,
        };
        if let Err(TrySendError::Full(call) | TrySendError::Disconnected(call)) =
            self.calls.try_send(call)
        {
            self.refused.fetch_add(1, Ordering::Relaxed);
            call.responder
                .respond_err("busy: earlier calls are still waiting for the system".into());
        }
    }
}

/// The services, and the thread that answers them.
pub fn start(domain: node::Domain, refused: Arc<AtomicU64>) -> anyhow::Result<Vec<Service>> {
    let (calls, queue) = sync_channel(QUEUE);
    std::thread::Builder::new()
        .name("actions".into())
        .spawn(move || answer_all(&domain, &queue))?;
    let handler = |kind| Queue {
        kind,
        calls: calls.clone(),
        refused: refused.clone(),
    };
    Ok(vec![
        Service::builder(
            SWITCH_SCHEME,
            schema::<SwitchScheme>("capstan.viz.SwitchScheme"),
        )
        .handler(handler(Kind::Switch)),
        Service::builder(TELEOP, schema::<TeleopAction>("capstan.viz.TeleopAction"))
            .handler(handler(Kind::Teleop)),
    ])
}

fn schema<Req: JsonSchema>(name: &str) -> ServiceSchema {
    let json =
        |bytes: Vec<u8>, what: &str| Schema::new(format!("{name}{what}"), "jsonschema", bytes);
    ServiceSchema::new(name)
        .with_request("json", json(crate::views::schema_of::<Req>(), "Request"))
        .with_response(
            "json",
            json(crate::views::schema_of::<Outcome>(), "Response"),
        )
}

fn answer_all(domain: &node::Domain, queue: &Receiver<Call>) {
    let node = match node::open_node(domain, "viz-actions") {
        Ok(n) => n,
        Err(e) => return tracing::error!("operator services: {e}"),
    };
    while let Ok(call) = queue.recv() {
        let outcome = match call.kind {
            Kind::Switch => switch(&node, &call.payload),
            Kind::Teleop => teleop(&node, &call.payload),
        };
        let outcome = match outcome {
            Ok(message) => Outcome {
                accepted: true,
                message,
            },
            Err(message) => Outcome {
                accepted: false,
                message,
            },
        };
        tracing::info!(
            accepted = outcome.accepted,
            "operator service: {}",
            outcome.message
        );
        call.responder
            .respond_ok(serde_json::to_vec(&outcome).unwrap_or_default());
    }
}

fn parse<T: serde::de::DeserializeOwned>(payload: &[u8], what: &str) -> Result<T, String> {
    serde_json::from_slice(payload).map_err(|e| format!("{what}: not its request: {e}"))
}

fn switch(node: &node::IpcNode, payload: &[u8]) -> Result<String, String> {
    let asked: SwitchScheme = parse(payload, SWITCH_SCHEME)?;
    let scheme = asked
        .scheme
        .as_deref()
        .map(str::parse::<control::Scheme>)
        .transpose()
        .map_err(|e| e.to_string())?;
    let request = remote::operator::switch_request(scheme, asked.instance.as_deref())
        .map_err(|e| e.to_string())?;
    let who = asked
        .instance
        .as_deref()
        .map_or("the active controller".into(), |n| format!("instance {n}"));
    let reply = ask(node, msgs::service::CONTROLLER_SWITCH, request, &who)?;
    remote::operator::switch_outcome(reply, request, &who)?;
    let scheme = scheme.map_or(String::new(), |s| format!(" runs {s}"));
    let lease = if asked.instance.is_some() {
        " takes the lease"
    } else {
        ""
    };
    Ok(format!("{who}{lease}{scheme} from its next cycle"))
}

fn teleop(node: &node::IpcNode, payload: &[u8]) -> Result<String, String> {
    let asked: TeleopAction = parse(payload, TELEOP)?;
    let command = remote::operator::teleop_command(&asked.action).ok_or_else(|| {
        format!(
            "action {:?}: expected enable, disable or status",
            asked.action
        )
    })?;
    let reply = ask(node, msgs::service::TELEOP_COMMAND, command, "teleop")?;
    remote::operator::teleop_outcome(reply).map(String::from)
}

fn ask<Req, Resp>(
    node: &node::IpcNode,
    service: msgs::RequestResponse<Req, Resp>,
    request: Req,
    who: &str,
) -> Result<Resp, String>
where
    Req: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Copy,
    Resp: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Copy,
{
    let client = msgs::client(node, service).map_err(|e| format!("{who}: {e}"))?;
    node::ask(&client, request, ANSWER_WITHIN)
        .map_err(|e| format!("asking {who}: {e}"))?
        .ok_or_else(|| {
            format!(
                "{who} did not answer within {} s: is it running?",
                ANSWER_WITHIN.as_secs()
            )
        })
}
