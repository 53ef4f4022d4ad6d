//! The board's side of the protocol, as the STM32 firmware behaves: it
//! applies valid commands, acknowledges them, and relaxes every tendon to
//! pre-tension when no valid command or heartbeat has arrived for
//! [`HEARTBEAT_TIMEOUT_US`]. `rig-sim` wraps it around the truth plant.

use crate::message::{BoardFlags, Message, AXES};
use crate::scale;
use crate::setpoint::AxisOrder;

/// No valid command or heartbeat for this long: relax.
pub const HEARTBEAT_TIMEOUT_US: u32 = 50_000;

/// What the motors are told after the board's own logic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Drive {
    /// Hold this encoder position.
    Position(i32),
    /// Pull with this tension, millinewtons.
    Tension(i32),
    /// Back to the rest position at pre-tension.
    Relax,
    Off,
}

#[derive(Debug, Clone)]
pub struct BoardLogic {
    orders: [AxisOrder; AXES],
    last_valid_us: Option<u32>,
    ack_seq: u16,
    timed_out: bool,
}

impl Default for BoardLogic {
    fn default() -> Self {
        Self::new()
    }
}

impl BoardLogic {
    /// At power-up the board waits, relaxed, for its first command.
    pub fn new() -> Self {
        Self {
            orders: [AxisOrder::default(); AXES],
            last_valid_us: None,
            ack_seq: 0,
            timed_out: true,
        }
    }

    /// Takes a decoded message from the PC at board time `now_us`.
    pub fn receive(&mut self, now_us: u32, msg: &Message) {
        match *msg {
            Message::Command { seq, axes } => {
                self.orders = axes;
                self.ack_seq = seq;
                self.last_valid_us = Some(now_us);
            }
            Message::Heartbeat { seq } => {
                self.ack_seq = seq;
                self.last_valid_us = Some(now_us);
            }
            Message::State(_) => {} // not for the board
        }
    }

    /// The drive per axis at board time `now_us`.
    pub fn drive(&mut self, now_us: u32, hold_at: [i32; AXES]) -> [Drive; AXES] {
        self.timed_out = self
            .last_valid_us
            .is_none_or(|t| now_us.wrapping_sub(t) > HEARTBEAT_TIMEOUT_US);
        let mut out = [Drive::Relax; AXES];
        if self.timed_out {
            return out;
        }
        for ((d, order), hold) in out.iter_mut().zip(&self.orders).zip(hold_at) {
            *d = match *order {
                AxisOrder::Off => Drive::Off,
                AxisOrder::Hold => Drive::Position(hold),
                AxisOrder::Position(s) => {
                    Drive::Position(counts(scale::encoder_count(s.position_m)))
                }
                AxisOrder::Tension { tension_n } => {
                    Drive::Tension(counts((tension_n * 1e3).round() as i64))
                }
            };
        }
        out
    }

    /// The load feed-forward per axis, millinewtons: only for an axis in
    /// position mode under a live heartbeat (a relaxed or holding axis
    /// feeds nothing forward).
    pub fn load_ff_mn(&self) -> [i16; AXES] {
        self.orders.map(|order| match (self.timed_out, order) {
            (false, AxisOrder::Position(s)) => (s.tension_ff_n * 1e3)
                .round()
                .clamp(f64::from(i16::MIN), f64::from(i16::MAX))
                as i16,
            _ => 0,
        })
    }

    pub fn ack_seq(&self) -> u16 {
        self.ack_seq
    }

    pub fn flags(&self) -> BoardFlags {
        BoardFlags(if self.timed_out {
            BoardFlags::HEARTBEAT_TIMEOUT
        } else {
            0
        })
    }
}

/// The firmware's counts are 32 bits wide.
fn counts(v: i64) -> i32 {
    v.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn position(seq: u16, counts: i32) -> Message {
        Message::Command {
            seq,
            axes: [AxisOrder::Position(crate::AxisSetpoint {
                position_m: scale::chi_in_m(i64::from(counts)),
                tension_ff_n: 0.0,
            }); AXES],
        }
    }

    #[test]
    fn relaxed_until_the_first_command_then_follows_it() {
        let mut b = BoardLogic::new();
        assert_eq!(b.drive(0, [0; AXES]), [Drive::Relax; AXES]);
        assert!(b.flags().has(BoardFlags::HEARTBEAT_TIMEOUT));
        b.receive(1_000, &position(7, 500));
        assert_eq!(b.drive(1_500, [0; AXES]), [Drive::Position(500); AXES]);
        assert_eq!(b.ack_seq(), 7);
        assert!(!b.flags().has(BoardFlags::HEARTBEAT_TIMEOUT));
    }

    #[test]
    fn relaxes_after_fifty_ms_without_a_valid_frame() {
        let mut b = BoardLogic::new();
        b.receive(0, &position(1, 500));
        assert_eq!(
            b.drive(HEARTBEAT_TIMEOUT_US, [0; AXES])[0],
            Drive::Position(500)
        );
        assert_eq!(
            b.drive(HEARTBEAT_TIMEOUT_US + 1, [0; AXES])[0],
            Drive::Relax
        );
        // A heartbeat alone keeps the last setpoints alive.
        b.receive(60_000, &Message::Heartbeat { seq: 2 });
        assert_eq!(b.drive(60_001, [0; AXES])[0], Drive::Position(500));
    }

    #[test]
    fn the_load_feed_forward_reaches_the_servo_only_in_position_mode_and_alive() {
        let mut b = BoardLogic::new();
        let mut cmd = position(1, 500);
        if let Message::Command { axes, .. } = &mut cmd {
            if let AxisOrder::Position(s) = &mut axes[0] {
                s.tension_ff_n = 2.5;
            }
            // A holding axis has no feed-forward to carry.
            axes[1] = AxisOrder::Hold;
        }
        b.receive(0, &cmd);
        b.drive(1_000, [0; AXES]);
        assert_eq!(b.load_ff_mn(), [2_500, 0, 0]);
        b.drive(HEARTBEAT_TIMEOUT_US + 1, [0; AXES]);
        assert_eq!(b.load_ff_mn(), [0; AXES], "relaxed: nothing fed forward");
    }

    #[test]
    fn hold_keeps_the_given_position_and_time_wraps() {
        let mut b = BoardLogic::new();
        let hold = Message::Command {
            seq: 3,
            axes: [AxisOrder::Hold; AXES],
        };
        b.receive(u32::MAX - 10, &hold);
        assert_eq!(
            b.drive(5, [42; AXES]),
            [Drive::Position(42); AXES],
            "board time wraps"
        );
    }
}
