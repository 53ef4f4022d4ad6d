//! What iceoryx2 0.10 allocates per sample once the ports exist: nothing
//! to receive or to notify, and exactly one small object per published
//! sample (`send_copy`, like `loan`, creates a reference-counted shared
//! state for the chunk). The loops' allocation audit books that apart from
//! their own; this test notices when an iceoryx2 upgrade changes it.

#[global_allocator]
static ALLOCATOR: node::alloc::CountingAllocator = node::alloc::CountingAllocator;

#[test]
fn a_publish_subscribe_round_allocates_nothing() {
    let domain = node::Domain::new(&format!("na{}", std::process::id())).unwrap();
    let node = node::open_node(&domain, "alloc-test").unwrap();
    let publisher = msgs::publisher::<msgs::MotorState>(&node, msgs::service::MOTOR_STATE).unwrap();
    let subscriber =
        msgs::subscriber::<msgs::MotorState>(&node, msgs::service::MOTOR_STATE).unwrap();
    let notifier = msgs::notifier(&node, msgs::service::MOTOR_STATE_READY).unwrap();
    let round = |seq: u64| {
        let sample = msgs::MotorState {
            header: msgs::Header {
                seq,
                sample_time_ns: seq,
            },
            ..Default::default()
        };
        let b = node::alloc::allocations();
        publisher.send_copy(sample).unwrap();
        let c = node::alloc::allocations();
        notifier.notify().unwrap();
        let d = node::alloc::allocations();
        let got = subscriber.receive().unwrap().unwrap();
        assert_eq!(got.header.seq, seq);
        drop(got);
        let e = node::alloc::allocations();
        [c - b, d - c, e - d]
    };
    for seq in 0..100 {
        round(seq);
    }
    let counts = (100..1100)
        .map(round)
        .fold([0; 3], |acc, x| [0, 1, 2].map(|i| acc[i] + x[i]));
    assert_eq!(
        counts,
        [1000, 0, 0],
        "allocations in 1000 rounds: send_copy, notify, receive"
    );
}
