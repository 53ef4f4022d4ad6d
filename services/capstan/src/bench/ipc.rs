//! `capstan bench ipc`: one-way latency between two processes carrying
//! the real `motor/state` sample, over iceoryx2 (woken by an event, or
//! busy polling) and, in the same run with the same payload size, over a
//! Unix datagram socket and a pipe. The sender is a second `capstan`
//! process (`bench ipc-peer`); it stamps each sample with CLOCK_MONOTONIC
//! just before sending, the receiver subtracts that from its clock on
//! receipt. Then the same figure through the real processes: a board
//! frame read by `motor-io` to the command frame it writes, the
//! controller's answer in between.

use super::host::CpuTimes;
use super::probe::LoopReport;
use super::summary::Summary;
use crate::system;
use anyhow::{bail, Context, Result};
use iceoryx2::service::ipc::Service as Ipc;
use serde::Serialize;
use std::io::{Read, Write};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The transports measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transport {
    /// iceoryx2 publish-subscribe, the receiver asleep on an event listener.
    Iceoryx2Event,
    /// iceoryx2 publish-subscribe, the receiver spinning on `receive`.
    Iceoryx2Poll,
    /// A Unix datagram socket, the receiver blocked in `recv`.
    UnixSocket,
    /// A pipe, the receiver blocked in `read`.
    Pipe,
}

impl Transport {
    const ALL: [Self; 4] = [
        Self::Iceoryx2Event,
        Self::Iceoryx2Poll,
        Self::UnixSocket,
        Self::Pipe,
    ];

    fn name(self) -> &'static str {
        match self {
            Self::Iceoryx2Event => "iceoryx2-event",
            Self::Iceoryx2Poll => "iceoryx2-poll",
            Self::UnixSocket => "unix-socket",
            Self::Pipe => "pipe",
        }
    }
}

#[derive(clap::Args, Debug)]
pub struct IpcArgs {
    /// Samples per transport, after a warm-up of [`WARMUP`].
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u32).range(100..=10_000_000))]
    pub messages: u32,
    /// Samples per second (the board's rate: each sample finds the
    /// receiver idle, as a control cycle does).
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub rate_hz: u32,
    /// Seconds of the live system for the frame-to-command figure (0: skip).
    #[arg(long, default_value_t = 10)]
    pub loop_seconds: u32,
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// The sender's side, run as `capstan bench ipc-peer`.
#[derive(clap::Args, Debug)]
pub struct PeerArgs {
    #[arg(long)]
    transport: Transport,
    #[arg(long)]
    domain: String,
    #[arg(long)]
    messages: u32,
    #[arg(long)]
    rate_hz: u32,
    /// The receiver's socket (unix-socket).
    #[arg(long)]
    socket: Option<PathBuf>,
}

/// Samples sent before the measured ones: connections settle, pages fault in.
const WARMUP: u32 = 200;
/// The payload through the kernel transports: as many bytes as the sample.
const PAYLOAD_BYTES: usize = std::mem::size_of::<msgs::MotorState>();

#[derive(Debug, Serialize)]
struct TransportReport {
    transport: Transport,
    one_way: Summary,
    /// Samples the receiver did not get.
    lost: u64,
    /// CPU time the hypervisor took meanwhile, % (see `host`).
    steal_percent: Option<f64>,
}

