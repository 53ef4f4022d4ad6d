//! The commands that look at a running system: `status` and `echo`.

use anyhow::{bail, Result};
use std::time::Duration;
use tap::Open;

pub fn status(domain: &node::Domain, json: bool) -> Result<()> {
    let node = node::open_node(domain, "capstan-status")?;
    print_status(&tap::status::report(&node, &domain.to_string())?, json)
}

/// What `status` prints of `report`, wherever it was built.
pub fn print_status(report: &tap::status::StatusReport, json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(report)?);
    } else {
        print!("{}", tap::status::table(report));
    }
    Ok(())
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
