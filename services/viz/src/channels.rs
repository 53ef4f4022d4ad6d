//! The live view's channels: JSON with a JSON Schema each for plots and
//! state, Foxglove's own schemas for the 3D scene and the log. A message
//! is serialised only while a client subscribes to its channel.

use foxglove::messages::{Log, SceneUpdate};
use foxglove::{Channel, ChannelBuilder, PartialMetadata, RawChannel, Schema};
use schemars::JsonSchema;
use serde::Serialize;
use std::marker::PhantomData;
use std::sync::Arc;

/// Every channel's topic: the shipped layout names these.
pub mod topic {
    pub const TIP: &str = "/tip";
    pub const TENDONS: &str = "/tendons";
    pub const SHAPE: &str = "/shape";
    pub const CONTROLLER: &str = "/controller";
    pub const GUARD: &str = "/guard";
    pub const TELEOP: &str = "/teleop";
    pub const SERVICES: &str = "/services";
    pub const STATS: &str = "/viz/stats";
    pub const SCENE: &str = "/scene";
    pub const LOG: &str = "/log";
    /// What the shipped layout may name (its test checks).
    #[cfg(test)]
    pub const ALL: [&str; 10] = [
        TIP, TENDONS, SHAPE, CONTROLLER, GUARD, TELEOP, SERVICES, STATS, SCENE, LOG,
    ];
}

/// A channel of `T` as JSON.
pub struct JsonChannel<T> {
    raw: Arc<RawChannel>,
    buffer: Vec<u8>,
    kind: PhantomData<fn(&T)>,
}

impl<T: Serialize + JsonSchema> JsonChannel<T> {
    /// `schema_name` is the versioned name clients see (`capstan.viz.Tip.v1`).
    pub fn new(topic: &str, schema_name: &str) -> anyhow::Result<Self> {
        let schema = Schema::new(schema_name, "jsonschema", crate::views::schema_of::<T>());
        let raw = ChannelBuilder::new(topic)
            .message_encoding("json")
            .schema(schema)
            .build_raw()
            .map_err(|e| anyhow::anyhow!("channel {topic}: {e}"))?;
        Ok(Self {
            raw,
            buffer: Vec::with_capacity(1024),
            kind: PhantomData,
        })
    }

    /// A client subscribes to it now.
    pub fn listened(&self) -> bool {
        self.raw.has_sinks()
    }

    /// Sends `message`, logged at `unix_ns`; false when nobody listens.
    pub fn log(&mut self, message: &T, unix_ns: u64) -> bool {
        if !self.listened() {
            return false;
        }
        self.buffer.clear();
        if serde_json::to_writer(&mut self.buffer, message).is_err() {
            return false;
        }
        self.raw.log_with_meta(&self.buffer, at(unix_ns));
        true
    }
}

pub fn at(unix_ns: u64) -> PartialMetadata {
    PartialMetadata {
        log_time: Some(unix_ns),
    }
}

/// The channels the main loop sends on.
pub struct Channels {
    pub tip: JsonChannel<crate::views::Tip>,
    pub tendons: JsonChannel<crate::views::Tendons>,
    pub shape: JsonChannel<crate::views::Shape>,
    pub controller: JsonChannel<crate::views::Controllers>,
    pub guard: JsonChannel<crate::views::Guard>,
    pub teleop: JsonChannel<crate::views::Teleop>,
    pub stats: JsonChannel<crate::views::Stats>,
    pub scene: Channel<SceneUpdate>,
    pub log: Channel<Log>,
}

