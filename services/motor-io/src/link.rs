//! The serial side: frames in and out, and the conversions between board
//! counts and SI units.

use anyhow::{Context, Result};
use board::scale;
use board::{AxisMode, AxisSetpoint, BoardState, FrameDecoder, Message, MAX_WIRE};
use std::io::ErrorKind;
use std::path::Path;
use std::time::{Duration, Instant};

/// A read waits at most this long for the board (it sends every 1 ms).
const READ_TIMEOUT: Duration = Duration::from_millis(5);

pub struct BoardLink {
    port: Box<dyn serialport::SerialPort>,
    decoder: FrameDecoder,
    /// The newest state frame decoded and not yet handed out.
    newest: Option<BoardState>,
    seq: u16,
}

impl BoardLink {
    pub fn open(path: &Path, baud: u32) -> Result<Self> {
        let port = serialport::new(path.to_string_lossy(), baud)
            .timeout(READ_TIMEOUT)
            .open()
            .with_context(|| format!("opening the board's serial port {}", path.display()))?;
        port.clear(serialport::ClearBuffer::Input)
            .with_context(|| format!("flushing {}", path.display()))?;
        Ok(Self {
            port,
            decoder: FrameDecoder::new(),
            newest: None,
            seq: 0,
        })
    }

    pub fn stats(&self) -> board::DecodeStats {
        self.decoder.stats()
    }

    /// The next state frame; `None` when the board stayed silent for the
    /// read timeout. Stale frames queued behind the newest are dropped.
    pub fn next_state(&mut self) -> Result<Option<BoardState>> {
        let mut buf = [0u8; 512];
        while self.newest.is_none() {
            let n = match self.port.read(&mut buf) {
                Ok(n) => n,
                // A signal (SIGTERM) interrupts the read: let the caller look.
                Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::Interrupted) => {
                    return Ok(None)
                }
                Err(e) => return Err(e).context("reading the board"),
            };
            let newest = &mut self.newest;
            self.decoder.push_all(&buf[..n], |r| {
                if let Ok(Message::State(s)) = r {
                    *newest = Some(s);
                }
            });
        }
        Ok(self.newest.take())
    }

    pub fn send_command(&mut self, out: &guard::Output) -> Result<()> {
        self.seq = self.seq.wrapping_add(1);
        let mut axes = [AxisSetpoint::default(); board::AXES];
        for (a, o) in axes.iter_mut().zip(&out.axes) {
            *a = AxisSetpoint {
                mode: AxisMode::Position,
                value: saturating_i32(scale::encoder_count(o.position_m)),
                // The guard has clamped it; saturate rather than wrap.
                load_ff_mn: (o.tension_ff_n * 1e3)
                    .round()
                    .clamp(f64::from(i16::MIN), f64::from(i16::MAX))
                    as i16,
            };
        }
        let mut bytes = [0u8; MAX_WIRE];
        let n = board::encode(
            &Message::Command {
                seq: self.seq,
                axes,
            },
            &mut bytes,
        );
        self.port
            .write_all(&bytes[..n])
            .context("writing to the board")
    }
}

/// A count for the wire's 32 bits: the guard has clamped the position, so
/// this only keeps a wrap from ever reaching the board.
fn saturating_i32(count: i64) -> i32 {
    count.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
}

/// How often a lost link is tried again.
const RECONNECT_EVERY: Duration = Duration::from_millis(100);

/// Reopens the board's port every [`RECONNECT_EVERY`] until it opens, the
/// watchdog fed meanwhile (the loop is alive, only the board is not: a
/// restart would not help, and systemd would give up after a few);
/// `None` when told to stop.
pub fn reconnect(
    node: &iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
    port: &std::path::Path,
    baud: u32,
    watchdog: &mut node::Watchdog,
) -> Option<BoardLink> {
    let since = Instant::now();
    for attempt in 1u64.. {
        if !node::keep_running(node, RECONNECT_EVERY) {
            return None;
        }
        watchdog.tick();
        match BoardLink::open(port, baud) {
            Ok(l) => {
                tracing::info!(
                    after_s = since.elapsed().as_secs_f64(),
                    attempt,
                    "the board's link is back"
                );
                return Some(l);
            }
            // Once a second, not every attempt.
            Err(e) if attempt % 10 == 1 => tracing::warn!("{e:#}; trying again"),
            Err(_) => {}
        }
    }
    None
}
