//! The signals a service answers, owned here rather than by iceoryx2.
//!
//! iceoryx2 0.10 captures every non-fatal signal into one "last signal"
//! slot on first use. Two consequences for a process that commands a
//! motor: SIGABRT, which systemd's watchdog sends to a hung service, is
//! swallowed, so a stopped process that is continued carries on commanding
//! until the stop timeout kills it (seen: a controller resumed for 5 s after
//! its watchdog abort); and a stop request read once is gone, or is
//! overwritten by the SIGCONT systemd sends right after SIGTERM. So:
//! SIGTERM and SIGINT set a latch that stays set; SIGABRT and SIGQUIT get
//! their default action back (end, with a core dump), and so do the job
//! control signals (Ctrl-Z stops a tool run from a terminal, as any other).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Once;

static STOP_REQUESTED: AtomicBool = AtomicBool::new(false);
static INSTALL: Once = Once::new();

/// The signals whose default action iceoryx2 would take away.
const DEFAULT_ACTION: [libc::c_int; 5] = [
    libc::SIGABRT,
    libc::SIGQUIT,
    libc::SIGTSTP,
    libc::SIGTTIN,
    libc::SIGTTOU,
];

extern "C" fn request_stop(_: libc::c_int) {
    STOP_REQUESTED.store(true, Ordering::SeqCst);
}

/// True once SIGTERM or SIGINT arrived (after [`install`]); it stays true.
pub fn stop_requested() -> bool {
    STOP_REQUESTED.load(Ordering::SeqCst)
}

/// Installs the handlers, once per process. iceoryx2's own handlers are set
/// up first (their first use would otherwise replace these later).
pub fn install() {
    INSTALL.call_once(|| {
        // Creates iceoryx2's handler singleton: it captures the signals
        // from now on, and the lines below take back those that matter.
        let _ = iceoryx2_bb_posix::signal::SignalHandler::call_and_fetch(|| {});
        set_action(
            libc::SIGTERM,
            request_stop as *const () as libc::sighandler_t,
        );
        set_action(
            libc::SIGINT,
            request_stop as *const () as libc::sighandler_t,
        );
        for signal in DEFAULT_ACTION {
            set_action(signal, libc::SIG_DFL);
        }
    });
}

fn set_action(signal: libc::c_int, handler: libc::sighandler_t) {
    // SAFETY: a zeroed sigaction is valid; the handler only stores to an
    // atomic (async-signal-safe), or is SIG_DFL. No SA_RESTART, so a stop
    // request cuts a sleep short.
    unsafe {
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = handler;
        libc::sigemptyset(&mut action.sa_mask);
        libc::sigaction(signal, &action, std::ptr::null_mut());
    }
}
