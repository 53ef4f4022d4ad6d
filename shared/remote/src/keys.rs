//! The zenoh key expressions of one system: everything under
//! `capstan/<system>/`, telemetry apart from commands so that access
//! control can tell them apart by key alone.

/// A system name [`Keys::new`] refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("system name {0:?}: expected 1-32 characters of a-z, 0-9, '-', '_'")]
pub struct SystemNameError(pub String);

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    root: String,
}

impl Keys {
    /// The keys of the system `name` (no wildcards or separators: a name
    /// must not reach into another system's keys).
    pub fn new(name: &str) -> Result<Self, SystemNameError> {
        let ok = (1..=32).contains(&name.len())
            && name
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'_');
        if !ok {
            return Err(SystemNameError(name.into()));
        }
        Ok(Self {
            root: format!("capstan/{name}"),
        })
    }

    /// A topic's telemetry key: `capstan/motor/state` goes out as
    /// `capstan/<system>/telemetry/motor/state`.
    pub fn telemetry(&self, topic: &str) -> String {
        let short = topic.strip_prefix("capstan/").unwrap_or(topic);
        format!("{}/telemetry/{short}", self.root)
    }

    /// The topic a telemetry key carries, if it is one of this system's.
    pub fn topic_of(&self, key: &str) -> Option<String> {
        let short = key.strip_prefix(&format!("{}/telemetry/", self.root))?;
        Some(format!("capstan/{short}"))
    }

    /// Every key a monitor may read.
    pub fn telemetry_all(&self) -> String {
        format!("{}/telemetry/**", self.root)
    }

    /// The gateway's own counters, published as telemetry.
    pub fn gateway_status(&self) -> String {
        self.telemetry("gateway/status")
    }

    /// Queried for what `capstan status` prints.
    pub fn status(&self) -> String {
        format!("{}/status", self.root)
    }

    /// Everything only a console may write.
    pub fn commands_all(&self) -> String {
        format!("{}/cmd/**", self.root)
    }

    /// The console's master device, as snapshots.
    pub fn input(&self) -> String {
        format!("{}/cmd/input", self.root)
    }

    /// Queried with an operator command (teleop enable, a switch).
    pub fn command(&self) -> String {
        format!("{}/cmd/request", self.root)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_go_out_under_the_system_and_come_back() {
        let k = Keys::new("theatre-2").unwrap();
        let key = k.telemetry("capstan/motor/state");
        assert_eq!(key, "capstan/theatre-2/telemetry/motor/state");
        assert_eq!(k.topic_of(&key).as_deref(), Some("capstan/motor/state"));
        assert_eq!(k.topic_of("capstan/other/telemetry/motor/state"), None);
        assert!(k.input().starts_with("capstan/theatre-2/cmd/"));
        assert!(k.command().starts_with("capstan/theatre-2/cmd/"));
    }

    #[test]
    fn names_that_reach_into_other_keys_are_refused() {
        for bad in ["", "a/b", "*", "**", "sim$", "Upper", &"x".repeat(33)] {
            let e = Keys::new(bad).unwrap_err();
            assert!(e.to_string().contains("system name"), "{bad}: {e}");
        }
    }
}
