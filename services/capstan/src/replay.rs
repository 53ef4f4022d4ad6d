//! `capstan replay`: publishes a log's samples again, at the pace they were
//! logged, in a domain of their own, so what watches a live system
//! (`capstan echo`, `status`, `report` through a logger, a viewer) can be
//! pointed at a recorded session. Every CLOCK_MONOTONIC stamp is moved by
//! one offset, so the first message reads as sampled now and run epochs
//! stay consistent with the samples; at `--speed 1` ages read as they did
//! live. It refuses a domain where a service runs besides a logger: recorded
//! `motor/state` next to a live `motor-io` would feed a controller that
//! commands motors.

use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

/// Fastest replay: beyond it the sleeps between messages are below the
/// scheduler's resolution and the pace is not kept anyway.
const MAX_SPEED: f64 = 100.0;

/// When each message is due, and the one clock offset of all stamps.
#[derive(Debug, Clone, Copy)]
struct Pace {
    first_stamp_ns: u64,
    start: Instant,
    speed: f64,
    shift_ns: i64,
}

impl Pace {
    /// The log's first stamp maps to `now_ns` on this boot's clock.
    fn starting(first_stamp_ns: u64, now_ns: u64, speed: f64) -> Self {
        Self {
            first_stamp_ns,
            start: Instant::now(),
            speed,
            shift_ns: now_ns as i64 - first_stamp_ns as i64,
        }
    }

    /// A message stamped `stamp_ns` is due this long after the start (at
    /// once if it was logged before the first).
    fn due_after(&self, stamp_ns: u64) -> Duration {
        let logged_ns = stamp_ns.saturating_sub(self.first_stamp_ns);
        Duration::from_secs_f64(logged_ns as f64 * 1e-9 / self.speed)
    }
}

/// Per topic: messages sent, and those not, with the first reason.
#[derive(Debug, Default)]
struct Tally {
    sent: u64,
    failed: u64,
    first_error: Option<String>,
}

impl Tally {
    fn fail(&mut self, why: impl FnOnce() -> String) {
        self.failed += 1;
        self.first_error.get_or_insert_with(why);
    }
}

/// One topic of the log: its sink (or why none opened) and its tally.
struct Topic {
    sink: Result<Box<dyn tap::Sink>, String>,
    tally: Tally,
}

impl Topic {
    fn send(&mut self, json: &[u8], shift_ns: i64) {
        match &mut self.sink {
            Ok(sink) => match sink.send_json(json, shift_ns) {
                Ok(()) => self.tally.sent += 1,
                Err(e) => self.tally.fail(|| e.to_string()),
            },
            Err(why) => self.tally.fail(|| why.clone()),
        }
    }
}

pub fn replay(log: &Path, domain: &node::Domain, speed: f64, topics: &[String]) -> Result<()> {
    if !(speed.is_finite() && speed > 0.0 && speed <= MAX_SPEED) {
        bail!("--speed {speed}: expected above 0 and at most {MAX_SPEED} (1 is as logged)");
    }
    let node = node::open_node(domain, "capstan-replay")?;
    let live = tap::status::alive_services(&node)?;
    if let Some(s) = live.iter().find(|s| s.as_str() != "logger") {
        bail!(
            "domain {domain}: {s} is running there; a replay beside live services would feed them recorded samples: replay into a domain of its own (--domain)"
        );
    }
    let wanted = wanted_topics(topics)?;
    let bytes = std::fs::read(log).with_context(|| format!("reading {}", log.display()))?;
    eprintln!(
        "replaying {} into domain {domain} at {speed}x",
        log.display()
    );
    let mut replayer = Replayer {
        node: &node,
        wanted,
        speed,
        pace: None,
        topics: BTreeMap::new(),
        stopped: false,
    };
    let complete = mcap_log::visit(&bytes, |m| replayer.message(m))
        .map_err(|e| anyhow::anyhow!("{}: not a readable MCAP log: {e}", log.display()))?;
    let tallies = replayer.topics.iter().map(|(k, t)| (k.as_str(), &t.tally));
    print!("{}", summary(tallies, complete, replayer.stopped));
    Ok(())
}