pub fn run(args: &IpcArgs) -> Result<()> {
    if let Some(path) = &args.json {
        crate::output::check_writable(path)?;
    }
    let mut reports = vec![];
    for transport in Transport::ALL {
        eprintln!(
            "{}: {} samples at {} Hz...",
            transport.name(),
            args.messages,
            args.rate_hz
        );
        let r = measure(transport, args)?;
        println!(
            "{:15} {}  lost {}  steal {:.0} %",
            transport.name(),
            r.one_way.line(),
            r.lost,
            r.steal_percent.unwrap_or(f64::NAN)
        );
        reports.push(r);
    }
    let p = |t: Transport, f: fn(&Summary) -> u64| {
        reports
            .iter()
            .find(|r| r.transport == t)
            .map(|r| f(&r.one_way) as f64)
    };
    let ratio = |base: Transport, f: fn(&Summary) -> u64| {
        Some(p(base, f)? / p(Transport::Iceoryx2Event, f)?)
    };
    let ratios = serde_json::json!({
        "unix_socket_p99_over_iceoryx2_event_p99": ratio(Transport::UnixSocket, |s| s.p99_ns),
        "pipe_p99_over_iceoryx2_event_p99": ratio(Transport::Pipe, |s| s.p99_ns),
        "unix_socket_p50_over_iceoryx2_event_p50": ratio(Transport::UnixSocket, |s| s.p50_ns),
        "pipe_p50_over_iceoryx2_event_p50": ratio(Transport::Pipe, |s| s.p50_ns),
    });
    println!("baseline / iceoryx2-event: {ratios}");
    let frame_to_command = if args.loop_seconds > 0 {
        let r = through_the_processes(args.loop_seconds)?;
        if let Some(s) = &r.frame_to_command {
            println!(
                "frame in -> command out (motor-io + controller): {}",
                s.line()
            );
        }
        Some(r)
    } else {
        None
    };
    if let Some(path) = &args.json {
        let value = serde_json::json!({
            "bench": "ipc",
            "payload": <msgs::MotorState as msgs::Stamped>::versioned_name(),
            "payload_bytes": PAYLOAD_BYTES,
            "messages": args.messages,
            "rate_hz": args.rate_hz,
            "transports": reports,
            "ratios": ratios,
            "frame_to_command": frame_to_command,
            "machine": super::machine(),
        });
        crate::output::write_json(path, &value)?;
    }
    Ok(())
}

fn measure(transport: Transport, args: &IpcArgs) -> Result<TransportReport> {
    let domain = format!("ipc{}{}", std::process::id(), transport as u8);
    let total = WARMUP + args.messages;
    let mut peer = PeerCommand::new(transport, &domain, total, args.rate_hz);
    let timeout = Duration::from_secs_f64(f64::from(total) / f64::from(args.rate_hz) + 10.0);
    let host = CpuTimes::now();
    let stamps = match transport {
        Transport::Iceoryx2Event | Transport::Iceoryx2Poll => {
            let node = node::open_node(&node::Domain::new(&domain)?, "bench-receiver")?;
            let sub = msgs::subscriber::<msgs::MotorState>(&node, msgs::service::MOTOR_STATE)?;
            let wake = msgs::listener(&node, msgs::service::MOTOR_STATE_READY)?;
            let child = peer.spawn(Stdio::null())?;
            let poll = transport == Transport::Iceoryx2Poll;
            receive_iceoryx2(&sub, &wake, poll, child, total, timeout)?
        }
        Transport::UnixSocket => {
            let dir = system::run_dir(&domain);
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            let path = dir.join("bench.sock");
            let _ = std::fs::remove_file(&path);
            let socket =
                UnixDatagram::bind(&path).with_context(|| format!("binding {}", path.display()))?;
            socket.set_read_timeout(Some(Duration::from_millis(100)))?;
            peer.socket = Some(path.clone());
            let child = peer.spawn(Stdio::null())?;
            let got = receive_bytes(|b| socket.recv(b).map(Some), child, total, timeout);
            let _ = std::fs::remove_file(&path);
            got?
        }
        Transport::Pipe => {
            let mut child = peer.spawn(Stdio::piped())?;
            let mut out = child.stdout.take().context("the peer's stdout")?;
            receive_bytes(
                |b| out.read_exact(b).map(|()| Some(b.len())),
                child,
                total,
                timeout,
            )?
        }
    };
    let lost = u64::from(total).saturating_sub(stamps.len() as u64);
    let one_way = stamps
        .into_iter()
        .filter(|&(seq, _)| seq >= u64::from(WARMUP))
        .map(|(_, ns)| ns)
        .collect();
    Ok(TransportReport {
        transport,
        one_way: Summary::of(one_way).context("no sample arrived")?,
        lost,
        steal_percent: CpuTimes::now().steal_percent_since(&host),
    })
}

