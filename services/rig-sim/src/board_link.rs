//! The emulated motor board's wire: the pseudo-terminal, its frames in and
//! out, a pulled cable and a noisy line. The board's logic and the plant it
//! drives are the core's (`rig.rs`).

use anyhow::{Context, Result};
use board::{BoardState, FrameDecoder, Message, MAX_WIRE};
use node::Bounded;
use serialport::{SerialPort, TTYPort};
use std::io::{ErrorKind, Read, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// What went wrong on the link, for the log at exit.
#[derive(Debug, Default, Clone, Copy)]
pub struct LinkStats {
    pub frames_in: u64,
    pub bad_frames_in: u64,
    /// State frames dropped because nobody read the port.
    pub frames_dropped: u64,
    /// State frames the line-noise fault knob corrupted on purpose.
    pub frames_corrupted: u64,
    /// Times the client went away and a fresh pseudo-terminal replaced the
    /// old one (as a USB adapter's tty is freed when it is closed).
    pub reattached: u64,
    /// Times the cable was pulled on request (`sim/fault`).
    pub unplugged: u64,
}

/// A fault knob: flips one random bit in this share of the state frames,
/// as a noisy RS-232 line would.
#[derive(Debug, Clone)]
pub struct LineNoise {
    pub per_mille: u16,
    rng: rand_chacha::ChaCha8Rng,
}

impl LineNoise {
    pub fn new(per_mille: u16, seed: u64) -> Self {
        use rand::SeedableRng;
        Self {
            per_mille,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// Maybe corrupts `frame`; true if it did.
    fn apply(&mut self, frame: &mut [u8]) -> bool {
        use rand::Rng;
        if frame.is_empty() || self.rng.gen_range(0..1000) >= u32::from(self.per_mille) {
            return false;
        }
        let byte = self.rng.gen_range(0..frame.len());
        frame[byte] ^= 1 << self.rng.gen_range(0..8);
        true
    }
}

pub struct BoardLink {
    /// `None` while the cable is pulled (`unplugged_until`).
    master: Option<TTYPort>,
    unplugged_until: Option<Duration>,
    link: PathBuf,
    decoder: FrameDecoder,
    stats: LinkStats,
    noise: Option<LineNoise>,
    /// A client has written to this pseudo-terminal: when it goes, the
    /// next one gets a fresh pair.
    client_seen: bool,
}

/// A fresh PTY pair with `link` pointing at its slave; the master.
fn attach(link: &Path) -> Result<TTYPort> {
    let (mut master, mut slave) = TTYPort::pair().context("creating the pseudo-terminal pair")?;
    master.set_timeout(Duration::ZERO)?;
    // The client (motor-io) opens the slave path exclusively.
    slave.set_exclusive(false)?;
    let slave_path = slave.name().context("the pseudo-terminal has no name")?;
    if link.symlink_metadata().is_ok() {
        std::fs::remove_file(link).with_context(|| format!("replacing {}", link.display()))?;
    }
    std::os::unix::fs::symlink(&slave_path, link)
        .with_context(|| format!("linking {} to {slave_path}", link.display()))?;
    Ok(master)
}

impl BoardLink {
    /// Creates the PTY pair and points `link` at its slave.
    pub fn open(link: &Path) -> Result<Self> {
        let master = attach(link)?;
        Ok(Self {
            master: Some(master),
            unplugged_until: None,
            link: link.into(),
            decoder: FrameDecoder::new(),
            stats: LinkStats::default(),
            noise: None,
            client_seen: false,
        })
    }

    pub fn with_line_noise(mut self, noise: LineNoise) -> Self {
        self.noise = (noise.per_mille > 0).then_some(noise);
        self
    }

    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// Pulls the cable at `now` for `span`: the port disappears (the
    /// client's reads fail), the board hears nothing and relaxes on its
    /// heartbeat timeout; then a fresh port appears at the same path.
    pub fn unplug(&mut self, now: Duration, span: Duration) {
        self.master = None;
        self.unplugged_until = Some(now + span);
        self.stats.unplugged += 1;
        if let Err(e) = std::fs::remove_file(&self.link) {
            tracing::warn!("removing {}: {e}", self.link.display());
        }
        tracing::warn!(link = %self.link.display(), for_s = span.as_secs_f64(), "the serial cable is pulled");
    }

    fn replug_when_due(&mut self, now: Duration) {
        if self.unplugged_until.is_none_or(|t| now < t) {
            return;
        }
        match attach(&self.link) {
            Ok(master) => {
                (self.master, self.unplugged_until) = (Some(master), None);
                self.client_seen = false;
                tracing::info!(link = %self.link.display(), "the serial cable is back");
            }
            Err(e) => {
                tracing::error!("plugging the cable back: {e:#}; trying again");
                self.unplugged_until = Some(now + Duration::from_millis(100));
            }
        }
    }

    /// The frames that came from the client since the last read, into
    /// `messages` (the cable plugged back first, when its time is due).
    pub fn read(&mut self, now: Duration, messages: &mut Bounded<Message>) {
        self.replug_when_due(now);
        self.read_commands(messages);
    }

    fn read_commands(&mut self, messages: &mut Bounded<Message>) {
        let mut buf = [0u8; 1024];
        loop {
            let Some(master) = self.master.as_mut() else {
                return; // unplugged
            };
            match master.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => {
                    self.client_seen = true;
                    let stats = &mut self.stats;
                    self.decoder.push_all(&buf[..n], |r| match r {
                        Ok(msg) => {
                            stats.frames_in += 1;
                            messages.push_newest(msg);
                        }
                        Err(_) => stats.bad_frames_in += 1,
                    });
                }
                Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => break,
                // No client attached (EIO): nothing to read. One that was
                // here left its exclusive lock on the slave, which a
                // restarted client (not root) cannot break: a fresh pair.
                Err(_) => {
                    if std::mem::take(&mut self.client_seen) {
                        self.reattach();
                    }
                    break;
                }
            }
        }
    }

    fn reattach(&mut self) {
        match attach(&self.link) {
            Ok(master) => {
                self.master = Some(master);
                self.stats.reattached += 1;
                tracing::info!(link = %self.link.display(), "the client left: a fresh pseudo-terminal for the next");
            }
            Err(e) => tracing::error!("replacing the pseudo-terminal: {e:#}"),
        }
    }

    /// Sends one state frame (through the line's noise, when it has any).
    pub fn send(&mut self, frame: &BoardState) {
        let msg = Message::State(*frame);
        let mut out = [0u8; MAX_WIRE];
        let n = board::encode(&msg, &mut out);
        if let Some(noise) = &mut self.noise {
            if noise.apply(&mut out[..n]) {
                self.stats.frames_corrupted += 1;
            }
        }
        let Some(master) = self.master.as_mut() else {
            return; // unplugged: nobody hears it
        };
        if master.write_all(&out[..n]).is_err() {
            self.stats.frames_dropped += 1;
        }
    }

    /// Removes the link.
    pub fn close(self) {
        let _ = std::fs::remove_file(&self.link);
    }
}
