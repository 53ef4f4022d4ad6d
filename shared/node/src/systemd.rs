//! systemd readiness and watchdog. Both are no-ops without `NOTIFY_SOCKET`,
//! so services run unchanged outside systemd. The watchdog is pinged from
//! the service's own loop: a hung loop stops the pings and systemd restarts
//! the service.

use std::time::{Duration, Instant};

/// Tells systemd the service is ready (after its ports exist).
pub fn notify_ready() {
    if let Err(e) = sd_notify::notify(&[sd_notify::NotifyState::Ready]) {
        tracing::warn!("sd_notify READY failed: {e}");
    }
}

/// Pings the systemd watchdog at half its interval, from the caller's loop.
#[derive(Debug)]
pub struct Watchdog {
    period: Option<Duration>,
    last: Instant,
}

impl Watchdog {
    /// Reads `WATCHDOG_USEC` (set by systemd with `WatchdogSec=`).
    pub fn from_env() -> Self {
        Self {
            period: sd_notify::watchdog_enabled().map(|d| d / 2),
            last: Instant::now(),
        }
    }

    pub fn enabled(&self) -> bool {
        self.period.is_some()
    }

    /// Call every loop iteration; sends a ping when one is due.
    pub fn tick(&mut self) {
        let Some(period) = self.period else {
            return;
        };
        if self.last.elapsed() >= period {
            self.last = Instant::now();
            if let Err(e) = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]) {
                tracing::warn!("sd_notify WATCHDOG failed: {e}");
            }
        }
    }
}