/// The replay under way: a sink per topic, opened at its first message.
struct Replayer<'a> {
    node: &'a iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
    /// `None`: every topic.
    wanted: Option<Vec<&'static str>>,
    speed: f64,
    /// Set at the first message replayed.
    pace: Option<Pace>,
    /// Each topic met so far, its sink opened at its first message.
    topics: BTreeMap<String, Topic>,
    /// Ctrl-C or SIGTERM arrived.
    stopped: bool,
}

impl Replayer<'_> {
    /// Waits until `m` is due, then publishes it.
    fn message(&mut self, m: mcap_log::LoggedRef<'_>) {
        if self.stopped || self.wanted.as_ref().is_some_and(|w| !w.contains(&m.topic)) {
            return;
        }
        let speed = self.speed;
        let pace = *self
            .pace
            .get_or_insert_with(|| Pace::starting(m.publish_time_ns, node::monotonic_ns(), speed));
        let wait = (pace.start + pace.due_after(m.publish_time_ns))
            .saturating_duration_since(Instant::now());
        if !wait.is_zero() && !node::keep_running(self.node, wait) {
            self.stopped = true;
            return;
        }
        if !self.topics.contains_key(m.topic) {
            let sink = tap::sink(self.node, m.topic).map_err(|e| e.to_string());
            let tally = Tally::default();
            self.topics
                .insert(m.topic.to_owned(), Topic { sink, tally });
        }
        if let Some(topic) = self.topics.get_mut(m.topic) {
            topic.send(m.json, pace.shift_ns);
        }
    }
}

/// The topics named by `--topic` (all the log holds when none is),
/// checked by name before anything is read.
fn wanted_topics(topics: &[String]) -> Result<Option<Vec<&'static str>>> {
    if topics.is_empty() {
        return Ok(None);
    }
    let names = topics.iter().map(|t| tap::topic_name(t));
    Ok(Some(names.collect::<Result<_, _>>()?))
}

/// A line per topic: messages sent, those not and why.
fn summary<'a>(
    tallies: impl IntoIterator<Item = (&'a str, &'a Tally)>,
    complete: bool,
    stopped: bool,
) -> String {
    let mut out = String::new();
    for (topic, t) in tallies {
        out.push_str(&format!("{topic}: {} sent", t.sent));
        if t.failed > 0 {
            let why = t.first_error.as_deref().unwrap_or("?");
            out.push_str(&format!(", {} not ({why})", t.failed));
        }
        out.push('\n');
    }
    if !complete {
        out.push_str("the log was cut short: replayed up to its last whole chunk\n");
    }
    if stopped {
        out.push_str("stopped before the log's end\n");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_due_at_their_logged_spacing_over_the_speed() {
        let pace = Pace::starting(1_000_000_000, 5_000_000_000, 2.0);
        assert_eq!(pace.shift_ns, 4_000_000_000);
        assert_eq!(pace.due_after(1_000_000_000), Duration::ZERO);
        assert_eq!(pace.due_after(3_000_000_000), Duration::from_secs(1));
        assert_eq!(
            pace.due_after(999_000_000),
            Duration::ZERO,
            "logged before the first"
        );
    }

    #[test]
    fn a_log_from_later_on_another_boot_moves_back() {
        let pace = Pace::starting(9_000_000_000, 2_000_000_000, 1.0);
        assert_eq!(pace.shift_ns, -7_000_000_000);
    }

    #[test]
    fn the_summary_names_what_was_not_sent_and_why() {
        let tally = Tally {
            sent: 10,
            failed: 2,
            first_error: Some("not a message of its type".into()),
        };
        let text = summary([("capstan/ads/shape", &tally)], false, false);
        assert!(
            text.contains("capstan/ads/shape: 10 sent, 2 not (not a message of its type)"),
            "{text}"
        );
        assert!(text.contains("cut short"), "{text}");
    }
}
