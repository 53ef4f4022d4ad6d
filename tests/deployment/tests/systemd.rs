//! Capstan deployed under real systemd (the sim profile) in a booted
//! Debian container: the target comes up with every unit active, the units
//! verify clean, their security exposure is printed and bounded, the paper's
//! experiment runs on the deployed services and tracks, the simulated
//! master device drives the tip through teleop once enabled, each service
//! killed (SIGKILL) or hung (SIGSTOP, caught by the watchdog) is restarted
//! by systemd with the system tracking again, motor-io holds within 20 ms
//! of the controller's last command; then faults injected into the running
//! deployment (`capstan fault`): the serial cable pulled, ADS modules
//! unplugged, frozen and saturated, a broken controller's NaN and absurd
//! commands, a rogue publisher on `motor/command` and NaN `ads/shape`
//! samples, each survived without a restart; a full log disk stops nothing.
//! The gateway, the one unit on the network, serves a console outside the
//! container, and a certificate it cannot use fails it without a restart
//! loop. The live view serves Foxglove on the loopback, and the services
//! log to the journal with its priorities and their fields.

use deployment::Container;
use msgs::graph::process_names;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

fn unit(service: &str) -> String {
    format!("capstan-{service}.service")
}

/// `capstan ARGS` inside, as the services' user (iceoryx2 shares memory
/// with its owner only); its stdout.
fn capstan(c: &Container, args: &[&str]) -> String {
    let mut command = vec!["runuser", "-u", "capstan", "--", "capstan"];
    command.extend_from_slice(args);
    c.must(&command)
}

/// The paper's experiment on the deployed services, one scheme for
/// `seconds`: its JSON report.
fn experiment(c: &Container, scheme: &str, seconds: u32) -> serde_json::Value {
    let json = format!("/tmp/{scheme}-{}.json", deployment::unique());
    capstan(
        c,
        &[
            "experiment",
            "--live",
            "--attach",
            "--scheme",
            scheme,
            "--duration",
            &seconds.to_string(),
            "--json",
            &json,
        ],
    );
    serde_json::from_str(&c.must(&["cat", &json])).unwrap()
}

/// The deployed system tracks: the mixed scheme's MSE within a factor of
/// three of the offline run of the same scenario and seed (a broken chain
/// scores like feedback, a thousand times more), and under 1 mm of error.
/// A 10 s run on a running system is not the full experiment from a cold
/// start, which `live_system.rs` holds to 30 %: here the first run after
/// boot scored 0.6-2.6 times offline in six runs, the later ones about 0.6.
fn assert_tracks(c: &Container, after: &str) {
    let report = experiment(c, "mixed", 10);
    let live = &report["schemes"][0];
    let offline = report["offline"]["schemes"][0]["mse_mm2"].as_f64().unwrap();
    let mse = live["mse_mm2"].as_f64().unwrap();
    let max_mm = live["max_abs_error_mm"].as_f64().unwrap();
    eprintln!("{after}: mixed MSE {mse:.5} mm^2 (offline {offline:.5}), max {max_mm:.3} mm");
    assert!(
        mse <= 3.0 * offline && max_mm < 1.0,
        "{after}: mixed MSE {mse} vs offline {offline} mm^2, max {max_mm} mm"
    );
}

fn restarts(c: &Container, service: &str) -> u64 {
    c.property(&unit(service), "NRestarts").parse().unwrap()
}

fn active(c: &Container, service: &str) -> bool {
    c.property(&unit(service), "ActiveState") == "active"
}

