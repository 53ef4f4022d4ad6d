//! The deployed controller cannot reach the plant's truth: the binary
//! links neither the plant, nor the study, nor the simulator (the control
//! crate's own manifest is checked in `shared/control/tests/isolation.rs`;
//! this is the whole tree the binary is built from), and in the system
//! graph it reads no topic of the simulator's truth or bench.

use std::collections::{HashMap, HashSet};

/// Every package the controller binary links: its normal dependencies,
/// transitively, by name (from `cargo metadata`).
fn linked_packages() -> HashSet<String> {
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml");
    let out = std::process::Command::new(env!("CARGO"))
        .args([
            "metadata",
            "--format-version",
            "1",
            "--manifest-path",
            manifest,
        ])
        .output()
        .expect("running cargo metadata");
    assert!(
        out.status.success(),
        "cargo metadata: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let name_of: HashMap<&str, &str> = meta["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["id"].as_str().unwrap(), p["name"].as_str().unwrap()))
        .collect();
    let deps_of: HashMap<&str, Vec<&str>> = meta["resolve"]["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| {
            let normal = n["deps"].as_array().unwrap().iter().filter(|d| {
                d["dep_kinds"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|k| k["kind"].is_null())
            });
            let ids = normal.map(|d| d["pkg"].as_str().unwrap()).collect();
            (n["id"].as_str().unwrap(), ids)
        })
        .collect();
    let root = name_of
        .iter()
        .find(|(_, &name)| name == "controller")
        .map(|(&id, _)| id)
        .expect("the controller package");
    let (mut seen, mut todo) = (HashSet::new(), vec![root]);
    while let Some(id) = todo.pop() {
        if seen.insert(id) {
            todo.extend(deps_of.get(id).into_iter().flatten());
        }
    }
    seen.into_iter().map(|id| name_of[id].to_string()).collect()
}

#[test]
fn the_controller_binary_links_no_plant_study_or_simulator() {
    let linked = linked_packages();
    assert!(
        linked.contains("control") && linked.contains("motor-path"),
        "the tree is the controller's: {linked:?}"
    );
    for forbidden in ["plant", "eval", "imu-sim", "plotters", "rayon", "statrs"] {
        assert!(
            !linked.contains(forbidden),
            "the controller links {forbidden}"
        );
    }
}

#[test]
fn the_controller_reads_no_truth_or_bench_topic() {
    let controller = msgs::graph::process("controller").expect("in the graph");
    let forbidden = [msgs::service::TRUTH.name, msgs::service::BENCH_READING.name];
    for topic in controller.reads {
        assert!(!forbidden.contains(topic), "the controller reads {topic}");
    }
}
