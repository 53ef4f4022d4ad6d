//! Capstan across two machines on one, as the network edge must behave:
//! `capstan bench remote` runs the live simulated system and its gateway
//! in network namespace "sbc" and a console in "console", joined by a
//! veth pair with addresses of its own, over mutually authenticated TLS.
//! Telemetry arrives at its configured rates; a 5 s cut holds the tip,
//! the console comes back by itself and teleop waits for an explicit
//! enable; with 100 ms delay and 5 % loss telemetry still flows and no
//! input is applied older than the stale limit; a peer without a
//! certificate or with another CA's gets no session, and a monitor that
//! commands is denied and moves nothing. Root only (CI is).

use std::process::Command;

const CAPSTAN: &str = env!("CARGO_BIN_EXE_capstan");

fn f(v: &serde_json::Value, pointer: &str) -> f64 {
    v.pointer(pointer)
        .and_then(serde_json::Value::as_f64)
        .unwrap_or_else(|| panic!("{pointer} missing in {v}"))
}

fn yes(v: &serde_json::Value, pointer: &str) -> bool {
    v.pointer(pointer)
        .and_then(serde_json::Value::as_bool)
        .unwrap_or_else(|| panic!("{pointer} missing in {v}"))
}

#[test]
fn a_console_in_another_namespace_drives_watches_and_the_edge_refuses_who_it_must() {
    // SAFETY: geteuid has no preconditions.
    assert_eq!(
        unsafe { libc::geteuid() },
        0,
        "network namespaces need root (CI runs as root)"
    );
    for service in ["rig-sim", "gateway", "teleop"] {
        testkit::sibling_binary(CAPSTAN, service);
    }
    let dir = testkit::scratch_dir("two-machines");
    let json = dir.join("remote.json");
    let out = testkit::succeed(Command::new(CAPSTAN).args([
        "bench",
        "remote",
        "--seconds",
        "10",
        "--json",
        &json.to_string_lossy(),
    ]));
    eprintln!("{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();

    // Telemetry at its configured rates, each topic.
    for (topic, rate) in r["rates"].as_object().unwrap() {
        let (got, want) = (f(rate, "/received_hz"), f(rate, "/configured_hz"));
        assert!(
            (0.8 * want..=1.1 * want).contains(&got),
            "{topic}: {got} Hz received, {want} Hz configured"
        );
    }
    assert!(f(&r, "/telemetry/samples") > 500.0, "{}", r["telemetry"]);
    assert!(f(&r, "/command/timed/samples") > 100.0, "{}", r["command"]);

    // The cut: the tip holds, the console is back by itself, and teleop
    // leads again only once enabled.
    let p = &r["partition"];
    let states: Vec<&str> = p["states_while_cut"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap())
        .collect();
    assert!(
        states.contains(&"FAULT"),
        "the silent console is an unplugged device: {p}"
    );
    assert!(f(p, "/drift_mm") < 0.1, "the tip moved while held: {p}");
    assert!(yes(p, "/reconnected"), "{p}");
    assert!(yes(p, "/resumed_only_after_enable"), "{p}");

    // Delay and loss: telemetry keeps flowing, input is never applied late.
    let i = &r["impaired"];
    assert!(
        f(i, "/packets_delayed") > 100.0,
        "the delay was in the path: {i}"
    );
    for (topic, rate) in i["rates"].as_object().unwrap() {
        assert!(
            f(rate, "/received_hz") > 0.1 * f(rate, "/configured_hz"),
            "{topic} stopped under delay and loss: {rate}"
        );
    }
    assert!(f(i, "/input/applied") > 0.0, "{i}");
    assert!(
        f(i, "/max_applied_age_ns") <= f(i, "/stale_limit_ns"),
        "input applied later than the stale limit: {i}"
    );

    // Who is refused.
    let refused = &r["refused"];
    assert!(yes(refused, "/no_certificate"), "{refused}");
    assert!(yes(refused, "/foreign_ca"), "{refused}");
    assert!(yes(refused, "/monitor_command_denied"), "{refused}");
    assert!(
        f(refused, "/handshakes_refused") > 0.0,
        "the gateway counts refused handshakes: {refused}"
    );
    assert!(
        f(refused, "/gateway_refused/commands") > 0.0,
        "the gateway counts the monitor's denied commands: {refused}"
    );
}
