//! A Foxglove client beside a benchmarked system, as the Foxglove app
//! would be: connected to the live view, subscribed to every channel, and
//! reading everything it is sent, on a thread kept off the loop's core.

use anyhow::{bail, Context, Result};
use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;

/// How long the live view gets to come up and advertise its channels.
const CONNECT_WITHIN: Duration = Duration::from_secs(20);

pub struct Viewer {
    stop: Arc<AtomicBool>,
    received: Arc<AtomicU64>,
    thread: Option<JoinHandle<Result<()>>>,
}

impl Viewer {
    /// Connects to the live view on `addr` and subscribes to every channel
    /// it advertises; reads on a thread of its own from then on.
    pub fn connect(addr: &str) -> Result<Self> {
        let mut socket = connect(addr)?;
        let channels = advertised_channels(&mut socket)?;
        let subscriptions: Vec<_> = channels
            .iter()
            .map(|id| serde_json::json!({ "id": id, "channelId": id }))
            .collect();
        let subscribe = serde_json::json!({ "op": "subscribe", "subscriptions": subscriptions });
        socket.send(tungstenite::Message::text(subscribe.to_string()))?;
        // Woken now and then to see whether to stop.
        if let tungstenite::stream::MaybeTlsStream::Plain(tcp) = socket.get_ref() {
            tcp.set_read_timeout(Some(Duration::from_millis(100)))?;
        }
        let (stop, received) = (
            Arc::new(AtomicBool::new(false)),
            Arc::new(AtomicU64::new(0)),
        );
        let (s, r) = (stop.clone(), received.clone());
        let thread = std::thread::Builder::new()
            .name("foxglove-viewer".into())
            .spawn(move || read_all(socket, &s, &r))?;
        Ok(Self {
            stop,
            received,
            thread: Some(thread),
        })
    }

    /// Messages read so far.
    pub fn received(&self) -> u64 {
        self.received.load(Ordering::Relaxed)
    }

    /// An error if the client has stopped reading: its figures would be a
    /// run without it.
    pub fn ensure_running(&mut self) -> Result<()> {
        if self.thread.as_ref().is_some_and(JoinHandle::is_finished) {
            let outcome = self.thread.take().map(JoinHandle::join);
            match outcome {
                Some(Ok(Err(e))) => return Err(e.context("the Foxglove client stopped")),
                _ => bail!("the Foxglove client stopped"),
            }
        }
        Ok(())
    }
}

impl Drop for Viewer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

type Socket = tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<TcpStream>>;

fn connect(addr: &str) -> Result<Socket> {
    let deadline = Instant::now() + CONNECT_WITHIN;
    loop {
        let mut request = format!("ws://{addr}").into_client_request()?;
        request
            .headers_mut()
            .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse()?);
        match tungstenite::connect(request) {
            Ok((socket, _)) => return Ok(socket),
            Err(e) if Instant::now() > deadline => {
                return Err(e).with_context(|| format!("the live view on {addr}"))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(200)),
        }
    }
}

/// The ids in the server's first advertisement.
fn advertised_channels(socket: &mut Socket) -> Result<Vec<u64>> {
    let deadline = Instant::now() + CONNECT_WITHIN;
    while Instant::now() < deadline {
        let tungstenite::Message::Text(text) = socket.read()? else {
            continue;
        };
        let message: serde_json::Value = serde_json::from_str(&text)?;
        if message["op"] == "advertise" {
            let channels = message["channels"].as_array().into_iter().flatten();
            return Ok(channels.filter_map(|c| c["id"].as_u64()).collect());
        }
    }
    bail!("the live view advertised no channels within {CONNECT_WITHIN:?}")
}

fn read_all(mut socket: Socket, stop: &AtomicBool, received: &AtomicU64) -> Result<()> {
    super::control_loop::pin_thread(0, super::control_loop::HOUSEKEEPING_CPU)?;
    while !stop.load(Ordering::Relaxed) {
        match socket.read() {
            Ok(tungstenite::Message::Binary(_)) => {
                received.fetch_add(1, Ordering::Relaxed);
            }
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}
