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
    // SIGTERM during a wait, followed at once by SIGCONT as systemd sends
    // them: the wait is cut short, and the loop stops for good (a stop
    // read once is not used up, nor overwritten by the SIGCONT).
    // SAFETY: pthread_self has no preconditions; `me` waits below.
    let me = unsafe { libc::pthread_self() } as usize;
    let sender = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(50));
        for signal in [libc::SIGTERM, libc::SIGCONT] {
            // SAFETY: `me` is the test's thread, alive.
            unsafe { libc::pthread_kill(me as libc::pthread_t, signal) };
        }
    });
    let start = Instant::now();
    assert!(
        !node::keep_running(&n, Duration::from_secs(5)),
        "SIGTERM stops the loop"
    );
    assert!(start.elapsed() < Duration::from_secs(4), "at once");
    sender.join().unwrap();
    assert!(
        !node::keep_running(&n, Duration::ZERO),
        "and it stays stopped"
    );
}

/// Where the child below runs: a test of this binary, alone.
const CHILD: &str = "CAPSTAN_SIGNALS_CHILD";

/// In a child process only: opens a node, aborts itself as systemd's
/// watchdog would (SIGABRT from outside), then loops for 2 s.
#[test]
fn child_aborted_from_outside() {
    if std::env::var_os(CHILD).is_none() {
        return;
    }
    // No core file in the test's folder.
    let none = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: a valid rlimit.
    unsafe { libc::setrlimit(libc::RLIMIT_CORE, &none) };
    let domain = node::Domain::new(&format!("abrt{}", std::process::id())).unwrap();
    let n = node::open_node(&domain, "aborted").unwrap();
    assert!(node::keep_running(&n, Duration::ZERO));
    // SAFETY: a signal to this process.
    unsafe { libc::kill(libc::getpid(), libc::SIGABRT) };
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(2) && node::keep_running(&n, Duration::ZERO) {}
}

/// A watchdog's SIGABRT ends the process (iceoryx2 would capture it, and
/// a hung service that is continued would carry on).
#[test]
fn sigabrt_ends_a_service() {
    use std::os::unix::process::ExitStatusExt;
    let status = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "child_aborted_from_outside",
            "--test-threads",
            "1",
        ])
        .env(CHILD, "1")
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert_eq!(status.signal(), Some(libc::SIGABRT), "{status:?}");
}
