//! Messages cross iceoryx2 unchanged, versions are enforced by type name,
//! and every message serialises with a schema for the logger.

use iceoryx2::prelude::*;
use msgs::*;

fn unique(name: &str) -> ServiceName {
    format!("capstan-test/{}/{name}", std::process::id())
        .as_str()
        .try_into()
        .expect("valid service name")
}

#[test]
fn motor_state_crosses_shared_memory_unchanged() {
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let service = node
        .service_builder(&unique("state"))
        .publish_subscribe::<MotorState>()
        .open_or_create()
        .unwrap();
    let publisher = service.publisher_builder().create().unwrap();
    let subscriber = service.subscriber_builder().create().unwrap();
    let mut sent = MotorState {
        header: Header {
            seq: 41,
            sample_time_ns: 123_456_789,
        },
        board_time_us: 77,
        ack_seq: 40,
        ..Default::default()
    };
    sent.axes[1].chi_in_m = 4.2e-3;
    sent.axes[1].encoder_count = -9;
    publisher
        .loan_uninit()
        .unwrap()
        .write_payload(sent)
        .send()
        .unwrap();
    let got = subscriber.receive().unwrap().expect("one sample");
    assert_eq!(*got, sent);
}

#[test]
fn a_different_message_version_cannot_open_the_service() {
    #[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
    #[type_name("capstan.MotorState.v0")]
    #[repr(C)]
    struct OldMotorState {
        header: Header,
    }
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let name = unique("versioned");
    let _current = node
        .service_builder(&name)
        .publish_subscribe::<MotorState>()
        .open_or_create()
        .unwrap();
    let old = node
        .service_builder(&name)
        .publish_subscribe::<OldMotorState>()
        .open();
    assert!(old.is_err(), "a v0 peer must not attach to a v1 service");
}

#[test]
fn messages_serialise_and_describe_themselves() {
    let json = serde_json::to_value(AdsShape {
        phi_l_rad: 2.8,
        ..Default::default()
    })
    .unwrap();
    assert_eq!(json["phi_l_rad"], 2.8);
    assert!(json["header"]["seq"].is_u64());
    let schema = serde_json::to_value(schemars::schema_for!(MotorCommand)).unwrap();
    let props = &schema["properties"];
    for field in ["header", "instance_id", "lease_epoch", "state_seq", "axes"] {
        assert!(props.get(field).is_some(), "schema lacks {field}: {schema}");
    }
}

#[test]
fn axis_modes_round_trip_through_their_wire_value() {
    for m in [
        AxisMode::Off,
        AxisMode::Hold,
        AxisMode::Position,
        AxisMode::Tension,
    ] {
        assert_eq!(AxisMode::from_u8(m as u8), Some(m));
    }
    assert_eq!(AxisMode::from_u8(9), None);
}

#[test]
fn instance_names_are_validated_and_hash_to_stable_nonzero_ids() {
    let a = InstanceName::parse("main").unwrap();
    assert_eq!(a.as_str(), "main");
    assert_eq!(a.id(), InstanceName::parse("main").unwrap().id());
    assert_ne!(a.id(), InstanceName::parse("standby").unwrap().id());
    assert_ne!(a.id(), 0);
    for bad in ["", "Main", "a b", "seventeen-chars-x"] {
        let err = InstanceName::parse(bad).unwrap_err().to_string();
        assert!(err.contains("instance name"), "{bad:?}: {err}");
    }
    assert_eq!(serde_json::to_string(&a).unwrap(), "\"main\"");
}

/// What the logger writes reads back as the same message (a replay
/// publishes it again), the instance name too; a bad name is refused.
#[test]
fn logged_json_reads_back_as_the_message() {
    fn round_trip<T: Stamped + serde::de::DeserializeOwned + PartialEq>(m: T) {
        let json = serde_json::to_vec(&m).unwrap();
        assert_eq!(
            serde_json::from_slice::<T>(&json).unwrap(),
            m,
            "{}",
            T::versioned_name()
        );
    }
    let mut state = MotorState::default();
    state.axes[0].chi_in_m = 1.5e-3;
    state.axes[1].encoder_count = -7;
    round_trip(state);
    round_trip(ControllerStatus {
        instance_name: InstanceName::parse("standby").unwrap(),
        scheme: 3,
        ..Default::default()
    });
    round_trip(ControllerStatus::default());
    round_trip(AdsImu::default());
    round_trip(Truth {
        chi_out_m: [1e-3, 2e-3],
        ..Default::default()
    });
    let bad = r#"{"header":{"seq":1,"sample_time_ns":2},"instance_id":0,"instance_name":"Bad Name","lease_epoch":0,"scheme":0,"active":0,"sensing":0}"#;
    let err = serde_json::from_str::<ControllerStatus>(bad)
        .unwrap_err()
        .to_string();
    assert!(err.contains("instance name"), "{err}");
}

#[test]
fn shifting_the_clock_moves_every_stamp_but_none() {
    let mut config = ConfigState {
        header: Header {
            seq: 3,
            sample_time_ns: 5_000,
        },
        onset_time_ns: 4_000,
        ..Default::default()
    };
    config.shift_clock(-1_000);
    assert_eq!(
        (config.header.sample_time_ns, config.onset_time_ns),
        (4_000, 3_000)
    );
    assert_eq!(config.header.seq, 3);
    let mut truth = Truth {
        header: Header {
            seq: 1,
            sample_time_ns: 10,
        },
        run_epoch_ns: 0,
        ..Default::default()
    };
    truth.shift_clock(100);
    assert_eq!((truth.header.sample_time_ns, truth.run_epoch_ns), (110, 0));
    let mut run = RunStart {
        epoch_ns: 7,
        ..Default::default()
    };
    run.shift_clock(-100);
    assert_eq!(run.epoch_ns, 0, "saturates at the clock's start");
}
