//! Capstan deployed under real systemd (the sim profile) in a booted
//! Debian container: the target comes up with every unit active, the units
//! verify clean, their security exposure is printed and bounded, the paper's
//! experiment runs on the deployed services and tracks, each service
//! killed (SIGKILL) or hung (SIGSTOP, caught by the watchdog) is restarted
//! by systemd with the system tracking again, motor-io holds within 20 ms
//! of the controller's last command, and a full log disk stops nothing.

use deployment::Container;
use std::time::Duration;

const SERVICES: [&str; 7] = [
    "rig-sim",
    "motor-io",
    "ads",
    "change-detector",
    "reference",
    "controller",
    "logger",
];

fn unit(service: &str) -> String {
    format!("capstan-{service}.service")
}

/// The paper's experiment on the deployed services, one scheme for
/// `seconds`: its JSON report.
fn experiment(c: &Container, scheme: &str, seconds: u32) -> serde_json::Value {
    // As the services' user: iceoryx2 shares memory with its owner only.
    let json = format!("/tmp/{scheme}-{}.json", deployment::unique());
    c.must(&[
        "runuser",
        "-u",
        "capstan",
        "--",
        "capstan",
        "experiment",
        "--live",
        "--attach",
        "--scheme",
        scheme,
        "--duration",
        &seconds.to_string(),
        "--json",
        &json,
    ]);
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
    let c = Container::install_and_boot("deploy", "sim");
    c.wait_until("capstan.target active", Duration::from_secs(60), || {
        c.property("capstan.target", "ActiveState") == "active"
            && SERVICES.iter().all(|s| active(&c, s))
    });

    // The units as installed verify clean.
    let units: Vec<String> = std::iter::once("capstan.target".to_string())
        .chain(SERVICES.iter().map(|s| unit(s)))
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

    // Every unit's exposure, printed; each at 4.5 ("OK") or lower.
    for s in SERVICES {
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

    // As an operator would, let the freshly booted system settle first.
    std::thread::sleep(Duration::from_secs(5));
    assert_tracks(&c, "deployed");

    // SIGKILL each service in turn: systemd restarts it and the system
    // tracks again (a killed service leaves shared memory behind; the
    // restarted one must not trip over it).
    for s in SERVICES {
        let before = restarts(&c, s);
        c.must(&["systemctl", "kill", "--signal=SIGKILL", &unit(s)]);
        c.wait_until(
            &format!("{s} restarted after SIGKILL"),
            Duration::from_secs(20),
            || restarts(&c, s) > before && active(&c, s),
        );
        assert_tracks(&c, &format!("after {s} was killed"));
    }

    // A hung controller (SIGSTOP): its loop stops pinging the watchdog, and
    // systemd kills and restarts it.
    let before = restarts(&c, "controller");
    c.must(&["systemctl", "kill", "--signal=SIGSTOP", &unit("controller")]);
    c.wait_until(
        "the hung controller restarted by the watchdog",
        Duration::from_secs(20),
        || restarts(&c, "controller") > before && active(&c, "controller"),
    );
    let journal = c.must(&["journalctl", "--no-pager", "-u", &unit("controller")]);
    assert!(
        journal.contains("Watchdog timeout"),
        "the watchdog caught the hung controller:\n{journal}"
    );
    assert_tracks(&c, "after the controller hung");

    // Whenever the controller fell silent while motor-io ran (killed, hung),
    // motor-io held within 20 ms of its last command: from the deployed
    // logger's MCAP files.
    let holds = hold_times_ms(&c.root().join("var/log/capstan"));
    eprintln!(
        "motor-io held {:.1?} ms after the controller's last command",
        holds
    );
    assert!(
        holds.len() >= 2,
        "the killed and the hung controller: {holds:?}"
    );
    assert!(holds.iter().all(|&ms| ms <= 20.0), "holds {holds:?} ms");

    // The log's disk full (a 2 MB file system where the logs go; the
    // logger writes about 4 MB/s): the logger counts what it loses and
    // stays up, control goes on.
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
    assert_tracks(&c, "with the log's disk full");
    assert!(active(&c, "logger"), "the logger stays up on a full disk");
    let journal = c.must(&["journalctl", "--no-pager", "-u", &unit("logger")]);
    assert!(
        journal.contains("counting lost messages"),
        "the logger reports the loss:\n{journal}"
    );
}

/// For every gap of over 15 ms in `motor/command` while `motor/state` kept
/// coming, the time from the last command to the first state `motor-io`
/// flagged as holding, ms.
fn hold_times_ms(logs: &std::path::Path) -> Vec<f64> {
    let (mut commands, mut states) = (vec![], vec![]);
    for entry in std::fs::read_dir(logs).unwrap().flatten() {
        let log = logger::read(&std::fs::read(entry.path()).unwrap()).unwrap();
        for m in &log.messages {
            let json = || serde_json::from_slice::<serde_json::Value>(&m.json).unwrap();
            if m.topic == msgs::service::MOTOR_COMMAND {
                commands.push(json()["header"]["sample_time_ns"].as_u64().unwrap());
            } else if m.topic == msgs::service::MOTOR_STATE {
                let s = json();
                let holding =
                    s["io_flags"].as_u64().unwrap() & u64::from(msgs::MotorState::HOLDING) != 0;
                states.push((s["header"]["sample_time_ns"].as_u64().unwrap(), holding));
            }
        }
    }
    commands.sort_unstable();
    states.sort_unstable();
    let mut holds = vec![];
    for w in commands.windows(2) {
        let (last, next) = (w[0], w[1]);
        if next - last < 15_000_000 {
            continue;
        }
        let i = states.partition_point(|s| s.0 <= last);
        let after = &states[i..];
        // motor-io itself gone (its restart starts holding): not this case.
        if after.first().is_none_or(|s| s.0 > last + 3_000_000) {
            continue;
        }
        if let Some(hold) = after.iter().take_while(|s| s.0 < next).find(|s| s.1) {
            holds.push((hold.0 - last) as f64 * 1e-6);
        }
    }
    holds
}
