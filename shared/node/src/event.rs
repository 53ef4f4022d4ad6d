//! Waiting for an iceoryx2 event to the microsecond. `Listener::timed_wait`
//! waits on a socket receive timeout (`SO_RCVTIMEO`), which Linux counts in
//! scheduler ticks: too coarse for motor-io's sub-millisecond answer
//! window, and a dead controller's hold would come late. `ppoll` on the
//! listener's descriptor keeps the high-resolution timer.

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{ipc, FileDescriptorBased};
use std::time::Duration;

/// Waits up to `timeout` for a notification on `listener` and consumes
/// what arrived; true if one did. An interrupted or failed wait counts as
/// none: the caller's loop decides from its own clock.
pub fn wait_for(listener: &Listener<ipc::Service>, timeout: Duration) -> bool {
    // SAFETY: the descriptor is only read for this call, while `listener`
    // (its owner) is borrowed.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    if !wait_readable(fd, timeout) {
        return false;
    }
    let mut woken = false;
    let _ = listener.try_wait(|_| woken = true);
    woken
}

/// Waits up to `timeout`, to the microsecond, until `fd` is readable;
/// false if it did not become so (or the wait was interrupted).
pub fn wait_readable(fd: std::os::fd::RawFd, timeout: Duration) -> bool {
    let mut poll = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let timeout = libc::timespec {
        tv_sec: timeout.as_secs().min(i64::MAX as u64) as libc::time_t,
        tv_nsec: libc::c_long::from(timeout.subsec_nanos() as i32),
    };
    // SAFETY: one valid `pollfd`, a valid `timespec`, no signal mask.
    unsafe { libc::ppoll(&mut poll, 1, &timeout, std::ptr::null()) > 0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    type Event = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

    /// A node, the test's event service and a listener on it.
    fn ports(
        tag: &str,
    ) -> (
        iceoryx2::node::Node<ipc::Service>,
        Event,
        Listener<ipc::Service>,
    ) {
        let domain = crate::Domain::new(&format!("ev{tag}{}", std::process::id())).unwrap();
        let node = crate::open_node(&domain, "event-test").unwrap();
        let name: iceoryx2::service::service_name::ServiceName = "test/event".try_into().unwrap();
        let event = node
            .service_builder(&name)
            .event()
            .open_or_create()
            .unwrap();
        let listener = event.listener_builder().create().unwrap();
        (node, event, listener)
    }

    #[test]
    fn a_short_wait_without_notification_ends_near_its_timeout() {
        let (_node, _event, listener) = ports("t");
        // The best of a few, so a busy machine does not decide the test.
        let best = (0..20)
            .map(|_| {
                let start = Instant::now();
                assert!(!wait_for(&listener, Duration::from_micros(600)));
                start.elapsed()
            })
            .min()
            .unwrap();
        assert!(
            best < Duration::from_millis(2),
            "waited {best:?} for 0.6 ms"
        );
        assert!(best >= Duration::from_micros(600), "waited {best:?}");
    }

    #[test]
    fn a_notification_wakes_the_wait_and_is_consumed() {
        let (_node, event, listener) = ports("n");
        let notifier = event.notifier_builder().create().unwrap();
        notifier.notify().unwrap();
        assert!(wait_for(&listener, Duration::from_secs(5)));
        assert!(!wait_for(&listener, Duration::ZERO), "consumed");
    }
}
