//! The scaffolding against real iceoryx2 shared memory and a fake systemd.

use iceoryx2::prelude::*;
use node::*;
use std::os::unix::net::UnixDatagram;
use std::time::Duration;

fn unique_domain(tag: &str) -> Domain {
    Domain::new(&format!("t{}{tag}", std::process::id())).unwrap()
}

fn service_name() -> ServiceName {
    "capstan/test/topic".try_into().unwrap()
}

#[test]
fn domains_do_not_see_each_other() {
    let a = open_node(&unique_domain("a"), "writer").unwrap();
    let b = open_node(&unique_domain("b"), "reader").unwrap();
    let _svc = a
        .service_builder(&service_name())
        .publish_subscribe::<u64>()
        .open_or_create()
        .unwrap();
    let other = b
        .service_builder(&service_name())
        .publish_subscribe::<u64>()
        .open();
    assert!(other.is_err(), "domain b must not find domain a's service");
    let same = open_node(&unique_domain("a"), "reader").unwrap();
    assert!(same
        .service_builder(&service_name())
        .publish_subscribe::<u64>()
        .open()
        .is_ok());
}

#[test]
fn a_domain_can_live_under_its_own_root() {
    let dir = testkit::scratch_dir("ipc");
    let domain = unique_domain("r").with_root(dir.to_path_buf()).unwrap();
    let n = open_node(&domain, "rooted").unwrap();
    let _svc = n
        .service_builder(&service_name())
        .publish_subscribe::<u64>()
        .open_or_create()
        .unwrap();
    let entries = std::fs::read_dir(&dir).unwrap().count();
    assert!(entries > 0, "iceoryx2's files go under the domain root");
    assert!(matches!(
        unique_domain("x").with_root("relative/path"),
        Err(DomainError::BadRoot(_))
    ));
}

#[test]
fn bad_domain_names_are_refused_with_the_rule() {
    for bad in ["", "has space", "slash/es", &"x".repeat(33)] {
        let err = Domain::new(bad).unwrap_err();
        assert!(
            err.to_string().contains("expected 1-32 characters"),
            "{err}"
        );
    }
    assert!(Domain::new("ci-run_7").is_ok());
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(dead_code)]
struct DemoConfig {
    rate_hz: f64,
}

#[test]
fn config_errors_name_the_file_and_the_field() {
    let dir = testkit::scratch_dir("cfg");
    let path = dir.join("demo.toml");
    std::fs::write(&path, "rate_hz = 1000.0\nrate_hx = 3\n").unwrap();
    let err = load_toml::<DemoConfig>(&path, |_| Ok(()))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("demo.toml") && err.contains("rate_hx"),
        "{err}"
    );
    std::fs::write(&path, "rate_hz = -1.0\n").unwrap();
    let err = load_toml::<DemoConfig>(&path, |c| {
        if c.rate_hz > 0.0 {
            Ok(())
        } else {
            Err(("rate_hz".into(), format!("{} is not positive", c.rate_hz)))
        }
    })
    .unwrap_err()
    .to_string();
    assert!(err.contains("rate_hz: -1 is not positive"), "{err}");
    let missing = load_toml::<DemoConfig>(&dir.join("nope.toml"), |_| Ok(()))
        .unwrap_err()
        .to_string();
    assert!(missing.contains("nope.toml"), "{missing}");
}

#[test]
fn readiness_and_watchdog_reach_systemd() {
    let dir = testkit::scratch_dir("notify");
    let socket_path = dir.join("notify.sock");
    let _ = std::fs::remove_file(&socket_path);
    let socket = UnixDatagram::bind(&socket_path).unwrap();
    socket
        .set_read_timeout(Some(Duration::from_secs(2)))
        .unwrap();
    std::env::set_var("NOTIFY_SOCKET", &socket_path);
    std::env::set_var("WATCHDOG_USEC", "2000");
    let mut buf = [0u8; 64];
    systemd::notify_ready();
    let n = socket.recv(&mut buf).unwrap();
    assert_eq!(&buf[..n], b"READY=1\n");
    let mut dog = Watchdog::from_env();
    assert!(dog.enabled());
    std::thread::sleep(Duration::from_millis(2));
    dog.tick();
    let n = socket.recv(&mut buf).unwrap();
    assert_eq!(&buf[..n], b"WATCHDOG=1\n");
    std::env::remove_var("NOTIFY_SOCKET");
    std::env::remove_var("WATCHDOG_USEC");
    assert!(
        !Watchdog::from_env().enabled(),
        "outside systemd the watchdog is off"
    );
}

#[test]
fn realtime_settings_are_checked_before_use() {
    let bad = Realtime {
        fifo_priority: Some(0),
        ..Default::default()
    };
    assert_eq!(bad.validate(), Err(RealtimeError::BadPriority(0)));
    let err = Realtime {
        cpu: Some(4096),
        ..Default::default()
    }
    .validate()
    .unwrap_err();
    assert!(err.to_string().starts_with("realtime.cpu = 4096"), "{err}");
    assert_eq!(
        Realtime::default().apply(),
        Ok(()),
        "nothing asked, nothing done"
    );
}
