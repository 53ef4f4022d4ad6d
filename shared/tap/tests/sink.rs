//! A sink publishes what a tap hands out: the JSON of a message goes
//! round the topic unchanged but for its moved clock stamps.

use tap::{Open, TapError};

#[test]
fn a_sample_sent_as_json_comes_back_with_its_stamps_moved() {
    let domain = node::Domain::new(&format!("sink{}", std::process::id())).unwrap();
    let node = node::open_node(&domain, "test-sink").unwrap();
    let mut tap = tap::open(&node, "config/state", Open::OrCreate).unwrap();
    let mut sink = tap::sink(&node, "capstan/config/state").unwrap();
    assert_eq!(sink.topic(), msgs::service::CONFIG_STATE.name);
    let logged = msgs::ConfigState {
        header: msgs::Header {
            seq: 9,
            sample_time_ns: 2_000,
        },
        phi_l_rad: 1.5,
        settled: 1,
        onset_time_ns: 1_000,
        magnitude_rad: -0.5,
    };
    let json = serde_json::to_vec(&logged).unwrap();
    sink.send_json(&json, 500).unwrap();
    let mut got = vec![];
    tap.drain(&mut |r| got.push(r.json.to_vec())).unwrap();
    assert_eq!(got.len(), 1);
    let expected = msgs::ConfigState {
        header: msgs::Header {
            seq: 9,
            sample_time_ns: 2_500,
        },
        onset_time_ns: 1_500,
        ..logged
    };
    assert_eq!(got[0], serde_json::to_vec(&expected).unwrap());
}

#[test]
fn bad_json_and_unknown_topics_are_named() {
    let domain = node::Domain::new(&format!("sinkbad{}", std::process::id())).unwrap();
    let node = node::open_node(&domain, "test-sink").unwrap();
    let mut sink = tap::sink(&node, "ads/shape").unwrap();
    let err = sink.send_json(br#"{"header":{"seq":1}}"#, 0).unwrap_err();
    assert!(matches!(err, TapError::Decode { .. }), "{err}");
    assert!(err.to_string().contains("capstan/ads/shape"), "{err}");
    let err = tap::sink(&node, "ads/shapes").err().expect("unknown topic");
    assert!(
        err.to_string().contains("unknown topic \"ads/shapes\""),
        "{err}"
    );
}

#[test]
fn take_counts_every_sample_and_keeps_the_newest_for_json() {
    let domain = node::Domain::new(&format!("sinktake{}", std::process::id())).unwrap();
    let node = node::open_node(&domain, "test-sink").unwrap();
    let mut tap = tap::open(&node, "config/state", Open::OrCreate).unwrap();
    let mut sink = tap::sink(&node, "config/state").unwrap();
    let mut json = vec![1];
    assert!(!tap.newest_json(&mut json), "nothing taken yet");
    assert!(json.is_empty());
    let state = |seq: u64| msgs::ConfigState {
        header: msgs::Header {
            seq,
            sample_time_ns: seq * 1_000,
        },
        phi_l_rad: seq as f64,
        settled: 1,
        onset_time_ns: 0,
        magnitude_rad: 0.0,
    };
    for seq in 1..=3 {
        sink.send_json(&serde_json::to_vec(&state(seq)).unwrap(), 0)
            .unwrap();
    }
    let mut seqs = vec![];
    assert_eq!(tap.take(&mut |h, _| seqs.push(h.seq)).unwrap(), 3);
    assert_eq!(seqs, [1, 2, 3]);
    assert!(tap.newest_json(&mut json));
    assert_eq!(json, serde_json::to_vec(&state(3)).unwrap());
    // Nothing new: the newest is still the one kept.
    assert_eq!(tap.take(&mut |_, _| {}).unwrap(), 0);
    assert!(tap.newest_json(&mut json));
    assert_eq!(json, serde_json::to_vec(&state(3)).unwrap());
}
