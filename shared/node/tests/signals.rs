//! `keep_running` against real signals, in a process of its own (a SIGTERM
//! here must not reach another test's node).

use std::time::{Duration, Instant};

extern "C" fn ignore(_: libc::c_int) {}

/// Sends `signals` to this thread, one right after another, after `after`,
/// from another thread.
fn signal_me(signals: &'static [libc::c_int], after: Duration) -> std::thread::JoinHandle<()> {
    // SAFETY: pthread_self has no preconditions.
    let me = unsafe { libc::pthread_self() } as usize;
    std::thread::spawn(move || {
        std::thread::sleep(after);
        for &signal in signals {
            // SAFETY: `me` is the test's thread, alive: it waits for us.
            unsafe { libc::pthread_kill(me as libc::pthread_t, signal) };
        }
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
    let sender = signal_me(&[libc::SIGUSR1], Duration::from_millis(50));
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
    let sender = signal_me(&[libc::SIGTERM, libc::SIGCONT], Duration::from_millis(50));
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

/// Where the children below run (a test of this binary, alone): which one.
const CHILD: &str = "CAPSTAN_SIGNALS_CHILD";

/// This binary again, running only `child_with_a_node` as `mode`.
fn child(mode: &str) -> std::process::Command {
    let mut command = std::process::Command::new(std::env::current_exe().unwrap());
    command
        .args(["--exact", "child_with_a_node", "--ignored", "--nocapture"])
        .args(["--test-threads", "1"])
        .env(CHILD, mode);
    command
}

/// Not a test of its own: the child process the tests above start. It
/// opens a node and runs a service's loop for up to 5 s; "abort" first
/// aborts itself as systemd's watchdog would (SIGABRT from outside),
/// "loop" says "ready" and waits for its parent's signals.
#[test]
#[ignore = "the other tests' child process, run by them with --ignored"]
fn child_with_a_node() {
    let mode = std::env::var_os(CHILD).expect("run as a child, with CAPSTAN_SIGNALS_CHILD set");
    // No core file in the test's folder.
    let none = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: a valid rlimit.
    unsafe { libc::setrlimit(libc::RLIMIT_CORE, &none) };
    let domain = node::Domain::new(&format!("child{}", std::process::id())).unwrap();
    let n = node::open_node(&domain, "child").unwrap();
    assert!(node::keep_running(&n, Duration::ZERO));
    if mode == "abort" {
        // SAFETY: a signal to this process.
        unsafe { libc::kill(libc::getpid(), libc::SIGABRT) };
    } else {
        println!("ready");
    }
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(5)
        && node::keep_running(&n, Duration::from_millis(1))
    {}
}

/// A watchdog's SIGABRT ends the process (iceoryx2 would capture it, and
/// a hung service that is continued would carry on).
#[test]
fn sigabrt_ends_a_service() {
    use std::os::unix::process::ExitStatusExt;
    let status = child("abort")
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert_eq!(status.signal(), Some(libc::SIGABRT), "{status:?}");
}

/// Ctrl-Z (SIGTSTP) stops a service run from a terminal, as any program,
/// and SIGCONT and SIGTERM then end it normally (iceoryx2 would capture
/// SIGTSTP).
#[test]
fn job_control_stops_a_service() {
    use std::io::BufRead;
    use std::os::unix::process::CommandExt;
    // A group of its own, with its parent (this test) outside it in the
    // same session: the kernel drops job control stops to a group with no
    // such parent (orphaned), as CI's run in the background is.
    let mut running = child("loop")
        .process_group(0)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Read to the end: a closed pipe would fail the child's own output.
    let mut out = std::io::BufReader::new(running.stdout.take().unwrap()).lines();
    assert!(
        out.by_ref()
            .map_while(Result::ok)
            .any(|l| l.ends_with("ready")),
        "the child opened its node"
    );
    let pid = running.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: signals to our child, and a wait for it (not yet reaped).
    unsafe {
        libc::kill(pid, libc::SIGTSTP);
        libc::waitpid(pid, &mut status, libc::WUNTRACED);
    }
    assert!(libc::WIFSTOPPED(status), "stopped by SIGTSTP: {status:#x}");
    // SAFETY: as above.
    unsafe {
        libc::kill(pid, libc::SIGCONT);
        libc::kill(pid, libc::SIGTERM);
    }
    out.for_each(drop);
    assert!(
        running.wait().unwrap().success(),
        "SIGTERM ended it normally"
    );
}
