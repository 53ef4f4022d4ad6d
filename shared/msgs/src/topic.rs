//! The system's services as typed constants: a [`Topic`] is a name, its
//! payload type and its QoS, so a port can only be opened with the type its
//! topic carries, and every process asks for the same settings (iceoryx2
//! refuses a port whose settings differ from the service's).

use crate::qos;
use iceoryx2::node::Node;
use iceoryx2::port::{client::Client, listener::Listener, notifier::Notifier, server::Server};
use iceoryx2::port::{publisher::Publisher, subscriber::Subscriber};
use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::service::builder::publish_subscribe::Builder as TopicBuilder;
use iceoryx2::service::ipc::Service as Ipc;
use iceoryx2::service::port_factory::{event, publish_subscribe, request_response};
use iceoryx2::service::service_name::ServiceName;
use std::marker::PhantomData;

/// Why a port could not be opened; each names the service.
#[derive(Debug, thiserror::Error)]
pub enum PortError {
    #[error("service name {name:?}: {message}")]
    Name { name: &'static str, message: String },
    #[error("{kind} {name}: {message}")]
    Service {
        kind: &'static str,
        name: &'static str,
        message: String,
    },
    #[error("{port} {name}: {message}")]
    Port {
        port: &'static str,
        name: &'static str,
        message: String,
    },
}

/// How a topic buffers and how many ports it admits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub history: usize,
    pub subscriber_buffer: usize,
    pub max_publishers: usize,
    pub max_subscribers: usize,
}

impl Qos {
    /// What every topic of the system uses.
    pub const DEFAULT: Qos = Qos {
        history: qos::HISTORY,
        subscriber_buffer: qos::SUBSCRIBER_BUFFER,
        max_publishers: qos::MAX_PUBLISHERS,
        max_subscribers: qos::MAX_SUBSCRIBERS,
    };
}

/// A publish-subscribe topic carrying `T`.
#[derive(Debug)]
pub struct Topic<T> {
    pub name: &'static str,
    pub qos: Qos,
    payload: PhantomData<fn() -> T>,
}

impl<T> Clone for Topic<T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for Topic<T> {}

impl<T> Topic<T> {
    pub const fn new(name: &'static str) -> Self {
        Self {
            name,
            qos: Qos::DEFAULT,
            payload: PhantomData,
        }
    }
}

/// An event: a wake-up without payload.
#[derive(Debug, Clone, Copy)]
pub struct Event {
    pub name: &'static str,
}

impl Event {
    pub const fn new(name: &'static str) -> Self {
        Self { name }
    }
}

/// A request-response service: requests `Req`, responses `Resp`.
#[derive(Debug)]
pub struct RequestResponse<Req, Resp> {
    pub name: &'static str,
    types: PhantomData<fn() -> (Req, Resp)>,
}

impl<Req, Resp> Clone for RequestResponse<Req, Resp> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<Req, Resp> Copy for RequestResponse<Req, Resp> {}

impl<Req, Resp> RequestResponse<Req, Resp> {
    pub const fn new(name: &'static str) -> Self {
        Self {
            name,
            types: PhantomData,
        }
    }
}

fn service_name(name: &'static str) -> Result<ServiceName, PortError> {
    name.try_into().map_err(|e| PortError::Name {
        name,
        message: format!("{e:?}"),
    })
}

fn service_error(kind: &'static str, name: &'static str) -> impl Fn(String) -> PortError {
    move |message| PortError::Service {
        kind,
        name,
        message,
    }
}

fn port_error(port: &'static str, name: &'static str) -> impl Fn(String) -> PortError {
    move |message| PortError::Port {
        port,
        name,
        message,
    }
}

/// The builder of `topic` with its QoS, to open or create it.
pub fn topic_builder<T: std::fmt::Debug + ZeroCopySend>(
    node: &Node<Ipc>,
    topic: Topic<T>,
) -> Result<TopicBuilder<T, (), Ipc>, PortError> {
    let q = topic.qos;
    Ok(node
        .service_builder(&service_name(topic.name)?)
        .publish_subscribe::<T>()
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .history_size(q.history)
        .subscriber_max_buffer_size(q.subscriber_buffer))
}

