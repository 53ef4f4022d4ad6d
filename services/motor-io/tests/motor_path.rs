//! The motor path as processes: `rig-sim` (board on a pseudo-terminal) and
//! `motor-io`, with this test as the controller. Only the lease holder moves
//! the tendon; a rogue publisher is ignored; when the controller falls
//! silent, `motor-io` holds; a lost board link is reopened.

use std::time::{Duration, Instant};
use testkit::{LiveRig, Start};

fn command(instance_id: u64, lease_epoch: u64, position_m: f64) -> msgs::MotorCommand {
    msgs::MotorCommand {
        instance_id,
        lease_epoch,
        axes: [msgs::AxisSetpoint {
            position_m,
            tension_ff_n: 0.0,
        }; msgs::DOFS],
        ..Default::default()
    }
}

#[test]
fn only_the_lease_holder_moves_the_tendon_and_silence_holds() {
    let mut rig = LiveRig::system(
        env!("CARGO_BIN_EXE_motor-io"),
        "m",
        None,
        &[Start::new("rig-sim", &[]), Start::new("motor-io", &[])],
    );
    let tag = rig.domain.clone();

    let node = node::open_node(&node::Domain::new(&tag).unwrap(), "test-controller").unwrap();
    let states = msgs::subscriber::<msgs::MotorState>(&node, msgs::service::MOTOR_STATE).unwrap();
    let commands =
        msgs::open_topic::<msgs::MotorCommand>(&node, msgs::service::MOTOR_COMMAND).unwrap();
    let ours = commands.publisher_builder().create().unwrap();
    let rogue = commands.publisher_builder().create().unwrap();
    let lease_client =
        msgs::client::<msgs::LeaseRequest, msgs::LeaseGrant>(&node, msgs::service::MOTOR_LEASE)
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
    const LOAD_FF_N: f64 = 1.5;
    let state = latest(Duration::from_millis(800), &|| {
        let mut cmd = command(7, grant.lease_epoch, 3e-3);
        cmd.axes[0].tension_ff_n = LOAD_FF_N;
        ours.send_copy(cmd).unwrap();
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
    // With the feed-forward it had (dropped, the servo sagged by the load
    // over its stiffness), and says so for a controller taking over.
    assert_eq!(
        (state.axes[0].tension_ff_n, state.axes[1].tension_ff_n),
        (LOAD_FF_N, 0.0)
    );
    assert!(
        !board::BoardFlags(state.board_flags).has(board::BoardFlags::HEARTBEAT_TIMEOUT),
        "motor-io keeps the board alive"
    );

    assert!(rig.take("motor-io").terminate().success());
    rig.stop();
}

/// The whole motor path with the real controller: rig-sim (with `rig_args`),
/// motor-io, reference and a feedback controller.
fn start_loop(tag: &str, rig_args: &[&str]) -> LiveRig {
    LiveRig::system(
        env!("CARGO_BIN_EXE_motor-io"),
        tag,
        None,
        &[
            Start::new("rig-sim", rig_args),
            Start::new("motor-io", &[]),
            Start::new("reference", &[]),
            Start::new("controller", &[]),
        ],
    )
}

/// Collects truth and state for `span`.
fn watch(tag: &str, span: Duration) -> (Vec<msgs::Truth>, Vec<msgs::MotorState>) {
    let node = node::open_node(&node::Domain::new(tag).unwrap(), "test-watch").unwrap();
    let truth = msgs::subscriber::<msgs::Truth>(&node, msgs::service::TRUTH).unwrap();
    let states = msgs::subscriber::<msgs::MotorState>(&node, msgs::service::MOTOR_STATE).unwrap();
    let (mut t, mut s) = (vec![], vec![]);
    let start = Instant::now();
    while start.elapsed() < span {
        while let Ok(Some(x)) = truth.receive() {
            t.push(*x);
        }
        while let Ok(Some(x)) = states.receive() {
            s.push(*x);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    (t, s)
}

/// The states after a lost link came back: held at first (the command
/// from before the loss is not applied), then commanded again.
fn holds_then_obeys(after: &[msgs::MotorState]) {
    let holding = |s: &msgs::MotorState| s.io_flags & msgs::MotorState::HOLDING != 0;
    let first = after.first().expect("motor-io reads the board again");
    assert!(
        holding(first),
        "it holds at first: the command from before the loss is not applied"
    );
    assert!(
        after.iter().any(|s| !holding(s)),
        "the controller commands again"
    );
}

fn wait_until_commanding(tag: &str) {
    let deadline = Instant::now() + Duration::from_secs(15);
    loop {
        let (_, states) = watch(tag, Duration::from_millis(100));
        if states
            .iter()
            .any(|s| s.io_flags & msgs::MotorState::HOLDING == 0)
        {
            return;
        }
        assert!(Instant::now() < deadline, "the controller never commanded");
    }
}

#[test]
fn sigkill_of_motor_io_makes_the_emulated_board_relax_the_tendons() {
    let mut rig = start_loop("k", &[]);
    let tag = rig.domain.clone();
    wait_until_commanding(&tag);
    let (truth, _) = watch(&tag, Duration::from_millis(1500));
    let pulled_m = truth.last().unwrap().chi_in_m[0];
    assert!(
        pulled_m > 1e-3,
        "the reference pulls the tendon: {pulled_m} m"
    );
    rig.kill("motor-io");
    let (truth, _) = watch(&tag, Duration::from_millis(800));
    let relaxed_m = truth.last().unwrap().chi_in_m[0];
    assert!(
        relaxed_m < 0.3 * pulled_m,
        "relaxed toward rest: {relaxed_m} m after {pulled_m} m"
    );
    rig.stop();
}

#[test]
fn a_corrupt_byte_stream_is_survived_and_counted() {
    // 5 % of the board's frames with a flipped bit.
    let mut rig = start_loop("c", &["--line-noise-per-mille", "50"]);
    let tag = rig.domain.clone();
    wait_until_commanding(&tag);
    let (truth, states) = watch(&tag, Duration::from_secs(2));
    let first = states.first().unwrap();
    let last = states.last().unwrap();
    let rejected = last.link_rejected_frames - first.link_rejected_frames;
    assert!(
        rejected > 20,
        "about 100 corrupt frames in 2 s, {rejected} counted"
    );
    // Counted by sequence numbers against the frames the board sent (one
    // per rig cycle, one truth sample each), so a loaded machine that slows
    // the rig or this watcher does not read as a stalled motor-io. A late
    // motor-io drops frames queued behind a newer one (by design): three
    // busy loops on two cores cost it 25 %, so the floor is half; a decoder
    // the noise wedged for a second would fall below it.
    let seq_span = |first: &msgs::Header, last: &msgs::Header| last.seq - first.seq;
    let board_frames = seq_span(
        &truth.first().unwrap().header,
        &truth.last().unwrap().header,
    );
    let published = seq_span(&first.header, &last.header);
    assert!(
        board_frames > 200,
        "the rig ran: {board_frames} cycles in 2 s"
    );
    assert!(
        2 * published > board_frames,
        "motor/state keeps flowing: {published} states for {board_frames} board frames"
    );
    let holding = states
        .iter()
        .filter(|s| s.io_flags & msgs::MotorState::HOLDING != 0)
        .count();
    // Starved by the noise, the loop would hold at every corrupt frame
    // (about 100 in 2 s); a shared machine's stall may cost one or two.
    assert!(holding <= 5, "the loop starved: {holding} holding states");
    // The tendon still follows its commands (the proximal end moves).
    let span = truth.iter().map(|t| t.chi_in_m[0]).fold(f64::MIN, f64::max)
        - truth.iter().map(|t| t.chi_in_m[0]).fold(f64::MAX, f64::min);
    assert!(span > 0.2e-3, "proximal end moved {span} m");
    let io = rig.take("motor-io");
    assert!(io.terminate().success(), "motor-io survived the noise");
    rig.stop();
}

#[test]
fn a_lost_board_link_is_reopened_and_the_loop_resumes_without_a_restart() {
    let mut rig = start_loop("r", &[]);
    let tag = rig.domain.clone();
    wait_until_commanding(&tag);
    // The board vanishes (its pseudo-terminal with it), as a pulled cable
    // or an unplugged adapter.
    rig.kill("rig-sim");
    let (_, during) = watch(&tag, Duration::from_millis(500));
    assert!(
        during.len() < 10,
        "no board, no states: {} in 0.5 s",
        during.len()
    );
    // It comes back on the same path.
    rig.start_one(Start::new("rig-sim", &[]));
    let (_, after) = watch(&tag, Duration::from_secs(3));
    // The new board's clock starts afresh: where it went back is the first
    // state after the link came back (a new subscriber is also handed the
    // last samples from before the loss).
    let back = after
        .windows(2)
        .position(|w| w[1].board_time_us < w[0].board_time_us)
        .map_or(0, |i| i + 1);
    let after = &after[back..];
    holds_then_obeys(after);
    let io = rig.take("motor-io");
    assert!(io.terminate().success(), "motor-io stayed up throughout");
    rig.stop();
}

#[test]
fn a_pulled_serial_cable_is_survived_in_process_holding_until_a_fresh_command() {
    let mut rig = start_loop("u", &[]);
    let tag = rig.domain.clone();
    wait_until_commanding(&tag);
    let capstan = testkit::sibling_binary(env!("CARGO_BIN_EXE_motor-io"), "capstan");
    let pull = ["fault", "serial", "--unplug-ms", "500", "--domain", &tag];
    testkit::succeed(std::process::Command::new(&capstan).args(pull));
    let (_, states) = watch(&tag, Duration::from_secs(3));
    // While the cable is out, no board frame, no state.
    let (i, gap_ns) = states
        .windows(2)
        .map(|w| w[1].header.sample_time_ns - w[0].header.sample_time_ns)
        .enumerate()
        .max_by_key(|&(_, ns)| ns)
        .expect("states before and after");
    let gap_s = gap_ns as f64 * 1e-9;
    assert!((0.4..2.0).contains(&gap_s), "the link was out {gap_s} s");
    let (before, after) = (&states[i], &states[i + 1..]);
    assert_eq!(
        after[0].header.seq,
        before.header.seq + 1,
        "the same motor-io publishes on: reconnected in-process"
    );
    holds_then_obeys(after);
    eprintln!("the link was out {gap_s:.3} s");
    let io = rig.take("motor-io");
    assert!(io.terminate().success(), "motor-io stayed up throughout");
    rig.stop();
}
