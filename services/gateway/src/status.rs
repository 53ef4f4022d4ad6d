//! `capstan status --remote`: the gateway builds the report where the
//! system runs, as the CLI does on the SBC, and sends it back as JSON.

use anyhow::Result;

pub fn spawn(domain: node::Domain, session: &zlink::zenoh::Session, key: String) -> Result<()> {
    let name = domain.to_string();
    crate::queries::answer("status", domain, session, key, move |node, _| {
        let body = match tap::status::report(node, &name) {
            Ok(report) => serde_json::to_value(&report),
            Err(e) => Ok(serde_json::json!({ "error": e.to_string() })),
        };
        body.map(|b| b.to_string().into_bytes()).unwrap_or_default()
    })
}
