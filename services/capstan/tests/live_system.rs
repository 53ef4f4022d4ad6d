//! The live system through the CLI, as a user runs it: `capstan up` brings
//! every service up, `capstan status --json` sees them and their topics,
//! the logger's MCAP holds every topic without gaps, and `capstan
//! experiment --live` runs the four schemes, orders them and tracks like
//! the offline run of the same scenario.

use std::collections::HashMap;
use std::process::Command;
use std::time::{Duration, Instant};
use testkit::Proc;

const CAPSTAN: &str = env!("CARGO_BIN_EXE_capstan");

fn status(domain: &str) -> serde_json::Value {
    let out =
        testkit::succeed(Command::new(CAPSTAN).args(["status", "--json", "--domain", domain]));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn all_alive(status: &serde_json::Value) -> bool {
    let nodes = status["nodes"].as_array().unwrap();
    msgs::graph::essential_names().chain(["viz"]).all(|n| {
        nodes
            .iter()
            .any(|x| x["name"] == *n && x["state"] == "alive")
    })
}

/// `status`'s topics by name.
fn topics_of(status: &serde_json::Value) -> HashMap<&str, &serde_json::Value> {
    status["topics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| (t["topic"].as_str().unwrap(), t))
        .collect()
}

/// Whether every topic's publishers and subscribers, as `status` finds them
/// on the running system, are the processes the system graph says; the
/// first that is not, if any.
fn differs_from_the_graph(status: &serde_json::Value) -> Option<String> {
    let topics = topics_of(status);
    let processes = |key: &str, topic: &str| -> Vec<String> {
        let mut names: Vec<String> = topics[topic][key]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_str().unwrap().to_string())
            .filter(|n| msgs::graph::process(n).is_some())
            .collect();
        names.sort();
        names
    };
    let graph = |topic: &str, writes: bool| -> Vec<String> {
        let mut names: Vec<String> = msgs::graph::PROCESSES
            .iter()
            // `capstan up` runs the live view, not the gateway.
            .filter(|p| !p.optional || p.name == "viz")
            .filter(|p| match writes {
                true => p.writes.contains(&topic),
                false => p.reads.contains(&topic),
            })
            .map(|p| p.name.to_string())
            .collect();
        names.sort();
        names
    };
    for topic in msgs::service::TOPICS {
        // Only a rig laid out as the calibration bench publishes it.
        let bench_only = *topic == msgs::service::BENCH_READING.name;
        let (publishers, subscribers) = (graph(topic, true), graph(topic, false));
        if !bench_only && processes("publisher_nodes", topic) != publishers {
            return Some(format!(
                "{topic}'s publishers: the graph says {publishers:?}"
            ));
        }
        if processes("subscriber_nodes", topic) != subscribers {
            return Some(format!(
                "{topic}'s subscribers: the graph says {subscribers:?}"
            ));
        }
    }
    None
}

#[test]
fn up_brings_every_service_up_and_the_log_holds_every_topic_without_gaps() {
    testkit::sibling_binary(CAPSTAN, "logger");
    let domain = format!("up{}", std::process::id());
    let dir = testkit::scratch_dir("up");
    let log = dir.join("run.mcap");
    // The live view too, on a port of its own (tests run side by side).
    let viz = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap();
    let up = Proc::spawn(
        std::path::Path::new(CAPSTAN),
        &[
            "up",
            "--domain",
            &domain,
            "--log",
            &log.to_string_lossy(),
            "--viz-addr",
            &viz.to_string(),
        ],
    );
    let deadline = Instant::now() + Duration::from_secs(20);
    // Up, and every port open: a node is alive before its ports exist.
    let status = loop {
        let s = status(&domain);
        let differs = differs_from_the_graph(&s);
        if all_alive(&s) && differs.is_none() {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "not every service came up as the system graph says ({differs:?}): {s:#}"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    let topics = topics_of(&status);
    let live = [
        "capstan/motor/state",
        "capstan/motor/command",
        "capstan/reference",
        "capstan/truth/state",
    ];
    for topic in live {
        let rate = topics[topic]["rate_hz"].as_f64().unwrap();
        assert!(
            rate > 300.0,
            "{topic} at {rate} Hz (1 kHz expected): {status:#}"
        );
        let age = topics[topic]["last_sample_age_ms"].as_f64().unwrap();
        assert!(age < 500.0, "{topic}: last sample {age} ms old");
    }
    std::thread::sleep(Duration::from_secs(2));
    assert!(up.terminate().success(), "capstan up did not stop cleanly");

    let bytes = std::fs::read(&log).unwrap();
    let contents = mcap_log::read(&bytes).unwrap();
    assert!(contents.complete, "a stopped logger finishes its file");
    let mut seqs: HashMap<&str, Vec<u64>> = HashMap::new();
    // Per channel: each message's log time, and how far it lies from its
    // sample's own stamp.
    let mut log_times: HashMap<&str, Vec<(u64, i128)>> = HashMap::new();
    for m in &contents.messages {
        let offset = i128::from(m.log_time_ns) - i128::from(m.publish_time_ns);
        log_times
            .entry(&m.topic)
            .or_default()
            .push((m.log_time_ns, offset));
        let json: serde_json::Value = serde_json::from_slice(&m.json).unwrap();
        let version = m
            .schema_name
            .rsplit_once(".v")
            .map(|(_, v)| v.parse::<u32>());
        assert!(
            m.schema_name.starts_with("capstan.") && matches!(version, Some(Ok(_))),
            "schema {:?} is not a versioned capstan type",
            m.schema_name
        );
        seqs.entry(
            live.iter()
                .find(|t| **t == m.topic)
                .copied()
                .unwrap_or("other"),
        )
        .or_default()
        .push(json["header"]["seq"].as_u64().unwrap());
    }
    for (topic, times) in &log_times {
        let back = times.windows(2).filter(|w| w[1].0 < w[0].0).count();
        assert_eq!(back, 0, "{topic}: log time went back {back} times");
    }
    for topic in live {
        // Each sample logged at its own time (in Unix time), not at the
        // logger's poll: distinct, and one offset from the sample's stamp.
        let times = &log_times[topic];
        let offset = times[0].1;
        let off = times.iter().filter(|t| t.1 != offset).count();
        assert_eq!(
            off,
            0,
            "{topic}: {off} of {} log times not their sample's",
            times.len()
        );
        let unix_now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap();
        assert!(
            times[0].0.abs_diff(unix_now.as_nanos() as u64) < 600_000_000_000,
            "{topic}: not Unix time"
        );
        let s = &seqs[topic];
        assert!(s.len() > 1000, "{topic}: only {} messages logged", s.len());
        let gaps = s.windows(2).filter(|w| w[1] != w[0] + 1).count();
        assert_eq!(
            gaps,
            0,
            "{topic}: {gaps} sequence gaps in {} messages",
            s.len()
        );
    }
}

/// The README's main command as it is, 40 s per scheme through all three
/// configuration changes (over 20 s the mixed scheme's MSE, 0.0006 mm^2,
/// came out 17 % below and 45 % above the offline run's in two CI runs): the four schemes in turn on
/// one live system, switched at runtime between runs, against the offline run of the same scenario.
#[test]
fn live_experiment_orders_the_schemes_as_offline_and_each_tracks_within_30_percent_of_it() {
    testkit::sibling_binary(CAPSTAN, "rig-sim");
    let dir = testkit::scratch_dir("live-exp");
    let json = dir.join("live.json");
    let out = testkit::succeed(
        Command::new(CAPSTAN)
            .current_dir(&dir)
            .args(["experiment", "--live"])
            .args(["--json", &json.to_string_lossy()])
            .args(["--log", &dir.join("run.mcap").to_string_lossy()]),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    // The tables, for a failure's report.
    eprintln!("{stdout}");
    assert!(stdout.contains("MSE mm^2"), "{stdout}");
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let mse = |section: &serde_json::Value, k: usize| section[k]["mse_mm2"].as_f64().unwrap();
    let (live, offline) = (&report["schemes"], &report["offline"]["schemes"]);
    let names: Vec<&str> = (0..4).map(|k| live[k]["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["feedback", "feedforward", "adaptive", "mixed"]);
    // The bound, mixed within 30 % of offline, holds for every
    // scheme. (A CI run once gave mixed +41 %: the machine stalled 91 ms,
    // and the controller's cycle clock fell 41 ms behind and took 4 s to
    // catch up; `live_stalls.rs` now stalls a run on purpose.)
    for (k, name) in names.iter().enumerate() {
        let (l, o) = (mse(live, k), mse(offline, k));
        assert!(
            (l - o).abs() <= 0.3 * o,
            "{name}: live MSE {l} vs offline {o} mm^2"
        );
        // The recorder saw 95 % of what the rig published, and the rig
        // published at 500 Hz or more (1 kHz on a quiet machine; CI once
        // saw 740 Hz under outside load).
        let tally = &report["truth"][k];
        let (published, received) = (
            tally["published"].as_u64().unwrap(),
            tally["received"].as_u64().unwrap(),
        );
        assert!(
            received * 100 >= published * 95 && published > 20_000,
            "{name}: {received} of {published} truth samples recorded in 40 s"
        );
    }
    let ranking = |section: &serde_json::Value| {
        let mut order: Vec<usize> = (0..4).collect();
        order.sort_by(|&a, &b| mse(section, a).total_cmp(&mse(section, b)));
        order
    };
    assert_eq!(
        ranking(live),
        ranking(offline),
        "live orders the schemes as offline"
    );
    let mixed = mse(live, 3);
    for (k, baseline) in names[..3].iter().enumerate() {
        let b = mse(live, k);
        assert!(mixed <= 0.5 * b, "mixed {mixed} vs {baseline} {b} mm^2");
    }
    let max_mm = live[3]["max_abs_error_mm"].as_f64().unwrap();
    assert!(max_mm < 1.0, "mixed max error {max_mm} mm");
    // One system ran them all: its log is whole and holds each later run's
    // announcement.
    let log = mcap_log::read(&std::fs::read(report["log"].as_str().unwrap()).unwrap()).unwrap();
    assert!(log.complete, "the log is whole");
    let runs: u64 = (0..4)
        .map(|k| report["truth"][k]["attempts"].as_u64().unwrap())
        .sum();
    let announced = log
        .messages
        .iter()
        .filter(|m| m.topic == msgs::service::EXPERIMENT_RUN.name)
        .count() as u64;
    assert_eq!(
        announced,
        runs - 1,
        "one announcement per run after the first"
    );
    // `capstan report` scores the log as the experiment scored the runs:
    // it finds every run, names each one's scheme, and the run each scheme
    // kept agrees with the experiment's (the logger and the experiment's
    // recorder may each miss a few samples; a reference off by 1 ms would
    // move mixed's MSE by a quarter).
    let scored = dir.join("report.json");
    testkit::succeed(Command::new(CAPSTAN).args([
        "report",
        report["log"].as_str().unwrap(),
        "--json",
        &scored.to_string_lossy(),
    ]));
    let scored: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&scored).unwrap()).unwrap();
    let logged = scored["runs"].as_array().unwrap();
    assert_eq!(logged.len() as u64, runs, "{logged:?}");
    let mut first_of_scheme = 0;
    for (k, name) in names.iter().enumerate() {
        let tally = &report["truth"][k];
        let kept = first_of_scheme + tally["kept_attempt"].as_u64().unwrap() as usize - 1;
        first_of_scheme += tally["attempts"].as_u64().unwrap() as usize;
        let run = &logged[kept];
        assert_eq!(
            (&run["scheme"], &run["switched"]),
            (&serde_json::json!(name), &serde_json::json!(false)),
            "{run}"
        );
        let m = &run["metrics"];
        for key in ["mse_mm2", "max_abs_error_mm"] {
            let (from_log, from_run) = (m[key].as_f64().unwrap(), live[k][key].as_f64().unwrap());
            assert!(
                (from_log - from_run).abs() <= 0.05 * from_run,
                "{name} {key}: {from_log} from the log, {from_run} from the run"
            );
        }
    }
}
