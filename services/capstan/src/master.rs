//! The simulated master device on a thread of its own: it opens the FIFO
//! that the teleop process reads as its joystick, reports the stick as a
//! device does on open, then plays each run's operator trace from that
//! run's time 0, unplugging for a while mid-run when asked.

use anyhow::{bail, Context, Result};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::time::{Duration, Instant};
use teleop::replay::{self, Replay};

/// How long the teleop process gets to open its end of the FIFO.
const OPEN_WITHIN: Duration = Duration::from_secs(10);

/// The device pulled out at `at_s` of the trace, back `for_s` later.
#[derive(Debug, Clone, Copy)]
pub struct Unplug {
    pub at_s: f64,
    pub for_s: f64,
}

/// One run's playing: the trace's time 0 and where it stops.
#[derive(Debug, Clone, Copy)]
pub struct Play {
    pub start: Instant,
    pub until_s: f64,
    pub unplug: Option<Unplug>,
}

pub struct SimulatedMaster {
    plays: Option<Sender<Play>>,
    done: Receiver<Result<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl SimulatedMaster {
    /// Opens `fifo` (once the teleop process reads it) and waits for runs.
    pub fn spawn(fifo: PathBuf, replay: Replay) -> Result<Self> {
        let (plays, wanted) = channel::<Play>();
        let (report, done) = channel();
        let thread = std::thread::Builder::new()
            .name("simulated-master".into())
            .spawn(move || {
                let outcome = serve(&fifo, replay, &wanted, &report);
                let _ = report.send(outcome);
            })
            .context("starting the simulated master device")?;
        Ok(Self {
            plays: Some(plays),
            done,
            thread: Some(thread),
        })
    }

    /// Plays a run; [`SimulatedMaster::finished`] says when it ended.
    pub fn play(&self, play: Play) -> Result<()> {
        match self.plays.as_ref().map(|p| p.send(play)) {
            Some(Ok(())) => Ok(()),
            _ => bail!("the simulated master device stopped: {}", self.failure()),
        }
    }

    /// Whether the run under way ended, and how.
    pub fn finished(&self) -> Option<Result<()>> {
        self.done.try_recv().ok()
    }

    fn failure(&self) -> String {
        match self.done.try_recv() {
            Ok(Err(e)) => format!("{e:#}"),
            _ => "it ended".into(),
        }
    }
}

impl Drop for SimulatedMaster {
    fn drop(&mut self) {
        self.plays.take();
        // The thread ends at its next wait for a run; one blocked in the
        // FIFO's open ends with the process.
        if let Some(t) = self.thread.take().filter(|t| t.is_finished()) {
            let _ = t.join();
        }
    }
}

fn serve(
    fifo: &Path,
    mut replay: Replay,
    wanted: &Receiver<Play>,
    report: &Sender<Result<()>>,
) -> Result<()> {
    let mut device = open(fifo)?;
    device.write_all(&replay.opening_at(0.0))?;
    while let Ok(play) = wanted.recv() {
        replay.rewind();
        match play_run(fifo, device, &mut replay, play) {
            Ok(d) => {
                device = d;
                let _ = report.send(Ok(()));
            }
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

fn play_run(fifo: &Path, mut device: File, replay: &mut Replay, play: Play) -> Result<File> {
    let write = |d: &mut File, r: &mut Replay, until_s| {
        replay::play(d, r, play.start, until_s)
            .with_context(|| format!("writing to the master device {}", fifo.display()))
    };
    if let Some(u) = play.unplug {
        write(&mut device, replay, u.at_s)?;
        // Closing the writer is what the reader sees of an unplug: EOF.
        drop(device);
        let back_s = u.at_s + u.for_s;
        let back = play.start + Duration::from_secs_f64(back_s);
        std::thread::sleep(back.saturating_duration_since(Instant::now()));
        device = open(fifo)?;
        replay.skip_to(back_s);
        device.write_all(&replay.opening_at(back_s))?;
    }
    write(&mut device, replay, play.until_s)?;
    Ok(device)
}

/// `capstan teleop --play TRACE`: the simulated master device as a
/// process of its own (the sim deployment's), playing the trace from a
/// second after the device opens, again and again with `repeat`. A teleop
/// process that restarts is a reader gone: the device is opened again.
pub fn play_forever(fifo: &Path, mut replay: Replay, repeat: bool) -> Result<()> {
    // Under systemd: READY once the device is open, the watchdog fed by
    // each event written (the trace sends one every 10 ms or so).
    let mut watchdog = node::Watchdog::from_env();
    loop {
        let mut device = open(fifo)?;
        device.write_all(&replay.opening_at(0.0))?;
        node::systemd::notify_ready();
        eprintln!("playing to {}", fifo.display());
        loop {
            replay.rewind();
            let start = Instant::now() + Duration::from_secs(1);
            let fed = || watchdog.tick();
            match replay::play_with(&mut device, &mut replay, start, f64::INFINITY, fed) {
                Ok(_) if repeat => continue,
                Ok(_) => return Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
                    eprintln!("{}: the reader went away; opening it again", fifo.display());
                    break;
                }
                Err(e) => return Err(e).context(format!("writing to {}", fifo.display())),
            }
        }
    }
}

/// `capstan teleop --play TRACE --remote ...`: the simulated master device
/// on a console, playing to the system's gateway; a cut network is the
/// gateway's to notice (the tip holds), and play goes on through it.
pub fn play_remote(link: &crate::remote::Link, mut replay: Replay, repeat: bool) -> Result<()> {
    let mut device = crate::remote::RemoteDevice::open(link)?;
    device.write_all(&replay.opening_at(0.0))?;
    eprintln!("playing to the gateway");
    loop {
        replay.rewind();
        let start = Instant::now() + Duration::from_secs(1);
        replay::play(&mut device, &mut replay, start, f64::INFINITY)?;
        if !repeat {
            return Ok(());
        }
    }
}

/// Opens the FIFO for writing once its reader has, its writes blocking
/// as a device's do.
pub(crate) fn open(fifo: &Path) -> Result<File> {
    node::fifo::open_writer(fifo, OPEN_WITHIN, true).with_context(|| {
        format!(
            "opening the master device {} (is the teleop process reading it?)",
            fifo.display()
        )
    })
}
