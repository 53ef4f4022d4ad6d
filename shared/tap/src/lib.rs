//! Any topic of the live system by name, as JSON: the logger, `capstan
//! echo` and `capstan status` read every topic through one [`Tap`] without
//! knowing its type. Each received sample comes with its header, its
//! publisher and its JSON; [`SeqTracker`] turns the headers into gap counts.
//! The other way, a [`Sink`] publishes a topic's messages from their JSON
//! (what `capstan replay` does with a log).

mod seq;
pub mod status;

pub use seq::SeqTracker;

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use msgs::service::{self, VisitTopic};
use msgs::{Header, Stamped, Topic};

#[derive(Debug, thiserror::Error)]
pub enum TapError {
    #[error("unknown topic {0:?}: expected one of {known}", known = service::TOPICS.join(", "))]
    UnknownTopic(String),
    #[error("topic {topic}: {message}")]
    Open { topic: String, message: String },
    #[error("topic {topic}: receiving: {message}")]
    Receive { topic: String, message: String },
    #[error("topic {topic}: not a message of its type: {message}")]
    Decode { topic: String, message: String },
    #[error("topic {topic}: sending: {message}")]
    Send { topic: String, message: String },
    #[error("listing the nodes: {0}")]
    Nodes(String),
}

/// One received sample, type-erased.
#[derive(Debug, Clone, Copy)]
pub struct Received<'a> {
    pub header: Header,
    /// The publishing port: each publisher numbers its own samples.
    pub publisher: u128,
    pub json: &'a [u8],
}

/// Which nodes have ports on a topic.
#[derive(Debug, Clone, Default)]
pub struct PortNodes {
    pub publishers: Vec<iceoryx2::identifiers::UniqueNodeId>,
    pub subscribers: Vec<iceoryx2::identifiers::UniqueNodeId>,
}

/// A subscriber to one topic that hands out its samples as JSON.
pub trait Tap {
    fn topic(&self) -> &'static str;
    /// The message's versioned type name (`capstan.X.vN`).
    fn type_name(&self) -> &'static str;
    /// The message's JSON Schema.
    fn schema_json(&self) -> Vec<u8>;
    /// Publishers connected right now.
    fn publishers(&self) -> usize;
    /// The nodes that have a publisher and those that have a subscriber on
    /// the topic now (this tap's own subscriber left out).
    fn port_nodes(&self) -> PortNodes;
    /// Hands every buffered sample to `f`, oldest first; returns how many.
    fn drain(&mut self, f: &mut dyn FnMut(Received<'_>)) -> Result<usize, TapError>;
    /// Takes every buffered sample, oldest first, handing each one's header
    /// and publisher to `f`, and keeps a copy of the newest; returns how
    /// many. With [`Tap::newest_json`], a reader that sends only the newest
    /// (the gateway) serialises once per send, not once per sample.
    fn take(&mut self, f: &mut dyn FnMut(Header, u128)) -> Result<usize, TapError>;
    /// The newest sample [`Tap::take`] kept, as JSON into `out` (cleared
    /// first); false if it kept none.
    fn newest_json(&self, out: &mut Vec<u8>) -> bool;
}

struct Typed<T: Stamped> {
    topic: &'static str,
    factory: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    subscriber: Subscriber<ipc::Service, T, ()>,
    json: Vec<u8>,
    newest: Option<T>,
}

impl<T: Stamped> Typed<T> {
    fn receive(&self) -> Result<Option<iceoryx2::sample::Sample<ipc::Service, T, ()>>, TapError> {
        self.subscriber.receive().map_err(|e| TapError::Receive {
            topic: self.topic.into(),
            message: format!("{e:?}"),
        })
    }
}

impl<T: Stamped> Tap for Typed<T> {
    fn topic(&self) -> &'static str {
        self.topic
    }

    fn type_name(&self) -> &'static str {
        T::versioned_name()
    }

    fn schema_json(&self) -> Vec<u8> {
        serde_json::to_vec(&schemars::schema_for!(T)).unwrap_or_default()
    }

    fn publishers(&self) -> usize {
        self.factory.dynamic_config().number_of_publishers()
    }

    fn port_nodes(&self) -> PortNodes {
        let config = self.factory.dynamic_config();
        let mut nodes = PortNodes::default();
        config.list_publishers(|p| {
            nodes.publishers.push(p.node_id);
            CallbackProgression::Continue
        });
        let own = self.subscriber.id();
        config.list_subscribers(|s| {
            if s.subscriber_id != own {
                nodes.subscribers.push(s.node_id);
            }
            CallbackProgression::Continue
        });
        nodes
    }

    fn take(&mut self, f: &mut dyn FnMut(Header, u128)) -> Result<usize, TapError> {
        let mut count = 0;
        while let Some(sample) = self.receive()? {
            f(*sample.payload().header(), sample.origin().value());
            self.newest = Some(*sample.payload());
            count += 1;
        }
        Ok(count)
    }

    fn newest_json(&self, out: &mut Vec<u8>) -> bool {
        out.clear();
        self.newest
            .as_ref()
            .is_some_and(|n| serde_json::to_writer(out, n).is_ok())
    }

