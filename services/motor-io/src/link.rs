//! The serial side: frames in and out (the codec converts between the
//! board's counts and SI units).

use anyhow::{Context, Result};
use board::{AxisOrder, BoardState, FrameDecoder, Message, MAX_WIRE};
use std::io::ErrorKind;
use std::path::{Path, PathBuf};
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
        // The third axis is not used: unpowered.
        let mut axes = [AxisOrder::Off; board::AXES];
        for (a, o) in axes.iter_mut().zip(&out.axes) {
            *a = AxisOrder::Position(*o);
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

/// How often a lost link is tried again.
const RECONNECT_EVERY: Duration = Duration::from_millis(100);

/// The board's port, open or being reopened: a pulled cable or a lost
/// adapter is retried every [`RECONNECT_EVERY`] while the loop (and the
/// watchdog) goes on; the board is what is gone, and a restart of this
/// process would not help (systemd would give up after a few).
pub struct Port {
    path: PathBuf,
    baud: u32,
    link: Option<BoardLink>,
    /// When the link was lost, and how many reopenings were tried since.
    lost: Option<(Instant, u64)>,
}

impl Port {
    pub fn open(path: &Path, baud: u32) -> Result<Self> {
        Ok(Self {
            path: path.to_path_buf(),
            baud,
            link: Some(BoardLink::open(path, baud)?),
            lost: None,
        })
    }

    /// The link while it is up.
    pub fn link(&mut self) -> Option<&mut BoardLink> {
        self.link.as_mut()
    }

    /// The link failed (`why`): reopen it from the next attempt on.
    pub fn lose(&mut self, why: &anyhow::Error) {
        tracing::warn!("the board's link failed ({why:#}); reconnecting");
        self.link = None;
        self.lost = Some((Instant::now(), 0));
    }

    /// One reopening, after waiting [`RECONNECT_EVERY`]; true once the
    /// link is back. False also when told to stop while waiting.
    pub fn reopen(&mut self, node: &node::IpcNode) -> bool {
        let (since, attempts) = self.lost.get_or_insert((Instant::now(), 0));
        if !node::keep_running(node, RECONNECT_EVERY) {
            return false;
        }
        *attempts += 1;
        match BoardLink::open(&self.path, self.baud) {
            Ok(l) => {
                tracing::info!(
                    after_s = since.elapsed().as_secs_f64(),
                    attempt = *attempts,
                    "the board's link is back"
                );
                (self.link, self.lost) = (Some(l), None);
                true
            }
            // Once a second, not every attempt.
            Err(e) if *attempts % 10 == 1 => {
                tracing::warn!("{e:#}; trying again");
                false
            }
            Err(_) => false,
        }
    }
}