impl Channels {
    pub fn new() -> anyhow::Result<Self> {
        Ok(Self {
            tip: JsonChannel::new(topic::TIP, "capstan.viz.Tip.v1")?,
            tendons: JsonChannel::new(topic::TENDONS, "capstan.viz.Tendons.v1")?,
            shape: JsonChannel::new(topic::SHAPE, "capstan.viz.Shape.v1")?,
            controller: JsonChannel::new(topic::CONTROLLER, "capstan.viz.Controllers.v1")?,
            guard: JsonChannel::new(topic::GUARD, "capstan.viz.Guard.v1")?,
            teleop: JsonChannel::new(topic::TELEOP, "capstan.viz.Teleop.v1")?,
            stats: JsonChannel::new(topic::STATS, "capstan.viz.Stats.v1")?,
            scene: ChannelBuilder::new(topic::SCENE).build(),
            log: ChannelBuilder::new(topic::LOG).build(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::views::*;
    use serde_json::Value;

    const LAYOUT: &str = include_str!("../../../deploy/foxglove/capstan.json");

    /// The JSON Schema each JSON channel advertises.
    fn schema(topic: &str) -> Option<Value> {
        let bytes = match topic {
            topic::TIP => schema_of::<Tip>(),
            topic::TENDONS => schema_of::<Tendons>(),
            topic::SHAPE => schema_of::<Shape>(),
            topic::CONTROLLER => schema_of::<Controllers>(),
            topic::GUARD => schema_of::<Guard>(),
            topic::TELEOP => schema_of::<Teleop>(),
            topic::SERVICES => schema_of::<Services>(),
            topic::STATS => schema_of::<Stats>(),
            _ => return None,
        };
        serde_json::from_slice(&bytes).ok()
    }

    /// Follows `fields` (`dofs`, `[0]`, `error_m`) through `schema`; false
    /// at the first the schema does not have.
    fn has_path(root: &Value, fields: &[&str]) -> bool {
        let resolve = |s: &Value| {
            let mut s = s.clone();
            while let Some(r) = s.get("$ref").and_then(Value::as_str) {
                let name = r.trim_start_matches("#/definitions/").to_string();
                s = root["definitions"][name.as_str()].clone();
            }
            // An Option is `anyOf [T, null]` or a `type` list: T's shape.
            if let Some(first) = s.get("anyOf").and_then(|a| a.get(0)) {
                return first.clone();
            }
            s
        };
        let mut at = resolve(root);
        for field in fields {
            let next = if field.starts_with('[') {
                at.get("items").cloned()
            } else {
                at.get("properties").and_then(|p| p.get(*field)).cloned()
            };
            match next {
                Some(n) => at = resolve(&n),
                None => return false,
            }
        }
        true
    }

    /// `/tip.dofs[0].error_m` as its topic and fields.
    fn split(path: &str) -> (&str, Vec<&str>) {
        let end = path.find(['.', '[', '{']).unwrap_or(path.len());
        let (topic, rest) = path.split_at(end);
        let mut fields = Vec::new();
        for part in rest.split('.').filter(|p| !p.is_empty()) {
            match part.find('[') {
                Some(i) => {
                    if i > 0 {
                        fields.push(&part[..i]);
                    }
                    fields.extend(part[i..].split_inclusive(']'));
                }
                None => fields.push(part),
            }
        }
        (topic, fields)
    }

    fn panels(node: &Value, out: &mut Vec<String>) {
        match node {
            Value::String(id) => out.push(id.clone()),
            Value::Object(split) => {
                panels(&split["first"], out);
                panels(&split["second"], out);
            }
            _ => panic!("layout: not a panel or a split: {node}"),
        }
    }

    #[test]
    fn the_shipped_layout_opens_only_what_the_view_serves() {
        let layout: Value = serde_json::from_str(LAYOUT).unwrap();
        let configs = layout["configById"].as_object().unwrap();
        let mut ids = Vec::new();
        panels(&layout["layout"], &mut ids);
        for id in &ids {
            assert!(
                configs.contains_key(id),
                "layout shows {id}, which it does not configure"
            );
        }
        for kind in [
            "3D!",
            "Plot!",
            "StateTransitions!",
            "RosOut!",
            "RawMessages!",
        ] {
            assert!(ids.iter().any(|id| id.starts_with(kind)), "no {kind} panel");
        }
        let mut paths = Vec::new();
        for config in configs.values() {
            for key in ["topicPath", "topicToRender"] {
                paths.extend(config.get(key).and_then(Value::as_str).map(String::from));
            }
            for p in config
                .get("paths")
                .and_then(Value::as_array)
                .into_iter()
                .flatten()
            {
                paths.push(p["value"].as_str().unwrap().into());
            }
            if let Some(topics) = config.get("topics").and_then(Value::as_object) {
                paths.extend(topics.keys().cloned());
            }
            if let Some(service) = config.get("serviceName").and_then(Value::as_str) {
                let served = [crate::actions::SWITCH_SCHEME, crate::actions::TELEOP];
                assert!(
                    served.contains(&service),
                    "layout calls {service}, which is not served"
                );
            }
        }
        assert!(paths.len() > 20, "{} paths", paths.len());
        for path in &paths {
            let (topic, fields) = split(path);
            assert!(
                topic::ALL.contains(&topic),
                "layout names {topic}, which the view does not serve"
            );
            if let Some(schema) = schema(topic) {
                assert!(
                    has_path(&schema, &fields),
                    "{path}: {topic}'s schema has no {fields:?}"
                );
            }
        }
        assert!(!has_path(
            &schema(topic::TIP).unwrap(),
            &["dofs", "[0]", "eror_m"]
        ));
    }
}