    fn drain(&mut self, f: &mut dyn FnMut(Received<'_>)) -> Result<usize, TapError> {
        let mut count = 0;
        loop {
            let Some(sample) = self.receive()? else {
                return Ok(count);
            };
            self.json.clear();
            // Plain data of numbers: serialising into a Vec cannot fail.
            let _ = serde_json::to_writer(&mut self.json, sample.payload());
            f(Received {
                header: *sample.payload().header(),
                publisher: sample.origin().value(),
                json: &self.json,
            });
            count += 1;
        }
    }
}

/// Whether opening a tap may create a topic nobody has created yet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Open {
    /// The logger: it must see topics whose publishers start later.
    OrCreate,
    /// `status` and `echo`: an absent topic is reported, not made.
    Existing,
}

fn typed<T: Stamped>(
    node: &Node<ipc::Service>,
    topic: Topic<T>,
    open: Open,
) -> Result<Box<dyn Tap>, TapError> {
    let error = |message: String| TapError::Open {
        topic: topic.name.into(),
        message,
    };
    let builder = msgs::topic_builder(node, topic).map_err(|e| error(e.to_string()))?;
    let factory = match open {
        Open::OrCreate => builder
            .open_or_create()
            .map_err(|e| error(format!("{e:?}")))?,
        Open::Existing => builder.open().map_err(|e| error(format!("{e:?}")))?,
    };
    let subscriber = factory
        .subscriber_builder()
        .create()
        .map_err(|e| error(format!("subscriber: {e:?}")))?;
    Ok(Box::new(Typed {
        topic: topic.name,
        factory,
        subscriber,
        json: Vec::with_capacity(1024),
        newest: None,
    }))
}

/// What to do with a topic's message type, for [`by_type`].
trait PerType {
    type Out;
    fn with<T: Stamped>(self, topic: Topic<T>) -> Self::Out;
}

/// The full name of `topic`, one of [`service::TOPICS`] (the `capstan/`
/// prefix may be left off).
pub fn topic_name(topic: &str) -> Result<&'static str, TapError> {
    service::TOPICS
        .iter()
        .copied()
        .find(|t| *t == topic || t.strip_prefix("capstan/") == Some(topic))
        .ok_or_else(|| TapError::UnknownTopic(topic.into()))
}

/// Runs `f` with the typed topic named `topic` ([`topic_name`]).
fn by_type<F: PerType>(topic: &str, f: F) -> Result<F::Out, TapError> {
    struct Find<F: PerType> {
        name: &'static str,
        f: Option<F>,
        out: Option<F::Out>,
    }
    impl<F: PerType> VisitTopic for Find<F> {
        fn topic<T: Stamped>(&mut self, topic: Topic<T>) {
            if topic.name == self.name {
                self.out = self.f.take().map(|f| f.with(topic));
            }
        }
    }
    let name = topic_name(topic)?;
    let mut find = Find {
        name,
        f: Some(f),
        out: None,
    };
    service::visit_topics(&mut find);
    find.out.ok_or_else(|| TapError::UnknownTopic(name.into()))
}

/// A tap on `topic`, one of [`service::TOPICS`].
pub fn open(node: &Node<ipc::Service>, topic: &str, open: Open) -> Result<Box<dyn Tap>, TapError> {
    struct OpenTap<'a>(&'a Node<ipc::Service>, Open);
    impl PerType for OpenTap<'_> {
        type Out = Result<Box<dyn Tap>, TapError>;
        fn with<T: Stamped>(self, topic: Topic<T>) -> Self::Out {
            typed(self.0, topic, self.1)
        }
    }
    by_type(topic, OpenTap(node, open))?
}

/// A publisher on one topic that takes its messages as JSON.
pub trait Sink {
    fn topic(&self) -> &'static str;
    /// Publishes the message `json` holds (as a [`Tap`] hands it out), its
    /// CLOCK_MONOTONIC stamps moved by `shift_ns` ([`Stamped::shift_clock`]).
    fn send_json(&mut self, json: &[u8], shift_ns: i64) -> Result<(), TapError>;
}

struct TypedSink<T: Stamped> {
    topic: &'static str,
    publisher: Publisher<ipc::Service, T, ()>,
}

impl<T: Stamped> Sink for TypedSink<T> {
    fn topic(&self) -> &'static str {
        self.topic
    }

    fn send_json(&mut self, json: &[u8], shift_ns: i64) -> Result<(), TapError> {
        let mut message: T = serde_json::from_slice(json).map_err(|e| TapError::Decode {
            topic: self.topic.into(),
            message: e.to_string(),
        })?;
        message.shift_clock(shift_ns);
        let send_error = |message: String| TapError::Send {
            topic: self.topic.into(),
            message,
        };
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| send_error(format!("{e:?}")))?;
        sample
            .write_payload(message)
            .send()
            .map_err(|e| send_error(format!("{e:?}")))?;
        Ok(())
    }
}

/// A sink on `topic`, one of [`service::TOPICS`].
pub fn sink(node: &Node<ipc::Service>, topic: &str) -> Result<Box<dyn Sink>, TapError> {
    struct OpenSink<'a>(&'a Node<ipc::Service>);
    impl PerType for OpenSink<'_> {
        type Out = Result<Box<dyn Sink>, TapError>;
        fn with<T: Stamped>(self, topic: Topic<T>) -> Self::Out {
            let publisher = msgs::publisher(self.0, topic).map_err(|e| TapError::Open {
                topic: topic.name.into(),
                message: e.to_string(),
            })?;
            Ok(Box::new(TypedSink {
                topic: topic.name,
                publisher,
            }))
        }
    }
    by_type(topic, OpenSink(node))?
}