#[test]
fn deployed_under_systemd_it_comes_up_tracks_and_survives_every_service_failing() {
    let certs = testkit::scratch_dir("deploy-certs");
    let c = Container::install_and_boot("deploy", "sim", |root| certificates(root, &certs));
    c.wait_until("capstan.target active", Duration::from_secs(60), || {
        c.property("capstan.target", "ActiveState") == "active"
            && process_names().all(|s| active(&c, s))
    });
    units_verify_clean_and_are_confined(&c);

    // As an operator would, let the freshly booted system settle first.
    std::thread::sleep(Duration::from_secs(5));
    assert_tracks(&c, "deployed");
    a_console_outside_reads_telemetry(&certs);
    a_bad_certificate_fails_the_gateway_without_a_restart_loop(&c);
    the_live_view_serves_foxglove_on_the_loopback();
    services_log_structured_fields_to_the_journal(&c);
    drives_through_teleop(&c);

    let mut silenced = survives_every_service_killed(&c);
    silenced.push(survives_a_hung_controller(&c));
    motor_io_held_after_each_silence(&c, &silenced);

    survives_the_serial_cable_pulled(&c);
    survives_ads_module_faults(&c);
    survives_bad_commands_and_samples(&c);
    survives_a_full_log_disk(&c);
}

/// The units as installed verify clean, and every unit's exposure
/// (printed) is 4.5 ("OK") or lower.
fn units_verify_clean_and_are_confined(c: &Container) {
    let units: Vec<String> = std::iter::once("capstan.target".to_string())
        .chain(process_names().map(unit))
        .chain(std::iter::once(unit(SIMULATED_MASTER)))
        .map(|u| format!("/usr/lib/systemd/system/{u}"))
        .collect();
    let mut verify = vec!["systemd-analyze", "verify"];
    verify.extend(units.iter().map(String::as_str));
    let out = c.exec(&verify);
    let complaints = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && complaints.trim().is_empty(),
        "systemd-analyze verify: {complaints}"
    );
    for s in process_names().chain(std::iter::once(SIMULATED_MASTER)) {
        let path = format!("/usr/lib/systemd/system/{}", unit(s));
        let out = c.exec(&[
            "systemd-analyze",
            "security",
            "--offline=yes",
            "--no-pager",
            &path,
        ]);
        let text = String::from_utf8_lossy(&out.stdout);
        let exposure = deployment::overall_exposure(&text)
            .unwrap_or_else(|| panic!("{s}: no overall exposure in:\n{text}"));
        eprintln!("security exposure of {}: {exposure:.1}", unit(s));
        assert!(exposure <= 4.5, "{}: exposure {exposure}:\n{text}", unit(s));
    }
}

/// Where a console outside the container dials the deployed gateway (the
/// container shares the host's network; the gateway's shipped config
/// listens on every address).
const GATEWAY: &str = "tls/127.0.0.1:7447";

/// The system's CA and certificates, made on the host as an administrator
/// would (`capstan certs`): the SBC's, for 127.0.0.1, installed in the
/// container's /etc/capstan/certs for the services' user; the console's
/// kept in `dir`, on the host.
fn certificates(root: &Path, dir: &Path) {
    let capstan = deployment::bin_dir().join("capstan");
    for args in [
        &["ca"][..],
        &["issue", "sbc", "--host", "127.0.0.1"],
        &["issue", "console"],
    ] {
        testkit::succeed(
            Command::new(&capstan)
                .arg("certs")
                .args(args)
                .arg("--dir")
                .arg(dir),
        );
    }
    let installed = root.join("etc/capstan/certs");
    for file in ["ca.pem", "sbc.pem", "sbc.key"] {
        std::fs::copy(dir.join(file), installed.join(file)).unwrap();
    }
    testkit::succeed(Command::new("chroot").arg(root).args([
        "chown",
        "-R",
        "capstan:capstan",
        "/etc/capstan/certs",
    ]));
}

