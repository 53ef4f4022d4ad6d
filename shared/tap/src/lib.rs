//! Any topic of the live system by name, as JSON: the logger, `capstan
//! echo` and `capstan status` read every topic through one [`Tap`] without
//! knowing its type. Each received sample comes with its header, its
//! publisher and its JSON; [`SeqTracker`] turns the headers into gap counts.

mod seq;

pub use seq::SeqTracker;

use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use msgs::{service, Header, Stamped};

#[derive(Debug, thiserror::Error)]
pub enum TapError {
    #[error("unknown topic {0:?}: expected one of {known}", known = service::TOPICS.join(", "))]
    UnknownTopic(String),
    #[error("topic {topic}: {message}")]
    Open { topic: String, message: String },
    #[error("topic {topic}: receiving: {message}")]
    Receive { topic: String, message: String },
}

/// One received sample, type-erased.
#[derive(Debug, Clone, Copy)]
pub struct Received<'a> {
    pub header: Header,
    /// The publishing port: each publisher numbers its own samples.
    pub publisher: u128,
    pub json: &'a [u8],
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
    /// Hands every buffered sample to `f`, oldest first; returns how many.
    fn drain(&mut self, f: &mut dyn FnMut(Received<'_>)) -> Result<usize, TapError>;
}

struct Typed<T: Stamped> {
    topic: &'static str,
    factory: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    subscriber: Subscriber<ipc::Service, T, ()>,
    json: Vec<u8>,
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

    fn drain(&mut self, f: &mut dyn FnMut(Received<'_>)) -> Result<usize, TapError> {
        let mut count = 0;
        loop {
            let sample = self.subscriber.receive().map_err(|e| TapError::Receive {
                topic: self.topic.into(),
                message: format!("{e:?}"),
            })?;
            let Some(sample) = sample else {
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
    topic: &'static str,
    open: Open,
) -> Result<Box<dyn Tap>, TapError> {
    let error = |message: String| TapError::Open {
        topic: topic.into(),
        message,
    };
    let builder = msgs::topic_builder::<T>(node, topic).map_err(error)?;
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
        topic,
        factory,
        subscriber,
        json: Vec::with_capacity(1024),
    }))
}

/// A tap on `topic`, one of [`service::TOPICS`].
pub fn open(node: &Node<ipc::Service>, topic: &str, open: Open) -> Result<Box<dyn Tap>, TapError> {
    use msgs::*;
    let name = service::TOPICS
        .iter()
        .copied()
        .find(|t| *t == topic || t.strip_prefix("capstan/") == Some(topic))
        .ok_or_else(|| TapError::UnknownTopic(topic.into()))?;
    match name {
        service::MOTOR_STATE => typed::<MotorState>(node, name, open),
        service::MOTOR_COMMAND => typed::<MotorCommand>(node, name, open),
        service::REFERENCE => typed::<Reference>(node, name, open),
        service::ADS_SHAPE => typed::<AdsShape>(node, name, open),
        service::ADS_IMU => typed::<AdsImu>(node, name, open),
        service::CONFIG_STATE => typed::<ConfigState>(node, name, open),
        service::CONTROLLER_STATUS => typed::<ControllerStatus>(node, name, open),
        service::TRUTH => typed::<Truth>(node, name, open),
        service::BENCH_READING => typed::<BenchReading>(node, name, open),
        service::EXPERIMENT_RUN => typed::<RunStart>(node, name, open),
        other => Err(TapError::UnknownTopic(other.into())),
    }
}
