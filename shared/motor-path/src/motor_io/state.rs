//! `motor/state`, built in one place from everything one cycle knows: the
//! board's frame, the link's counters, the guard and the loop's timing.

use super::report::{GuardReport, LoopTiming};
use board::{scale, AxisMode, BoardState, DecodeStats};
use guard::CommandGuard;

/// What one cycle reports.
pub struct CycleReport<'a> {
    /// This cycle's sample number.
    pub seq: u64,
    /// CLOCK_MONOTONIC when the frame was read.
    pub read_ns: u64,
    pub board: &'a BoardState,
    pub link: DecodeStats,
    pub guard: &'a CommandGuard,
    pub report: &'a GuardReport,
    pub timing: &'a LoopTiming,
}

/// Counters saturate rather than wrap in the message's 32 bits.
fn count(n: u64) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

pub fn motor_state(c: &CycleReport) -> msgs::MotorState {
    let lease = c.guard.lease().unwrap_or_default();
    let stats = c.guard.stats();
    let link = &c.link;
    let mut m = msgs::MotorState {
        header: msgs::Header {
            seq: c.seq,
            sample_time_ns: c.read_ns,
        },
        board_time_us: c.board.board_time_us,
        ack_seq: c.board.ack_seq,
        board_flags: c.board.flags.0,
        io_flags: c.report.io_flags(),
        lease_instance_id: lease.instance_id,
        lease_epoch: lease.epoch,
        link_rejected_frames: count(
            link.crc_errors + link.malformed + link.oversize + link.payload_errors,
        ),
        link_lost_frames: count(link.lost),
        rejected_commands: count(stats.rejected_non_finite + stats.rejected_out_of_envelope),
        last_answer_ns: c.timing.last_answer_ns(),
        missed_answers: c.timing.missed_answers(),
        input_ns: c.timing.input_to_wire().0,
        input_to_wire_ns: c.timing.input_to_wire().1,
        ..Default::default()
    };
    let setpoints = c.guard.setpoints();
    for ((out, a), setpoint) in m.axes.iter_mut().zip(&c.board.axes).zip(setpoints) {
        *out = msgs::MotorAxisState {
            chi_in_m: scale::chi_in_m(i64::from(a.encoder_count)),
            t_in_n: scale::t_in_n(i32::from(a.torque_count)),
            encoder_count: i64::from(a.encoder_count),
            torque_count: i32::from(a.torque_count),
            status: a.status.0,
            mode: AxisMode::Position as u8,
            setpoint_m: setpoint.position_m,
            tension_ff_n: setpoint.tension_ff_n,
        };
    }
    m
}