/// `capstan ARGS` on the host, a console reaching the deployed system
/// through its gateway; given 30 s.
fn console(certs: &Path, args: &[&str]) -> String {
    let out = testkit::succeed(
        Command::new("timeout")
            .arg("30")
            .arg(deployment::bin_dir().join("capstan"))
            .args(args)
            .args(["--remote", GATEWAY, "--identity", "console", "--certs"])
            .arg(certs),
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A console outside the container reads the deployed system's telemetry
/// and its status through the gateway: the gateway alone is on the
/// network, and through it the system is.
fn a_console_outside_reads_telemetry(certs: &Path) {
    let seqs: Vec<u64> = console(certs, &["echo", "motor/state", "--count", "50"])
        .lines()
        .map(|l| {
            let state: serde_json::Value = serde_json::from_str(l).unwrap();
            state["header"]["seq"].as_u64().unwrap()
        })
        .collect();
    assert_eq!(seqs.len(), 50, "50 motor states through the gateway");
    assert!(
        seqs.windows(2).all(|w| w[1] > w[0]),
        "the motor states arrive in order: {seqs:?}"
    );
    let status: serde_json::Value =
        serde_json::from_str(&console(certs, &["status", "--json"])).unwrap();
    for service in process_names() {
        let alive = status["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .any(|n| n["name"] == service && n["state"] == "alive");
        assert!(alive, "{service} alive, as the console sees it: {status}");
    }
    eprintln!("a console outside the container read 50 motor states, seq {seqs:?}");
}

/// A Foxglove client on the host (the container shares its network)
/// reaches the deployed live view on 127.0.0.1:8765, the shipped address,
/// and is told the server's name and channels.
fn the_live_view_serves_foxglove_on_the_loopback() {
    use tungstenite::client::IntoClientRequest;
    let mut request = "ws://127.0.0.1:8765".into_client_request().unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut socket, _) = tungstenite::connect(request).expect("the live view on 127.0.0.1:8765");
    let mut ops = Vec::new();
    while ops.len() < 2 {
        if let tungstenite::Message::Text(text) = socket.read().unwrap() {
            let m: serde_json::Value = serde_json::from_str(&text).unwrap();
            ops.push(m["op"].as_str().unwrap().to_string());
            if m["op"] == "serverInfo" {
                assert!(m["name"].as_str().unwrap().starts_with("capstan"), "{m}");
            }
        }
    }
    assert_eq!(ops[0], "serverInfo");
    assert!(ops.contains(&"advertise".to_string()), "{ops:?}");
    eprintln!("a Foxglove client on the host was served by the deployed live view: {ops:?}");
}

/// Under systemd the services log to the journal natively: a level is a
/// PRIORITY (info is 5, notice; warn 4), an event's fields are fields of
/// the entry (`F_` and the name upcased), and the code's place is there.
fn services_log_structured_fields_to_the_journal(c: &Container) {
    let journal = c.must(&[
        "journalctl",
        "--no-pager",
        "-o",
        "json",
        "-u",
        &unit("motor-io"),
    ]);
    let entries: Vec<serde_json::Value> = journal
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let ready = entries
        .iter()
        .find(|e| {
            e["MESSAGE"]
                .as_str()
                .is_some_and(|m| m.contains("motor-io ready"))
        })
        .unwrap_or_else(|| panic!("no 'motor-io ready' among {} entries", entries.len()));
    assert_eq!(ready["PRIORITY"], "5", "info as notice: {ready}");
    assert_eq!(
        ready["F_PORT"], "/run/capstan/board.tty",
        "the port as a field: {ready}"
    );
    assert!(
        ready["CODE_FILE"].is_string() && ready["TARGET"].is_string(),
        "{ready}"
    );
    let warned = entries.iter().any(|e| e["PRIORITY"] == "4");
    eprintln!(
        "motor-io's journal: {} entries, 'ready' with F_PORT={}, a warning among them: {warned}",
        entries.len(),
        ready["F_PORT"]
    );
}

/// The gateway's key overwritten with garbage: the restarted gateway fails
/// at once with EX_CONFIG, naming the key, and systemd does not restart it
/// over and over; the key back, it starts again.
fn a_bad_certificate_fails_the_gateway_without_a_restart_loop(c: &Container) {
    let (key, kept) = ("/etc/capstan/certs/sbc.key", "/etc/capstan/sbc.key.kept");
    let gateway = unit("gateway");
    c.must(&["cp", "-p", key, kept]);
    c.must(&["sh", "-c", &format!("echo not-a-key > {key}")]);
    let before = restarts(c, "gateway");
    let _ = c.exec(&["systemctl", "restart", &gateway]);
    c.wait_until("the gateway failed", Duration::from_secs(10), || {
        c.property(&gateway, "ActiveState") == "failed"
    });
    assert_eq!(c.property(&gateway, "ExecMainStatus"), "78", "EX_CONFIG");
    std::thread::sleep(Duration::from_secs(3));
    assert_eq!(restarts(c, "gateway"), before, "no restart loop");
    assert_eq!(c.property(&gateway, "ActiveState"), "failed");
    let journal = c.must(&["journalctl", "--no-pager", "-u", &gateway]);
    assert!(journal.contains(key), "the error names the key:\n{journal}");
    c.must(&["mv", kept, key]);
    c.must(&["systemctl", "restart", &gateway]);
    assert!(active(c, "gateway"));
}

/// The sim profile's simulated master device (not a process of the graph:
/// it stands in for the operator's hand).
const SIMULATED_MASTER: &str = "master-sim";

/// The newest `teleop/state`, as `capstan echo` prints it.
fn teleop_state(c: &Container) -> serde_json::Value {
    serde_json::from_str(&capstan(c, &["echo", "teleop/state", "--count", "1"])).unwrap()
}

/// The sim profile's simulated master plays the shipped trace into
/// teleop's FIFO: teleop is DISABLED with its device open and moves
/// nothing; enabled, it leads the system's reference, which the trace
/// moves; disabled, it gives the reference back.
fn drives_through_teleop(c: &Container) {
    assert!(
        active(c, SIMULATED_MASTER),
        "the simulated master device runs"
    );
    let last = teleop_state;
    c.wait_until(
        "teleop DISABLED, its device open",
        Duration::from_secs(30),
        || last(c)["state"] == 0,
    );
    assert_eq!(capstan(c, &["teleop", "enable"]).trim(), "ENABLED");
    c.wait_until(
        "teleop leading the reference",
        Duration::from_secs(10),
        || last(c)["leading"] == 1,
    );
    // The system's reference for 15 s (at 1 kHz): any 15 s of the looped
    // trace holds moves.
    let reference: Vec<[f64; 2]> = capstan(c, &["echo", "reference", "--count", "15000"])
        .lines()
        .map(|l| {
            let r: serde_json::Value = serde_json::from_str(l).unwrap();
            [0, 1].map(|d| r["chi_ref_m"][d].as_f64().unwrap())
        })
        .collect();
    let path_mm: f64 = reference
        .windows(2)
        .map(|w| (0..2).map(|d| (w[1][d] - w[0][d]).abs()).sum::<f64>() * 1e3)
        .sum();
    eprintln!("teleop moved the system's reference {path_mm:.2} mm in 15 s");
    assert!(path_mm > 0.5, "the trace drove the reference {path_mm} mm");
    let now = last(c);
    assert!(
        now["leading"] == 1 && now["state"] == 1,
        "still leading: {now}"
    );
    assert_eq!(capstan(c, &["teleop", "disable"]).trim(), "DISABLED");
    c.wait_until(
        "teleop gave the reference back",
        Duration::from_secs(10),
        || last(c)["leading"] == 0,
    );
    // The generated reference fades back in over 1.5 s before the next
    // experiment scores against it.
    std::thread::sleep(Duration::from_secs(2));
}

/// SIGKILL each service in turn: systemd restarts it and the system tracks
/// again (a killed service leaves shared memory behind; the restarted one
/// must not trip over it). Returns when the controller was silenced.
fn survives_every_service_killed(c: &Container) -> Vec<Silenced> {
    let mut silenced = vec![];
    for s in process_names() {
        let before = restarts(c, s);
        if s == "controller" {
            silenced.push(Silenced::new("the killed controller"));
        }
        c.must(&["systemctl", "kill", "--signal=SIGKILL", &unit(s)]);
        c.wait_until(
            &format!("{s} restarted after SIGKILL"),
            Duration::from_secs(20),
            || restarts(c, s) > before && active(c, s),
        );
        assert_tracks(c, &format!("after {s} was killed"));
        if s == "ads" {
            // It carried on from the gyro biases its predecessor learnt.
            let journal = c.must(&["journalctl", "--no-pager", "-u", &unit("ads")]);
            assert!(
                journal.contains("resuming the modules' learnt gyro biases"),
                "the restarted ads resumed its state file:\n{journal}"
            );
        }
    }
    silenced
}

/// A hung controller (SIGSTOP): its loop stops pinging the watchdog, and
/// systemd aborts and restarts it. Returns when it was silenced.
fn survives_a_hung_controller(c: &Container) -> Silenced {
    let before = restarts(c, "controller");
    let silence = Silenced::new("the hung controller");
    c.must(&["systemctl", "kill", "--signal=SIGSTOP", &unit("controller")]);
    c.wait_until(
        "the hung controller restarted by the watchdog",
        Duration::from_secs(20),
        || restarts(c, "controller") > before && active(c, "controller"),
    );
    let journal = c.must(&["journalctl", "--no-pager", "-u", &unit("controller")]);
    assert!(
        journal.contains("Watchdog timeout"),
        "the watchdog caught the hung controller:\n{journal}"
    );
    assert_tracks(c, "after the controller hung");
    silence
}

/// Each time the test silenced the controller, motor-io held within 20 ms
/// of its last command, and the silenced process never commanded again (a
/// watchdog-aborted one that carried on would): from the deployed
/// logger's MCAP files.
fn motor_io_held_after_each_silence(c: &Container, silenced: &[Silenced]) {
    let log = MotorLog::read(&c.root().join("var/log/capstan"));
    for silence in silenced {
        let held_ms = log.hold_after(silence);
        eprintln!(
            "{}: motor-io held {held_ms:.1} ms after its last command",
            silence.what
        );
        assert!(held_ms <= 20.0, "{}: held after {held_ms} ms", silence.what);
    }
}

/// The log's disk full (a 2 MB file system where the logs go; the logger
/// writes about 4 MB/s): the logger counts what it loses and stays up,
/// control goes on.
fn survives_a_full_log_disk(c: &Container) {
    let uid = c.must(&["id", "-u", "capstan"]).trim().to_string();
    let options = format!("size=2M,mode=0750,uid={uid},gid={uid}");
    c.must(&[
        "mount",
        "-t",
        "tmpfs",
        "-o",
        &options,
        "tmpfs",
        "/var/log/capstan",
    ]);
    c.must(&["systemctl", "restart", &unit("logger")]);
    assert_tracks(c, "with the log's disk full");
    assert!(active(c, "logger"), "the logger stays up on a full disk");
    let journal = c.must(&["journalctl", "--no-pager", "-u", &unit("logger")]);
    assert!(
        journal.contains("counting lost messages"),
        "the logger reports the loss:\n{journal}"
    );
}

/// How often `needle` appears in `service`'s journal.
fn journal_count(c: &Container, service: &str, needle: &str) -> usize {
    c.must(&["journalctl", "--no-pager", "-u", &unit(service)])
        .matches(needle)
        .count()
}

/// Waits until `service`'s journal says `needle` once more than `before`.
fn wait_for_journal(c: &Container, service: &str, needle: &str, before: usize, within_s: u64) {
    c.wait_until(
        &format!("{service} says {needle:?}"),
        Duration::from_secs(within_s),
        || journal_count(c, service, needle) > before,
    );
}

/// Every service's restart count.
fn all_restarts(c: &Container) -> Vec<u64> {
    process_names().map(|s| restarts(c, s)).collect()
}

/// The motor board's serial cable pulled for 1 s: motor-io reopens the
/// port when it is back, in-process (no restart), and the system tracks.
fn survives_the_serial_cable_pulled(c: &Container) {
    let before = all_restarts(c);
    let back = journal_count(c, "motor-io", "the board's link is back");
    capstan(c, &["fault", "serial", "--unplug-ms", "1000"]);
    wait_for_journal(c, "motor-io", "the board's link is back", back, 10);
    assert_eq!(all_restarts(c), before, "reconnected without a restart");
    assert_tracks(c, "after the serial cable was pulled for 1 s");
}

/// The controller's `sensing` flag, from its next status.
fn sensing(c: &Container) -> bool {
    let line = capstan(c, &["echo", "controller/status", "--count", "1"]);
    let status: serde_json::Value = serde_json::from_str(line.trim()).unwrap();
    status["sensing"] == 1
}

/// Each ADS module unplugged, frozen or pegged at full scale on the I2C
/// bus for 2 s: the ads service names the module and the fault, the
/// controller runs on its last estimates meanwhile, the module rejoins
/// when it is healthy again, nothing restarts, and the system tracks.
fn survives_ads_module_faults(c: &Container) {
    let before = all_restarts(c);
    let faults = [
        ("tip", "unplugged", "tip (no answer on the bus)"),
        ("base", "frozen", "base (frozen)"),
        ("proximal", "saturated", "proximal (saturated)"),
    ];
    for (module, fault, says) in faults {
        let (named, healthy) = (
            journal_count(c, "ads", says),
            journal_count(c, "ads", "every ADS module is healthy"),
        );
        let injected = std::time::Instant::now();
        capstan(c, &["fault", "imu", module, fault]);
        wait_for_journal(c, "ads", says, named, 5);
        let named_s = injected.elapsed().as_secs_f64();
        c.wait_until(
            &format!("the controller knows of {module} {fault}"),
            Duration::from_secs(5),
            || !sensing(c),
        );
        std::thread::sleep(Duration::from_secs(2));
        let healed = std::time::Instant::now();
        capstan(c, &["fault", "imu", module, "healthy"]);
        wait_for_journal(c, "ads", "every ADS module is healthy", healthy, 10);
        let rejoined_s = healed.elapsed().as_secs_f64();
        c.wait_until(
            &format!("the controller senses again after {module} {fault}"),
            Duration::from_secs(5),
            || sensing(c),
        );
        // Polled every 100 ms through the journal: upper bounds.
        eprintln!(
            "ADS module {module} {fault}: named within {named_s:.1} s, rejoined within {rejoined_s:.1} s"
        );
    }
    assert_eq!(all_restarts(c), before, "no service restarted");
    assert_tracks(c, "after the ADS module faults");
}

/// A broken controller (it takes the lease, then sends NaN or 1 m): motor-io
/// refuses and holds, the deployed controller takes the lease back. Then
/// a rogue publisher on `motor/command` (no lease) and a broken ADS
/// publishing NaN `ads/shape` samples flagged healthy, both during a run:
/// ignored, the system tracks.
fn survives_bad_commands_and_samples(c: &Container) {
    let before = all_restarts(c);
    for kind in ["nan", "absurd"] {
        let out = capstan(c, &["fault", "commands", kind, "--for-s", "1"]);
        let r: serde_json::Value = serde_json::from_str(&out).unwrap();
        eprintln!("a broken controller's {kind} commands: {r}");
        assert!(r["rejected_commands"].as_u64().unwrap() > 0, "{kind}: {r}");
        assert!(r["states_rejecting"].as_u64().unwrap() > 0, "{kind}: {r}");
        let lost_s = r["lease_lost_after_s"].as_f64();
        assert!(
            lost_s.is_some_and(|s| s < 0.5),
            "{kind}: the deployed controller takes the lease back: {r}"
        );
        // The servo settling on the last valid command; 1 m clamped would
        // have run the tendon 3 mm toward the end of its stroke by then.
        let moved_m = r["largest_motion_while_holding_m"].as_f64().unwrap();
        assert!(moved_m < 1e-3, "{kind}: moved {moved_m} m");
    }
    let as_capstan = ["runuser", "-u", "capstan", "--", "capstan", "fault"];
    let rogue = c.spawn(&[&as_capstan[..], &["commands", "rogue", "--for-s", "14"]].concat());
    let shapes = c.spawn(&[&as_capstan[..], &["shape", "--for-s", "14"]].concat());
    assert_tracks(c, "with a rogue publisher and NaN ads/shape samples");
    let rogue = rogue.wait_with_output().unwrap();
    let shapes = shapes.wait_with_output().unwrap();
    assert!(rogue.status.success() && shapes.status.success());
    let r: serde_json::Value = serde_json::from_slice(&rogue.stdout).unwrap();
    eprintln!(
        "a rogue publisher: {r}; NaN shapes: {}",
        String::from_utf8_lossy(&shapes.stdout).trim()
    );
    assert_eq!(
        r["states_holding"], 0,
        "motor-io never held for the rogue: {r}"
    );
    assert!(r["commands_sent"].as_u64().unwrap() > 10_000, "{r}");
    assert_eq!(all_restarts(c), before, "no service restarted");
    assert_tracks(c, "after the broken controller and the rogue publishers");
}

/// A moment the test silenced the controller, CLOCK_MONOTONIC (shared with
/// the container), taken just before the signal was asked for.
struct Silenced {
    what: &'static str,
    at_ns: u64,
}

impl Silenced {
    fn new(what: &'static str) -> Self {
        Self {
            what,
            at_ns: node::monotonic_ns(),
        }
    }
}

/// `motor/command` and `motor/state` as the deployed logger wrote them.
struct MotorLog {
    /// (stamp ns, seq), by stamp.
    commands: Vec<(u64, u64)>,
    /// (stamp ns, seq, holding), by stamp.
    states: Vec<(u64, u64, bool)>,
}

/// How soon after the request the signal lands (systemctl, then systemd),
/// generously; a watchdog-aborted process that carried on would command
/// until systemd's stop timeout (5 s) after the watchdog's 2 s.
const SIGNAL_LANDS_WITHIN_NS: u64 = 2_000_000_000;

impl MotorLog {
    fn read(logs: &std::path::Path) -> Self {
        let (mut commands, mut states) = (vec![], vec![]);
        for entry in std::fs::read_dir(logs).unwrap().flatten() {
            let log = mcap_log::read(&std::fs::read(entry.path()).unwrap()).unwrap();
            for m in &log.messages {
                let json = || serde_json::from_slice::<serde_json::Value>(&m.json).unwrap();
                let stamp = |j: &serde_json::Value| {
                    let h = &j["header"];
                    (
                        h["sample_time_ns"].as_u64().unwrap(),
                        h["seq"].as_u64().unwrap(),
                    )
                };
                if m.topic == msgs::service::MOTOR_COMMAND.name {
                    commands.push(stamp(&json()));
                } else if m.topic == msgs::service::MOTOR_STATE.name {
                    let j = json();
                    let holding =
                        j["io_flags"].as_u64().unwrap() & u64::from(msgs::MotorState::HOLDING) != 0;
                    let (at, seq) = stamp(&j);
                    states.push((at, seq, holding));
                }
            }
        }
        commands.sort_unstable();
        states.sort_unstable();
        Self { commands, states }
    }

    /// From the silenced controller's last command (the one before its
    /// successor's first: a new publisher, its seq starting afresh) to the
    /// first state motor-io flagged as holding, ms. Panics, saying why, if
    /// the log shows no successor, the silenced process commanding long
    /// after the signal, or a gap in the states that hides when the hold
    /// began.
    fn hold_after(&self, silence: &Silenced) -> f64 {
        let what = silence.what;
        let from = self.commands.partition_point(|c| c.0 < silence.at_ns);
        let handover = self.commands[from.saturating_sub(1)..]
            .windows(2)
            .find(|w| w[1].1 < w[0].1)
            .unwrap_or_else(|| panic!("{what}: no successor ever commanded"));
        let (last, successor) = (handover[0], handover[1]);
        assert!(
            last.0 < silence.at_ns + SIGNAL_LANDS_WITHIN_NS,
            "{what}: it commanded until {} ms after the signal was asked for",
            (last.0 - silence.at_ns) / 1_000_000
        );
        let i = self.states.partition_point(|s| s.0 <= last.0);
        let before = self.states[..i]
            .last()
            .unwrap_or_else(|| panic!("{what}: no motor/state before its last command"));
        let after = &self.states[i..];
        let hold = after
            .iter()
            .take_while(|s| s.0 < successor.0)
            .position(|s| s.2)
            .unwrap_or_else(|| panic!("{what}: motor-io did not hold before the successor"));
        let seqs = std::iter::once(before.1).chain(after[..=hold].iter().map(|s| s.1));
        let contiguous = seqs.clone().zip(seqs.skip(1)).all(|(a, b)| b == a + 1);
        assert!(
            contiguous,
            "{what}: the states from motor-io's last before the silence to its hold are not \
             one unbroken run (the logger lost some, or motor-io restarted)"
        );
        (after[hold].0 - last.0) as f64 * 1e-6
    }
}
