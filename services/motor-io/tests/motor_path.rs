//! The motor path as processes: `rig-sim` (board on a pseudo-terminal) and
//! `motor-io`, with this test as the controller. Only the lease holder moves
//! the tendon; a rogue publisher is ignored; when the controller falls
//! silent, `motor-io` holds.

use std::time::{Duration, Instant};
use testkit::Proc;

fn command(instance_id: u64, lease_epoch: u64, position_m: f64) -> msgs::MotorCommand {
    msgs::MotorCommand {
        instance_id,
        lease_epoch,
        axes: [msgs::MotorAxisCommand {
            position_m,
            tension_ff_n: 0.0,
            mode: msgs::AxisMode::Position as u8,
        }; msgs::DOFS],
        ..Default::default()
    }
}

#[test]
fn only_the_lease_holder_moves_the_tendon_and_silence_holds() {
    let tag = format!("m{}", std::process::id());
    let link = testkit::scratch_dir("motorpath").join("board.tty");
    let link_s = link.to_string_lossy().to_string();
    let rig = Proc::spawn(
        &testkit::sibling_binary(env!("CARGO_BIN_EXE_motor-io"), "rig-sim"),
        &["--domain", &tag, "--link", &link_s],
    );
    testkit::wait_for_path(&link, "rig-sim");
    let io = Proc::spawn(
        std::path::Path::new(env!("CARGO_BIN_EXE_motor-io")),
        &["--domain", &tag, "--port", &link_s],
    );

    let node = node::open_node(&node::Domain::new(&tag).unwrap(), "test-controller").unwrap();
    let states = msgs::subscriber::<msgs::MotorState>(&node, msgs::service::MOTOR_STATE).unwrap();
    let commands =
        msgs::open_topic::<msgs::MotorCommand>(&node, msgs::service::MOTOR_COMMAND).unwrap();
    let ours = commands.publisher_builder().create().unwrap();
    let rogue = commands.publisher_builder().create().unwrap();
    let lease_client = msgs::open_request_response::<msgs::LeaseRequest, msgs::LeaseGrant>(
        &node,
        msgs::service::MOTOR_LEASE,
    )
    .unwrap()
    .client_builder()
    .create()
    .unwrap();

    // Ask for the lease until motor-io answers.
    let deadline = Instant::now() + Duration::from_secs(10);
    let grant = 'grant: loop {
        assert!(
            Instant::now() < deadline,
            "motor-io never granted the lease"
        );
        let pending = lease_client
            .send_copy(msgs::LeaseRequest { instance_id: 7 })
            .unwrap();
        for _ in 0..50 {
            if let Ok(Some(r)) = pending.receive() {
                break 'grant *r;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    };
    assert_eq!(grant.instance_id, 7);

    let latest = |until: Duration, send: &dyn Fn()| {
        let start = Instant::now();
        let mut last = None;
        while start.elapsed() < until {
            send();
            while let Ok(Some(s)) = states.receive() {
                last = Some(*s);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        last.expect("motor/state flows")
    };
    let state = latest(Duration::from_millis(800), &|| {
        ours.send_copy(command(7, grant.lease_epoch, 3e-3)).unwrap();
        rogue
            .send_copy(command(99, grant.lease_epoch, 12e-3))
            .unwrap();
    });
    let chi = state.axes[0].chi_in_m;
    assert!(
        (chi - 3e-3).abs() < 0.3e-3,
        "follows the lease holder, not the rogue: {chi}"
    );
    assert_eq!(state.io_flags & msgs::MotorState::HOLDING, 0);

    // The controller falls silent: motor-io holds where it was.
    let state = latest(Duration::from_millis(300), &|| {});
    assert_ne!(
        state.io_flags & msgs::MotorState::HOLDING,
        0,
        "holding after the command timeout"
    );
    assert!(
        (state.axes[0].chi_in_m - chi).abs() < 0.3e-3,
        "held at {}",
        state.axes[0].chi_in_m
    );
    assert!(
        !board::BoardFlags(state.board_flags).has(board::BoardFlags::HEARTBEAT_TIMEOUT),
        "motor-io keeps the board alive"
    );

    assert!(io.terminate().success());
    assert!(rig.terminate().success());
}