/// (seq, one-way ns) per sample received.
type Stamps = Vec<(u64, u64)>;

fn receive_iceoryx2(
    sub: &iceoryx2::port::subscriber::Subscriber<Ipc, msgs::MotorState, ()>,
    wake: &iceoryx2::port::listener::Listener<Ipc>,
    poll: bool,
    mut child: Child,
    total: u32,
    timeout: Duration,
) -> Result<Stamps> {
    let mut stamps = Vec::with_capacity(total as usize);
    let deadline = Instant::now() + timeout;
    while stamps.len() < total as usize && Instant::now() < deadline {
        if !poll {
            // Woken at once by the sender's notification; the timeout only
            // bounds a silent sender.
            let _ = wake.timed_wait(|_| {}, Duration::from_millis(100));
        }
        while let Ok(Some(s)) = sub.receive() {
            let now = node::monotonic_ns();
            stamps.push((s.header.seq, now.saturating_sub(s.header.sample_time_ns)));
        }
        if stamps.len() < total as usize && child.try_wait()?.is_some() {
            break;
        }
    }
    finish(child)?;
    Ok(stamps)
}

fn receive_bytes(
    mut recv: impl FnMut(&mut [u8]) -> std::io::Result<Option<usize>>,
    child: Child,
    total: u32,
    timeout: Duration,
) -> Result<Stamps> {
    let mut stamps = Vec::with_capacity(total as usize);
    let deadline = Instant::now() + timeout;
    let mut buf = [0u8; PAYLOAD_BYTES];
    while stamps.len() < total as usize && Instant::now() < deadline {
        match recv(&mut buf) {
            Ok(Some(n)) if n == PAYLOAD_BYTES => {
                let now = node::monotonic_ns();
                let (seq, sent) = decode(&buf);
                stamps.push((seq, now.saturating_sub(sent)));
            }
            Ok(_) => bail!("a short datagram from the peer"),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            // The pipe's end: the peer finished or died; `finish` says which.
            Err(_) => break,
        }
    }
    finish(child)?;
    Ok(stamps)
}

fn finish(mut child: Child) -> Result<()> {
    let _ = child.kill();
    let status = child.wait()?;
    // Killed after delivering everything is the normal end too.
    if !status.success() && status.code().is_some() {
        bail!("the sending peer failed ({status})");
    }
    Ok(())
}

/// The sample's header in the first 16 bytes (as in its `repr(C)`
/// layout), the rest zero: the kernel copies as many bytes as iceoryx2
/// shares.
fn encode(seq: u64, sent_ns: u64) -> [u8; PAYLOAD_BYTES] {
    let mut b = [0u8; PAYLOAD_BYTES];
    b[..8].copy_from_slice(&seq.to_ne_bytes());
    b[8..16].copy_from_slice(&sent_ns.to_ne_bytes());
    b
}

fn decode(b: &[u8; PAYLOAD_BYTES]) -> (u64, u64) {
    let word = |at: usize| {
        let mut w = [0u8; 8];
        w.copy_from_slice(&b[at..at + 8]);
        u64::from_ne_bytes(w)
    };
    (word(0), word(8))
}

struct PeerCommand {
    transport: Transport,
    domain: String,
    messages: u32,
    rate_hz: u32,
    socket: Option<PathBuf>,
}

impl PeerCommand {
    fn new(transport: Transport, domain: &str, messages: u32, rate_hz: u32) -> Self {
        Self {
            transport,
            domain: domain.into(),
            messages,
            rate_hz,
            socket: None,
        }
    }

