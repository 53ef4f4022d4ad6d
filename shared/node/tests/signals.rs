//! `keep_running` against real signals, in a process of its own (a SIGTERM
//! here must not reach another test's node).

use std::time::{Duration, Instant};

extern "C" fn ignore(_: libc::c_int) {}

/// Sends `signal` to this thread after `after`, from another thread.
fn signal_me(signal: libc::c_int, after: Duration) -> std::thread::JoinHandle<()> {
    // SAFETY: pthread_self has no preconditions.
    let me = unsafe { libc::pthread_self() } as usize;
    std::thread::spawn(move || {
        std::thread::sleep(after);
        // SAFETY: `me` is the test's thread, alive: it waits for us.
        unsafe { libc::pthread_kill(me as libc::pthread_t, signal) };
    })
}

#[test]
fn another_signal_does_not_stop_the_loop_and_sigterm_does() {
    let domain = node::Domain::new(&format!("sig{}", std::process::id())).unwrap();
    let n = node::open_node(&domain, "signals").unwrap();
    // The first wait installs iceoryx2's handlers for SIGINT and SIGTERM.
    assert!(node::keep_running(&n, Duration::ZERO));
    // A signal with a handler (as SIGCONT after SIGSTOP) cuts the sleep
    // short: `Node::wait` fails with `Interrupt`, and that is no stop.
    // SAFETY: a handler that does nothing, installed without SA_RESTART.
    unsafe { libc::signal(libc::SIGUSR1, ignore as *const () as libc::sighandler_t) };
    let sender = signal_me(libc::SIGUSR1, Duration::from_millis(50));
    let start = Instant::now();
    assert!(node::keep_running(&n, Duration::from_secs(5)));
    assert!(
        start.elapsed() < Duration::from_secs(4),
        "the sleep was cut short"
    );
    assert!(n.wait(Duration::ZERO).is_ok(), "nothing left pending");
    sender.join().unwrap();
    // SIGTERM during a wait: the wait is cut short, and this call or the
    // next says stop.
    let sender = signal_me(libc::SIGTERM, Duration::from_millis(50));
    let stopped =
        !node::keep_running(&n, Duration::from_secs(5)) || !node::keep_running(&n, Duration::ZERO);
    assert!(stopped, "SIGTERM stops the loop");
    sender.join().unwrap();
}
