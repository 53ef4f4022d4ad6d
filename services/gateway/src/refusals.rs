//! Peers refused below the gateway's own code: a TLS handshake that
//! failed (no certificate, one of another CA) and messages the access
//! control dropped. zenoh logs both below `info`; this layer counts them
//! from those events and keeps their text for the gateway to log.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};
use tracing::field::{Field, Visit};
use tracing_subscriber::filter::Targets;
use tracing_subscriber::layer::{Context, Layer};

const TLS_TARGET: &str = "zenoh_link_tls";
const ACL_TARGET: &str = "zenoh::net::routing::interceptor::access_control";
/// Refusals kept for the log between two reports.
const KEPT: usize = 32;

#[derive(Debug, Default)]
struct Seen {
    tls_refused: u64,
    /// Per peer (zid): command-key messages denied, and whether any was
    /// allowed (a console is asked under each subject it matches, and one
    /// of them allows it).
    commanders: HashMap<String, (u64, bool)>,
    to_log: VecDeque<String>,
}

/// What was refused so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Refused {
    /// TLS handshakes that failed.
    pub tls: u64,
    /// Command messages dropped by the access control.
    pub commands: u64,
    /// Peers whose every command was dropped.
    pub peers: u64,
}

#[derive(Debug, Clone, Default)]
pub struct Refusals(Arc<Mutex<Seen>>);

impl Refusals {
    /// The tracing layer that feeds these counts.
    pub fn layer<S>(&self) -> impl Layer<S> + Send + Sync
    where
        S: tracing::Subscriber + for<'a> tracing_subscriber::registry::LookupSpan<'a>,
    {
        let targets = Targets::new()
            .with_target(TLS_TARGET, tracing::Level::WARN)
            .with_target(ACL_TARGET, tracing::Level::TRACE);
        Counting(self.clone()).with_filter(targets)
    }

    pub fn refused(&self) -> Refused {
        let seen = self.0.lock().unwrap_or_else(|p| p.into_inner());
        let refused: Vec<u64> = seen
            .commanders
            .values()
            .filter(|(_, allowed)| !allowed)
            .map(|(denied, _)| *denied)
            .collect();
        Refused {
            tls: seen.tls_refused,
            commands: refused.iter().sum(),
            peers: refused.len() as u64,
        }
    }

    /// The failed handshakes seen since the last call, as log lines (the
    /// report logs denied commanders from the counts).
    pub fn take_log(&self) -> Vec<String> {
        let mut seen = self.0.lock().unwrap_or_else(|p| p.into_inner());
        seen.to_log.drain(..).collect()
    }

    fn observe(&self, target: &str, message: &str) {
        let mut seen = self.0.lock().unwrap_or_else(|p| p.into_inner());
        let keep = |seen: &mut Seen, line: String| {
            if seen.to_log.len() < KEPT {
                seen.to_log.push_back(line);
            }
        };
        if target.starts_with(TLS_TARGET) {
            // A failed handshake ends zenoh's accept with this hint
            // appended, whatever the cause.
            let Some(why) = message.strip_suffix(". Hint: increase the system open file limit.")
            else {
                return;
            };
            if why.contains("Too many open files") {
                return;
            }
            seen.tls_refused += 1;
            keep(
                &mut seen,
                format!("refused a peer: TLS handshake failed: {why}"),
            );
        } else if target.starts_with(ACL_TARGET) && message.contains("/cmd/") {
            let denied = message.contains(" is unauthorized to ");
            if !denied && !message.contains(" is authorized to ") {
                return;
            }
            let zid = message
                .trim_start_matches("Using cached result: ")
                .split(' ')
                .next()
                .unwrap_or_default()
                .to_string();
            let entry = seen.commanders.entry(zid).or_default();
            if denied {
                entry.0 += 1;
            } else {
                entry.1 = true;
            }
        }
    }
}

struct Counting(Refusals);

impl<S: tracing::Subscriber> Layer<S> for Counting {
    fn on_event(&self, event: &tracing::Event<'_>, _: Context<'_, S>) {
        struct Message(String);
        impl Visit for Message {
            fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
                if field.name() == "message" {
                    self.0 = format!("{value:?}");
                }
            }
        }
        let mut m = Message(String::new());
        event.record(&mut m);
        self.0.observe(event.metadata().target(), &m.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_handshakes_and_denied_commanders_are_counted() {
        let r = Refusals::default();
        r.observe(
            "zenoh_link_tls::unicast",
            "peer sent no certificates. Hint: increase the system open file limit.",
        );
        r.observe(
            "zenoh_link_tls::unicast",
            "Too many open files. Hint: increase the system open file limit.",
        );
        r.observe(
            ACL_TARGET,
            "ab12 on subject is unauthorized to put on capstan/sim/cmd/input",
        );
        r.observe(
            ACL_TARGET,
            "Using cached result: ab12 is unauthorized to put on capstan/sim/cmd/input",
        );
        // A console: denied under one subject, allowed under the other.
        r.observe(
            ACL_TARGET,
            "cd34 on a is unauthorized to put on capstan/sim/cmd/input",
        );
        r.observe(
            ACL_TARGET,
            "cd34 on b is authorized to put on capstan/sim/cmd/input",
        );
        // Telemetry is not a command.
        r.observe(
            ACL_TARGET,
            "ef56 on a is unauthorized to put on capstan/sim/telemetry/x",
        );
        assert_eq!(
            r.refused(),
            Refused {
                tls: 1,
                commands: 2,
                peers: 1
            }
        );
        assert_eq!(r.take_log().len(), 1);
        assert!(r.take_log().is_empty());
    }
}
