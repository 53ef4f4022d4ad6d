//! `capstan teleop --keys`: the terminal as the master device, for a
//! developer with no stick. The terminal is put in raw mode (restored on
//! every way out), each key becomes the `js_event`s the teleop process's
//! device would send (`teleop::keys`), written to the FIFO it reads.

use anyhow::{bail, Context, Result};
use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::time::{Duration, Instant};
use teleop::keys::Keyboard;

/// How often arrows let go and an idle deadman is checked.
const TICK: Duration = Duration::from_millis(10);
/// Ctrl-C in raw mode is a byte, not a signal; `q` quits too.
const QUIT: [u8; 2] = [0x03, b'q'];

const HELP: &str = "capstan teleop --keys: space holds the deadman (press again, or any \
other key, to let go), arrows move, c clutches, m switches the mode, q quits.\r\n\
Enable teleop first: capstan teleop enable\r\n";

pub fn run(fifo: &mut impl Write, device: &str, mapping: &teleop::Mapping) -> Result<()> {
    let stdin = std::io::stdin();
    let raw = RawTerminal::enter(stdin.as_raw_fd())?;
    let mut keyboard = Keyboard::new(mapping);
    let mut out = Vec::new();
    let opening: Vec<u8> = keyboard
        .opening()
        .iter()
        .flat_map(|e| e.to_bytes())
        .collect();
    fifo.write_all(&opening)
        .with_context(|| format!("writing to {}", device))?;
    print!("{HELP}");
    std::io::stdout().flush()?;
    let start = Instant::now();
    let mut buf = [0u8; 64];
    loop {
        let now_s = start.elapsed().as_secs_f64();
        out.clear();
        if node::event::wait_readable(raw.fd, TICK) {
            let n = std::io::stdin().lock().read(&mut buf)?;
            if n == 0 || buf[..n].iter().any(|b| QUIT.contains(b)) {
                break;
            }
            keyboard.push(&buf[..n], now_s, |e| out.extend(e.to_bytes()));
        }
        keyboard.tick(now_s, |e| out.extend(e.to_bytes()));
        if !out.is_empty() {
            fifo.write_all(&out)
                .with_context(|| format!("writing to {} (did teleop stop?)", device))?;
        }
    }
    drop(raw);
    println!("keys released: the deadman is let go as the device closes");
    Ok(())
}

/// The terminal in raw mode while this lives.
struct RawTerminal {
    fd: i32,
    saved: libc::termios,
}

impl RawTerminal {
    fn enter(fd: i32) -> Result<Self> {
        // SAFETY: `termios` is plain data; tcgetattr fills it.
        let mut saved: libc::termios = unsafe { std::mem::zeroed() };
        // SAFETY: `fd` is open; `saved` is a valid termios to fill.
        if unsafe { libc::tcgetattr(fd, &mut saved) } != 0 {
            bail!("--keys needs a terminal on standard input (it is not one)");
        }
        let mut raw = saved;
        // SAFETY: `raw` is a valid termios; cfmakeraw only edits it.
        unsafe { libc::cfmakeraw(&mut raw) };
        // Keep output's newline handling: messages print as lines.
        raw.c_oflag |= libc::OPOST;
        // SAFETY: `fd` is a terminal (tcgetattr succeeded); `raw` is valid.
        if unsafe { libc::tcsetattr(fd, libc::TCSANOW, &raw) } != 0 {
            return Err(std::io::Error::last_os_error()).context("setting the terminal raw");
        }
        Ok(Self { fd, saved })
    }
}

impl Drop for RawTerminal {
    fn drop(&mut self) {
        // SAFETY: restores the settings read from the same descriptor.
        unsafe { libc::tcsetattr(self.fd, libc::TCSANOW, &self.saved) };
    }
}
