//! A query key answered on a thread of its own, with an iceoryx2 node of
//! its own (a query may wait on a process's reply, or listen half a second
//! for `status`, without holding telemetry back).

use anyhow::{Context, Result};
use zlink::zenoh::Wait;

/// Answers every query on `key` with what `respond` makes of its payload.
pub fn answer(
    what: &'static str,
    domain: node::Domain,
    session: &zlink::zenoh::Session,
    key: String,
    mut respond: impl FnMut(&node::IpcNode, &[u8]) -> Vec<u8> + Send + 'static,
) -> Result<()> {
    let queryable = session
        .declare_queryable(key.clone())
        .wait()
        .map_err(|e| anyhow::anyhow!("answering {key}: {e}"))?;
    std::thread::Builder::new()
        .name(what.into())
        .spawn(move || {
            let node = match node::open_node(&domain, &format!("capstan-gateway-{what}")) {
                Ok(n) => n,
                Err(e) => return tracing::error!("{what}: {e}"),
            };
            while let Ok(query) = queryable.recv() {
                let payload = query
                    .payload()
                    .map(|p| p.to_bytes().to_vec())
                    .unwrap_or_default();
                let body = respond(&node, &payload);
                if let Err(e) = query.reply(query.key_expr().clone(), body).wait() {
                    tracing::warn!("{what}: replying: {e}");
                }
            }
        })
        .with_context(|| format!("starting the {what} thread"))?;
    Ok(())
}
