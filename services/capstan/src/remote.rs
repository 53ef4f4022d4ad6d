//! The CLI from another machine: `--remote tls/HOST:PORT` takes `status`,
//! `echo`, `switch` and `teleop` through the system's gateway, with this
//! machine's certificate, and prints what they print on the SBC.

use anyhow::{bail, Context, Result};
use remote::message::{Command, InputSnapshot, Reply, Request};
use std::io::Write;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use teleop::js_event::{JsDecoder, JsKind};
use zlink::zenoh::Wait;

/// How long a one-shot command waits for the gateway (its process gets
/// 2 s of that to answer).
const ANSWER_WITHIN: Duration = Duration::from_secs(5);
/// The console's master device goes out at least this often, so that
/// the gateway can tell a silent console from a still stick.
const HEARTBEAT: Duration = Duration::from_millis(20);

#[derive(Debug, Clone, clap::Args)]
pub struct RemoteArgs {
    /// Reach the system through its gateway, from another machine:
    /// `tls/HOST:PORT`.
    #[arg(long)]
    pub remote: Option<String>,
    /// With --remote: the folder holding ca.pem and this machine's
    /// IDENTITY.pem and IDENTITY.key (`capstan certs`).
    #[arg(long, default_value = "certs")]
    pub certs: PathBuf,
    /// With --remote: the certificate to present, by name.
    #[arg(long, default_value = "console")]
    pub identity: String,
    /// With --remote: the system's name (the gateway's `system`).
    #[arg(long, default_value = "capstan")]
    pub system: String,
}

