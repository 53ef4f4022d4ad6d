//! Operator commands in: a console's query on the command key, stamped by
//! its sender, passed to the process that answers it locally (teleop,
//! the controller) only while fresh, and that process's own reply sent
//! back.

use crate::counters::Counters;
use anyhow::Result;
use remote::message::{Command, Reply, Request};
use remote::Freshness;
use std::time::Duration;

pub fn spawn(
    domain: node::Domain,
    session: &zlink::zenoh::Session,
    config: &remote::GatewayConfig,
    counters: Counters,
) -> Result<()> {
    let freshness = Freshness::from_ms(config.input.max_age_ms);
    let within = Duration::from_millis(config.input.answer_within_ms);
    let key = config.keys().command();
    crate::queries::answer("commands", domain, session, key, move |node, bytes| {
        answer(node, bytes, freshness, within, &counters).encode()
    })
}

fn answer(
    node: &node::IpcNode,
    bytes: &[u8],
    freshness: Freshness,
    within: Duration,
    counters: &Counters,
) -> Reply {
    let command = match Command::decode(bytes) {
        Ok(c) => c,
        Err(e) => {
            counters.count(&counters.commands_invalid);
            return Reply::Refused(e.to_string());
        }
    };
    if let Err(e) = freshness.check(command.sent_unix_ns, remote::unix_now_ns()) {
        counters.count(&counters.commands_stale);
        tracing::warn!("command {:?} not passed on: {e}", command.request);
        return Reply::Refused(format!("the gateway did not pass it on: {e}"));
    }
    let answered = match command.request {
        Request::Teleop(c) => ask(node, msgs::service::TELEOP_COMMAND, c, within, "teleop")
            .map(|r| r.map(Reply::Teleop)),
        Request::Switch(s) => ask(
            node,
            msgs::service::CONTROLLER_SWITCH,
            s,
            within,
            "the controller",
        )
        .map(|r| r.map(Reply::Switch)),
    };
    match answered {
        Ok(Some(reply)) => {
            counters.count(&counters.commands_answered);
            reply
        }
        Ok(None) => {
            counters.count(&counters.commands_unanswered);
            Reply::Refused(format!(
                "no answer within {} ms: is it running?",
                within.as_millis()
            ))
        }
        Err(e) => {
            counters.count(&counters.commands_unanswered);
            Reply::Refused(e)
        }
    }
}

fn ask<Req, Resp>(
    node: &node::IpcNode,
    service: msgs::RequestResponse<Req, Resp>,
    request: Req,
    within: Duration,
    who: &str,
) -> Result<Option<Resp>, String>
where
    Req: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Copy,
    Resp: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Copy,
{
    let client = msgs::client(node, service).map_err(|e| format!("{who}: {e}"))?;
    node::ask(&client, request, within).map_err(|e| format!("asking {who}: {e}"))
}