    fn spawn(&self, stdout: Stdio) -> Result<Child> {
        let exe = std::env::current_exe().context("finding the capstan binary")?;
        let mut c = Command::new(exe);
        c.args(["bench", "ipc-peer", "--transport", self.transport.name()])
            .args(["--domain", &self.domain])
            .args(["--messages", &self.messages.to_string()])
            .args(["--rate-hz", &self.rate_hz.to_string()])
            .stdin(Stdio::null())
            .stdout(stdout);
        if let Some(p) = &self.socket {
            c.arg("--socket").arg(p);
        }
        c.spawn().context("starting the bench peer")
    }
}

/// `capstan bench ipc-peer`: sends `messages` samples at `rate_hz`.
pub fn peer(args: &PeerArgs) -> Result<()> {
    let period = Duration::from_secs_f64(1.0 / f64::from(args.rate_hz));
    let mut ticker = node::Ticker::new(period);
    let mut send: Box<dyn FnMut(u64) -> Result<()>> = match args.transport {
        Transport::Iceoryx2Event | Transport::Iceoryx2Poll => {
            let node = node::open_node(&node::Domain::new(&args.domain)?, "bench-sender")?;
            let publisher = msgs::publisher::<msgs::MotorState>(&node, msgs::service::MOTOR_STATE)?;
            let notifier = msgs::notifier(&node, msgs::service::MOTOR_STATE_READY)?;
            let notify = args.transport == Transport::Iceoryx2Event;
            // Give the receiver's subscriber time to connect.
            std::thread::sleep(Duration::from_millis(200));
            Box::new(move |seq| {
                let mut m = msgs::MotorState::default();
                m.header.seq = seq;
                m.header.sample_time_ns = node::monotonic_ns();
                publisher
                    .send_copy(m)
                    .map_err(|e| anyhow::anyhow!("sending: {e:?}"))?;
                if notify {
                    notifier
                        .notify()
                        .map_err(|e| anyhow::anyhow!("notifying: {e:?}"))?;
                }
                let _ = &node;
                Ok(())
            })
        }
        Transport::UnixSocket => {
            let path = args
                .socket
                .as_deref()
                .context("--socket: the receiver's socket")?;
            let socket = connect(path)?;
            Box::new(move |seq| {
                socket.send(&encode(seq, node::monotonic_ns()))?;
                Ok(())
            })
        }
        Transport::Pipe => {
            let mut out = std::io::stdout().lock();
            Box::new(move |seq| {
                out.write_all(&encode(seq, node::monotonic_ns()))?;
                out.flush()?;
                Ok(())
            })
        }
    };
    for seq in 0..u64::from(args.messages) {
        send(seq)?;
        ticker.wait();
    }
    Ok(())
}

fn connect(path: &Path) -> Result<UnixDatagram> {
    let socket = UnixDatagram::unbound()?;
    socket
        .connect(path)
        .with_context(|| format!("connecting to {}", path.display()))?;
    Ok(socket)
}

/// The live system (the mixed scheme) for `seconds`, watched on
/// `motor/state`.
fn through_the_processes(seconds: u32) -> Result<LoopReport> {
    let domain = format!("ipcloop{}", std::process::id());
    let mut run = super::LiveRun::start(&domain, control::Scheme::Mixed, super::Beside::Nothing)?;
    let report = run.watch(Duration::from_secs(u64::from(seconds)))?;
    run.stop();
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kernel_payload_carries_the_header_in_the_samples_layout() {
        let b = encode(42, 1_234_567);
        assert_eq!(decode(&b), (42, 1_234_567));
        assert_eq!(b.len(), std::mem::size_of::<msgs::MotorState>());
        assert_eq!(std::mem::offset_of!(msgs::MotorState, header), 0);
        assert_eq!(std::mem::offset_of!(msgs::Header, sample_time_ns), 8);
    }
}
