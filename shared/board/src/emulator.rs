//! The board's side of the protocol, as the STM32 firmware behaves: it
//! applies valid commands, acknowledges them, and relaxes every tendon to
//! pre-tension when no valid command or heartbeat has arrived for
//! [`HEARTBEAT_TIMEOUT_US`]. `rig-sim` wraps it around the truth plant.

use crate::message::{AxisMode, AxisSetpoint, BoardFlags, Message, AXES};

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
    setpoints: [AxisSetpoint; AXES],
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
            setpoints: [AxisSetpoint::default(); AXES],
            last_valid_us: None,
            ack_seq: 0,
            timed_out: true,
        }
    }

    /// Takes a decoded message from the PC at board time `now_us`.
    pub fn receive(&mut self, now_us: u32, msg: &Message) {
        match *msg {
            Message::Command { seq, axes } => {
                self.setpoints = axes;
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
        for ((d, s), hold) in out.iter_mut().zip(&self.setpoints).zip(hold_at) {
            *d = match s.mode {
                AxisMode::Off => Drive::Off,
                AxisMode::Hold => Drive::Position(hold),
                AxisMode::Position => Drive::Position(s.value),
                AxisMode::Tension => Drive::Tension(s.value),
            };
        }
        out
    }

    /// The load feed-forward per axis, millinewtons: only for an axis in
    /// position mode under a live heartbeat (a relaxed or holding axis
    /// feeds nothing forward).
    pub fn load_ff_mn(&self) -> [i16; AXES] {
        self.setpoints.map(|s| match (self.timed_out, s.mode) {
            (false, AxisMode::Position) => s.load_ff_mn,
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

#[cfg(test)]
mod tests {
    use super::*;

    fn position(seq: u16, counts: i32) -> Message {
        Message::Command {
            seq,
            axes: [AxisSetpoint {
                mode: AxisMode::Position,
                value: counts,
                load_ff_mn: 0,
            }; AXES],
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
            axes[0].load_ff_mn = 2_500;
            axes[1].mode = AxisMode::Hold;
            axes[1].load_ff_mn = 2_500;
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
            axes: [AxisSetpoint {
                mode: AxisMode::Hold,
                value: 0,
                load_ff_mn: 0,
            }; AXES],
        };
        b.receive(u32::MAX - 10, &hold);
        assert_eq!(
            b.drive(5, [42; AXES]),
            [Drive::Position(42); AXES],
            "board time wraps"
        );
    }
}
