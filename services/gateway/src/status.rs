//! `capstan status --remote`: the gateway builds the report where the
//! system runs, as the CLI does on the SBC, and sends it back as JSON.

use anyhow::{Context, Result};
use zlink::zenoh::Wait;

pub fn spawn(domain: node::Domain, session: zlink::zenoh::Session, key: String) -> Result<()> {
    let queryable = session
        .declare_queryable(key.clone())
        .wait()
        .map_err(|e| anyhow::anyhow!("answering {key}: {e}"))?;
    std::thread::Builder::new()
        .name("status".into())
        .spawn(move || {
            let node = match node::open_node(&domain, "capstan-gateway-status") {
                Ok(n) => n,
                Err(e) => return tracing::error!("status: {e}"),
            };
            while let Ok(query) = queryable.recv() {
                let body = match tap::status::report(&node, &domain.to_string()) {
                    Ok(report) => serde_json::to_vec(&report).unwrap_or_default(),
                    Err(e) => serde_json::to_vec(&serde_json::json!({ "error": e.to_string() }))
                        .unwrap_or_default(),
                };
                if let Err(e) = query.reply(query.key_expr().clone(), body).wait() {
                    tracing::warn!("status: replying: {e}");
                }
            }
        })
        .context("starting the status thread")?;
    Ok(())
}