/// Opens (or creates) `topic`.
pub fn open_topic<T: std::fmt::Debug + ZeroCopySend>(
    node: &Node<Ipc>,
    topic: Topic<T>,
) -> Result<publish_subscribe::PortFactory<Ipc, T, ()>, PortError> {
    topic_builder(node, topic)?
        .open_or_create()
        .map_err(|e| service_error("topic", topic.name)(format!("{e:?}")))
}

/// A subscriber to `topic`.
pub fn subscriber<T: std::fmt::Debug + ZeroCopySend>(
    node: &Node<Ipc>,
    topic: Topic<T>,
) -> Result<Subscriber<Ipc, T, ()>, PortError> {
    open_topic(node, topic)?
        .subscriber_builder()
        .create()
        .map_err(|e| port_error("subscriber to", topic.name)(format!("{e:?}")))
}

/// A publisher on `topic`.
pub fn publisher<T: std::fmt::Debug + ZeroCopySend>(
    node: &Node<Ipc>,
    topic: Topic<T>,
) -> Result<Publisher<Ipc, T, ()>, PortError> {
    open_topic(node, topic)?
        .publisher_builder()
        .create()
        .map_err(|e| port_error("publisher on", topic.name)(format!("{e:?}")))
}

/// Opens (or creates) `event`.
pub fn open_event(node: &Node<Ipc>, event: Event) -> Result<event::PortFactory<Ipc>, PortError> {
    node.service_builder(&service_name(event.name)?)
        .event()
        .open_or_create()
        .map_err(|e| service_error("event", event.name)(format!("{e:?}")))
}

/// A listener on `event` (it wakes on the event's notifications).
pub fn listener(node: &Node<Ipc>, event: Event) -> Result<Listener<Ipc>, PortError> {
    open_event(node, event)?
        .listener_builder()
        .create()
        .map_err(|e| port_error("listener on", event.name)(format!("{e:?}")))
}

/// A notifier on `event`.
pub fn notifier(node: &Node<Ipc>, event: Event) -> Result<Notifier<Ipc>, PortError> {
    open_event(node, event)?
        .notifier_builder()
        .create()
        .map_err(|e| port_error("notifier on", event.name)(format!("{e:?}")))
}

/// Opens (or creates) request-response service `rr`.
pub fn open_request_response<Req, Resp>(
    node: &Node<Ipc>,
    rr: RequestResponse<Req, Resp>,
) -> Result<request_response::PortFactory<Ipc, Req, (), Resp, ()>, PortError>
where
    Req: std::fmt::Debug + ZeroCopySend,
    Resp: std::fmt::Debug + ZeroCopySend,
{
    node.service_builder(&service_name(rr.name)?)
        .request_response::<Req, Resp>()
        .max_servers(qos::MAX_SERVERS)
        .max_clients(qos::MAX_CLIENTS)
        .open_or_create()
        .map_err(|e| service_error("service", rr.name)(format!("{e:?}")))
}

/// A client of `rr`.
pub fn client<Req, Resp>(
    node: &Node<Ipc>,
    rr: RequestResponse<Req, Resp>,
) -> Result<Client<Ipc, Req, (), Resp, ()>, PortError>
where
    Req: std::fmt::Debug + ZeroCopySend,
    Resp: std::fmt::Debug + ZeroCopySend,
{
    open_request_response(node, rr)?
        .client_builder()
        .create()
        .map_err(|e| port_error("client of", rr.name)(format!("{e:?}")))
}

/// The server of `rr`.
pub fn server<Req, Resp>(
    node: &Node<Ipc>,
    rr: RequestResponse<Req, Resp>,
) -> Result<Server<Ipc, Req, (), Resp, ()>, PortError>
where
    Req: std::fmt::Debug + ZeroCopySend,
    Resp: std::fmt::Debug + ZeroCopySend,
{
    open_request_response(node, rr)?
        .server_builder()
        .create()
        .map_err(|e| port_error("server of", rr.name)(format!("{e:?}")))
}