/// Where a command reaches the system: on this machine, or through its
/// gateway.
#[derive(Clone, Copy)]
pub enum Via<'a> {
    Local(&'a node::Domain),
    Remote(&'a Link),
}

/// A session with a system's gateway.
pub struct Link {
    pub session: zlink::zenoh::Session,
    pub keys: remote::Keys,
    identity: String,
}

impl RemoteArgs {
    /// The link `--remote` asks for, if it does: `persistent` for a
    /// console that must outlive a cut network.
    pub fn link(&self, persistent: bool) -> Result<Option<Link>> {
        let Some(endpoint) = &self.remote else {
            return Ok(None);
        };
        let certs = zlink::Certificates {
            ca: self.certs.join("ca.pem"),
            certificate: self.certs.join(format!("{}.pem", self.identity)),
            key: self.certs.join(format!("{}.key", self.identity)),
        };
        let keys = remote::Keys::new(&self.system).context("--system")?;
        let session = zlink::Remote::new(endpoint, certs)
            .and_then(|r| r.open(persistent, ANSWER_WITHIN.as_millis() as u64))
            .with_context(|| format!("--remote {endpoint}: reaching the gateway"))?;
        Ok(Some(Link {
            session,
            keys,
            identity: self.identity.clone(),
        }))
    }
}

impl Link {
    /// The first reply to a query on `key`, or why there is none.
    fn ask(&self, key: &str, payload: Option<Vec<u8>>) -> Result<Vec<u8>> {
        let mut get = self.session.get(key).timeout(ANSWER_WITHIN);
        if let Some(p) = payload {
            get = get.payload(p);
        }
        let replies = get
            .wait()
            .map_err(|e| anyhow::anyhow!("asking {key}: {e}"))?;
        match replies.recv() {
            Ok(reply) => match reply.result() {
                Ok(sample) => Ok(sample.payload().to_bytes().to_vec()),
                Err(e) => bail!("{key}: the gateway answered with an error: {:?}", e.payload().to_bytes()),
            },
            Err(_) => bail!(
                "no answer from the gateway within {} s: it is down, or the certificate {:?} may not ask this (only the consoles the gateway names may command)",
                ANSWER_WITHIN.as_secs(),
                self.identity
            ),
        }
    }

    /// An operator command through the gateway: the process's own reply.
    pub fn command(&self, request: Request) -> Result<Reply> {
        let command = Command {
            sent_unix_ns: remote::unix_now_ns(),
            request,
        };
        let bytes = self.ask(&self.keys.command(), Some(command.encode()))?;
        Ok(Reply::decode(&bytes)?)
    }

    pub fn status(&self) -> Result<tap::status::StatusReport> {
        let bytes = self.ask(&self.keys.status(), None)?;
        serde_json::from_slice(&bytes)
            .with_context(|| format!("the gateway's status: {}", String::from_utf8_lossy(&bytes)))
    }

    /// `echo`: the topic's telemetry as JSON lines, at the gateway's rate
    /// (`gateway/status`: the gateway's own counters, once a second).
    pub fn echo(&self, topic: &str, count: Option<u64>) -> Result<()> {
        // The gateway's own counters are telemetry of no iceoryx2 topic.
        let key = match topic.trim_start_matches("capstan/") {
            "gateway/status" => self.keys.gateway_status(),
            _ => self.keys.telemetry(tap::topic_name(topic)?),
        };
        let subscriber = self
            .session
            .declare_subscriber(key.clone())
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to {key}: {e}"))?;
        let mut printed = 0u64;
        let mut stdout = std::io::stdout().lock();
        while count.is_none_or(|c| printed < c) && !node::signals::stop_requested() {
            let Ok(Some(sample)) = subscriber.recv_timeout(Duration::from_millis(100)) else {
                continue;
            };
            let line = sample.payload().to_bytes();
            if stdout
                .write_all(&line)
                .and_then(|_| stdout.write_all(b"\n"))
                .is_err()
            {
                break; // a closed pipe (`| head`)
            }
            printed += 1;
        }
        Ok(())
    }
}

/// The console's master device: joystick events written to it become the
/// device's state, which goes to the gateway on each change and every
/// [`HEARTBEAT`] between.
pub struct RemoteDevice {
    decoder: JsDecoder,
    shared: Arc<Shared>,
    heartbeat: Option<std::thread::JoinHandle<()>>,
}

struct Shared {
    publisher: zlink::zenoh::pubsub::Publisher<'static>,
    state: Mutex<InputSnapshot>,
    stop: std::sync::atomic::AtomicBool,
}

impl Shared {
    /// Sends the state as it stands, numbered after the last.
    fn send(&self) {
        let mut s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        s.seq += 1;
        s.sent_unix_ns = remote::unix_now_ns();
        // While the link is cut this goes nowhere: the gateway holds.
        let _ = self.publisher.put(s.encode()).wait();
    }
}

impl RemoteDevice {
    pub fn open(link: &Link) -> Result<Self> {
        let key = link.keys.input();
        let publisher = link
            .session
            .declare_publisher(key.clone())
            .express(true)
            .wait()
            .map_err(|e| anyhow::anyhow!("publishing {key}: {e}"))?;
        let shared = Arc::new(Shared {
            publisher,
            state: Mutex::new(InputSnapshot {
                seq: 0,
                sent_unix_ns: 0,
                axes: vec![],
                buttons: vec![],
            }),
            stop: false.into(),
        });
        let beat = shared.clone();
        let heartbeat = std::thread::Builder::new()
            .name("heartbeat".into())
            .spawn(move || {
                while !beat.stop.load(std::sync::atomic::Ordering::Relaxed) {
                    std::thread::sleep(HEARTBEAT);
                    beat.send();
                }
            })
            .context("starting the console's heartbeat")?;
        Ok(Self {
            decoder: JsDecoder::default(),
            shared,
            heartbeat: Some(heartbeat),
        })
    }
}

impl Write for RemoteDevice {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let mut changed = false;
        {
            let mut s = self.shared.state.lock().unwrap_or_else(|p| p.into_inner());
            self.decoder.push(buf, |e| {
                let n = usize::from(e.number);
                changed |= match e.kind {
                    JsKind::Axis => set(&mut s.axes, n, e.value, remote::message::MAX_AXES),
                    JsKind::Button => set(
                        &mut s.buttons,
                        n,
                        u8::from(e.value != 0),
                        remote::message::MAX_BUTTONS,
                    ),
                };
            });
        }
        if changed {
            self.shared.send();
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for RemoteDevice {
    fn drop(&mut self) {
        self.shared
            .stop
            .store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.heartbeat.take() {
            let _ = t.join();
        }
    }
}

/// Sets `v[n]`, growing `v` with zeros up to it; false past `max`.
fn set<T: Copy + Default>(v: &mut Vec<T>, n: usize, value: T, max: usize) -> bool {
    if n >= max {
        return false;
    }
    if v.len() <= n {
        v.resize(n + 1, T::default());
    }
    v[n] = value;
    true
}
