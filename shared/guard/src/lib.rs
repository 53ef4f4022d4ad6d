//! The command guard: what `motor-io` enforces on every command, whichever
//! controller sent it (defence in depth: the board has its own heartbeat
//! timeout, controllers reject non-finite values, and this guard trusts
//! neither).
//!
//! - Only the holder of the current lease (instance id + epoch) commands.
//! - A command with any non-finite value is rejected, and so is one whose
//!   position lies further outside the stroke than the stroke is long: no
//!   saturating controller asks that, a broken one does, and clamping it
//!   would drive the tendon to the end of its stroke.
//! - Positions are clamped to the stroke, tension feed-forward to its bound.
//! - The set-point moves at most `max_speed * dt` per cycle.
//! - No accepted command for `command_timeout_s`: hold the last set-point
//!   and its tension feed-forward, until a fresh command arrives. (The
//!   load it balanced stays while the tendon holds; dropping it let the
//!   servo sag by load over stiffness, 0.17 mm in a 26 ms host stall, and
//!   the controller's answer to the sag threw the tip 0.12 mm.)
//!
//! Pure: time comes in as an argument, so every rule is tested exactly.

use serde::{Deserialize, Serialize};

pub const AXES: usize = 2;

/// The default slew limit: what the board's servo follows without lag
/// building up. Controllers limit their own set-points to it, so the guard
/// is a backstop, not part of normal control.
pub const MAX_SPEED_M_PER_S: f64 = 0.1;

#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    pub position_min_m: f64,
    pub position_max_m: f64,
    /// Bound on |tension feed-forward|.
    pub tension_ff_max_n: f64,
    pub max_speed_m_per_s: f64,
    pub command_timeout_s: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            position_min_m: -2e-3,
            position_max_m: 18e-3,
            tension_ff_max_n: 20.0,
            max_speed_m_per_s: MAX_SPEED_M_PER_S,
            // The hold shows in `motor/state` a cycle or two later, and the
            // board's frames may come late on a loaded machine: the tendon
            // holds well within 20 ms of the controller's last command.
            command_timeout_s: 0.010,
        }
    }
}

impl Limits {
    /// Checks the limits themselves; the error names the field.
    pub fn validate(&self) -> Result<(), LimitsError> {
        let fields = [
            ("position_min_m", self.position_min_m),
            ("position_max_m", self.position_max_m),
            ("tension_ff_max_n", self.tension_ff_max_n),
            ("max_speed_m_per_s", self.max_speed_m_per_s),
            ("command_timeout_s", self.command_timeout_s),
        ];
        if let Some((name, v)) = fields.iter().find(|(_, v)| !v.is_finite()) {
            return Err(LimitsError::NotFinite {
                field: name,
                value: *v,
            });
        }
        if self.position_min_m >= self.position_max_m {
            return Err(LimitsError::EmptyTravel);
        }
        if self.tension_ff_max_n < 0.0 {
            return Err(LimitsError::NotPositive {
                field: "tension_ff_max_n",
                zero_allowed: true,
            });
        }
        if self.max_speed_m_per_s <= 0.0 {
            return Err(LimitsError::NotPositive {
                field: "max_speed_m_per_s",
                zero_allowed: false,
            });
        }
        if self.command_timeout_s <= 0.0 {
            return Err(LimitsError::NotPositive {
                field: "command_timeout_s",
                zero_allowed: false,
            });
        }
        Ok(())
    }
}

/// Limits that cannot be enforced, by field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LimitsError {
    #[error("limits.{field} = {value}: must be finite")]
    NotFinite { field: &'static str, value: f64 },
    #[error("limits.position_min_m: must be below position_max_m")]
    EmptyTravel,
    #[error("limits.{field}: must {}", if *zero_allowed { "not be negative" } else { "be positive" })]
    NotPositive {
        field: &'static str,
        zero_allowed: bool,
    },
}

/// Who may command: handed over by request-response at a cycle boundary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Lease {
    pub instance_id: u64,
    pub epoch: u64,
}

pub use board::AxisSetpoint;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    pub from: Lease,
    pub axes: [AxisSetpoint; AXES],
}

/// Why a command was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rejection {
    NotLeaseHolder { instance_id: u64, epoch: u64 },
    NonFinite { axis: usize },
    OutOfEnvelope { axis: usize, position_m: f64 },
}

impl Rejection {
    /// The sender holds the lease, but what it sent is no command.
    pub fn is_invalid_command(&self) -> bool {
        !matches!(self, Self::NotLeaseHolder { .. })
    }
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotLeaseHolder { instance_id, epoch } => {
                write!(
                    f,
                    "command from instance {instance_id} epoch {epoch}, which holds no lease"
                )
            }
            Self::NonFinite { axis } => write!(f, "axis {axis}: non-finite position or tension"),
            Self::OutOfEnvelope { axis, position_m } => write!(
                f,
                "axis {axis}: position {position_m} m, far outside the stroke"
            ),
        }
    }
}

/// What the guard did, for `motor/state` flags and logs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GuardStats {
    pub accepted: u64,
    pub rejected_lease: u64,
    pub rejected_non_finite: u64,
    pub rejected_out_of_envelope: u64,
    /// Cycles held for want of a fresh command.
    pub stale_cycles: u64,
    pub clamped: u64,
    pub slew_limited: u64,
}

#[derive(Debug, Clone)]
pub struct CommandGuard {
    limits: Limits,
    lease: Option<Lease>,
    pending: Option<(f64, [AxisSetpoint; AXES])>,
    output: [AxisSetpoint; AXES],
    stats: GuardStats,
    /// The lease holder's latest command was refused as invalid.
    holder_invalid: bool,
}

/// One cycle's output to the board.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    pub axes: [AxisSetpoint; AXES],
    /// True when holding for want of a fresh command.
    pub holding: bool,
    /// Holding because the lease holder's commands are invalid (it is
    /// alive, but broken): a standby should take over.
    pub rejecting: bool,
}

impl CommandGuard {
    /// Starts holding at the measured positions, with no lease granted.
    pub fn new(limits: Limits, measured_positions_m: [f64; AXES]) -> Self {
        Self {
            limits,
            lease: None,
            pending: None,
            output: measured_positions_m.map(|p| AxisSetpoint {
                position_m: if p.is_finite() { p } else { 0.0 },
                tension_ff_n: 0.0,
            }),
            stats: GuardStats::default(),
            holder_invalid: false,
        }
    }

    pub fn stats(&self) -> GuardStats {
        self.stats
    }

    /// The board's link came back after a loss: hold at the measured
    /// positions again (the board relaxed meanwhile, its heartbeat timed
    /// out), keeping the lease and the counts; a fresh command moves on
    /// from there, slew-limited, and a command from before the loss is
    /// never applied.
    pub fn restart_at(&mut self, measured_positions_m: [f64; AXES]) {
        let fresh = Self::new(self.limits, measured_positions_m);
        self.output = fresh.output;
        self.pending = None;
    }

    /// The set-points of the last output (held, while holding).
    pub fn setpoints(&self) -> [AxisSetpoint; AXES] {
        self.output
    }

    pub fn lease(&self) -> Option<Lease> {
        self.lease
    }

    /// Hands the lease to `lease` (the previous holder's commands are now
    /// refused). The previous holder's last command stays the set-point
    /// until the new holder's first arrives, or the timeout holds: a
    /// handover is seamless, not a hold.
    pub fn grant(&mut self, lease: Lease) {
        self.lease = Some(lease);
        self.holder_invalid = false;
    }

    /// Takes a command received at `now_s`.
    pub fn accept(&mut self, now_s: f64, cmd: &Command) -> Result<(), Rejection> {
        if self.lease != Some(cmd.from) {
            self.stats.rejected_lease += 1;
            return Err(Rejection::NotLeaseHolder {
                instance_id: cmd.from.instance_id,
                epoch: cmd.from.epoch,
            });
        }
        let invalid = self.invalid(cmd);
        self.holder_invalid = invalid.is_some();
        match invalid {
            Some(r @ Rejection::NonFinite { .. }) => {
                self.stats.rejected_non_finite += 1;
                return Err(r);
            }
            Some(r) => {
                self.stats.rejected_out_of_envelope += 1;
                return Err(r);
            }
            None => {}
        }
        self.stats.accepted += 1;
        self.pending = Some((now_s, cmd.axes));
        Ok(())
    }

    /// Why the lease holder's `cmd` is no command, if it is not.
    fn invalid(&self, cmd: &Command) -> Option<Rejection> {
        let l = self.limits;
        let stroke_m = l.position_max_m - l.position_min_m;
        let envelope_m = (l.position_min_m - stroke_m)..=(l.position_max_m + stroke_m);
        cmd.axes.iter().enumerate().find_map(|(axis, a)| {
            if !(a.position_m.is_finite() && a.tension_ff_n.is_finite()) {
                Some(Rejection::NonFinite { axis })
            } else if !envelope_m.contains(&a.position_m) {
                Some(Rejection::OutOfEnvelope {
                    axis,
                    position_m: a.position_m,
                })
            } else {
                None
            }
        })
    }

    /// The set-points for this cycle.
    pub fn output(&mut self, now_s: f64, dt_s: f64) -> Output {
        let fresh = self
            .pending
            .filter(|(t, _)| now_s - t <= self.limits.command_timeout_s);
        let Some((_, wanted)) = fresh else {
            self.stats.stale_cycles += 1;
            return Output {
                axes: self.output,
                holding: true,
                rejecting: self.holder_invalid,
            };
        };
        let l = self.limits;
        let step = l.max_speed_m_per_s * dt_s.max(0.0);
        for (out, want) in self.output.iter_mut().zip(wanted) {
            let clamped = want.position_m.clamp(l.position_min_m, l.position_max_m);
            let tension = want
                .tension_ff_n
                .clamp(-l.tension_ff_max_n, l.tension_ff_max_n);
            if clamped != want.position_m || tension != want.tension_ff_n {
                self.stats.clamped += 1;
            }
            let limited = clamped.clamp(out.position_m - step, out.position_m + step);
            if limited != clamped {
                self.stats.slew_limited += 1;
            }
            *out = AxisSetpoint {
                position_m: limited,
                tension_ff_n: tension,
            };
        }
        Output {
            axes: self.output,
            holding: false,
            rejecting: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1e-3;
    const A: Lease = Lease {
        instance_id: 1,
        epoch: 1,
    };
    /// Never granted the lease.
    const ROGUE: Lease = Lease {
        instance_id: 9,
        epoch: 1,
    };

    fn command(from: Lease, position_m: f64, tension_ff_n: f64) -> Command {
        Command {
            from,
            axes: [AxisSetpoint {
                position_m,
                tension_ff_n,
            }; AXES],
        }
    }

    fn guard() -> CommandGuard {
        let mut g = CommandGuard::new(Limits::default(), [1e-3, 1e-3]);
        g.grant(A);
        g
    }

    #[test]
    fn only_the_lease_holder_commands() {
        let mut g = guard();
        assert!(matches!(
            g.accept(0.0, &command(ROGUE, 5e-3, 0.0)),
            Err(Rejection::NotLeaseHolder { .. })
        ));
        let old_epoch = Lease {
            instance_id: 1,
            epoch: 0,
        };
        assert!(g.accept(0.0, &command(old_epoch, 5e-3, 0.0)).is_err());
        assert!(g.output(0.0, DT).holding, "nothing accepted: hold");
        assert_eq!(g.stats().rejected_lease, 2);
        let b = Lease {
            instance_id: 2,
            epoch: 2,
        };
        g.grant(b);
        assert!(
            g.accept(0.0, &command(A, 1e-3, 0.0)).is_err(),
            "the old holder lost the lease"
        );
        assert!(g.accept(0.0, &command(b, 1e-3, 0.0)).is_ok());
    }

    #[test]
    fn a_handover_continues_from_the_old_holders_last_command_without_holding() {
        let mut g = guard();
        g.accept(0.0, &command(A, 1.02e-3, 2.0)).unwrap();
        let before = g.output(0.001, DT);
        g.grant(Lease {
            instance_id: 2,
            epoch: 2,
        });
        let after = g.output(0.002, DT);
        assert!(
            !after.holding,
            "a handover inside the timeout is not a hold"
        );
        assert_eq!(after.axes, before.axes);
        let timeout = Limits::default().command_timeout_s;
        assert!(
            g.output(timeout + 1e-3, DT).holding,
            "unless the new holder stays silent"
        );
    }

    #[test]
    fn non_finite_commands_are_rejected_and_the_guard_holds() {
        let mut g = guard();
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(
                g.accept(0.0, &command(A, bad, 0.0)),
                Err(Rejection::NonFinite { axis: 0 })
            );
            assert_eq!(
                g.accept(0.0, &command(A, 1e-3, bad)),
                Err(Rejection::NonFinite { axis: 0 })
            );
        }
        let out = g.output(0.0, DT);
        assert!(
            out.holding
                && out
                    .axes
                    .iter()
                    .all(|a| a.position_m == 1e-3 && a.tension_ff_n == 0.0)
        );
        assert_eq!(g.stats().rejected_non_finite, 6);
    }

    #[test]
    fn a_position_far_outside_the_stroke_is_refused_not_clamped() {
        let mut g = guard();
        g.accept(0.0, &command(A, 2e-3, 0.0)).unwrap();
        g.output(0.0, DT);
        // 20 mm stroke (-2..18 mm): 37.9 mm is still a (clamped) command.
        assert!(g.accept(0.001, &command(A, 37.9e-3, 0.0)).is_ok());
        for (k, bad) in [38.1e-3, -22.1e-3, 1.0, -1e9].into_iter().enumerate() {
            let t = 0.002 + k as f64 * DT;
            assert_eq!(
                g.accept(t, &command(A, bad, 0.0)),
                Err(Rejection::OutOfEnvelope {
                    axis: 0,
                    position_m: bad
                })
            );
        }
        assert_eq!(g.stats().rejected_out_of_envelope, 4);
        let timeout = Limits::default().command_timeout_s;
        let out = g.output(0.001 + timeout + 1e-6, DT);
        assert!(out.holding && out.rejecting, "holds, and says why");
        assert!(out.axes[0].position_m < 3e-3, "never moved toward them");
        // A valid command clears it.
        g.accept(0.1, &command(A, 2e-3, 0.0)).unwrap();
        let out = g.output(0.1, DT);
        assert!(!out.holding && !out.rejecting);
    }

    #[test]
    fn a_silent_holder_is_not_reported_as_rejected() {
        let mut g = guard();
        let _ = g.accept(0.0, &command(ROGUE, f64::NAN, 0.0));
        let out = g.output(0.0, DT);
        assert!(
            out.holding && !out.rejecting,
            "a rogue's nonsense is not the holder's"
        );
    }

    #[test]
    fn positions_and_tensions_are_clamped() {
        let mut g = guard();
        for k in 0..1000 {
            let t = k as f64 * DT;
            g.accept(t, &command(A, 25e-3, 500.0)).unwrap();
            g.output(t, DT);
        }
        let out = g.output(0.999, DT);
        assert_eq!(out.axes[0].position_m, Limits::default().position_max_m);
        assert_eq!(out.axes[0].tension_ff_n, Limits::default().tension_ff_max_n);
        assert!(g.stats().clamped > 0);
    }

    #[test]
    fn slew_rate_is_limited() {
        let mut g = guard();
        g.accept(0.0, &command(A, 10e-3, 0.0)).unwrap();
        let first = g.output(0.0, DT).axes[0].position_m;
        assert!((first - (1e-3 + 0.1 * DT)).abs() < 1e-12, "{first}");
        assert_eq!(g.stats().slew_limited, AXES as u64);
    }

    #[test]
    fn a_stale_command_makes_the_guard_hold_within_the_timeout() {
        let mut g = guard();
        g.accept(0.0, &command(A, 1.05e-3, 3.0)).unwrap();
        let moving = g.output(0.001, DT);
        assert!(!moving.holding);
        assert_eq!(moving.axes[0].tension_ff_n, 3.0);
        // The controller falls silent: within the timeout, hold.
        let timeout = Limits::default().command_timeout_s;
        let held = g.output(0.0 + timeout + 1e-6, DT);
        assert!(held.holding);
        assert_eq!(
            held.axes[0].position_m, moving.axes[0].position_m,
            "holds the last set-point"
        );
        assert_eq!(
            held.axes[0].tension_ff_n, 3.0,
            "the load it balanced is still there"
        );
        assert!(g.stats().stale_cycles >= 1);
        // A fresh command resumes.
        g.accept(0.1, &command(A, 1.05e-3, 0.0)).unwrap();
        assert!(!g.output(0.1, DT).holding);
    }

    #[test]
    fn starts_holding_at_the_measured_position() {
        let mut g = CommandGuard::new(Limits::default(), [2e-3, f64::NAN]);
        let out = g.output(0.0, DT);
        assert!(out.holding);
        assert_eq!(out.axes[0].position_m, 2e-3);
        assert_eq!(
            out.axes[1].position_m, 0.0,
            "a non-finite reading starts from zero"
        );
    }

    #[test]
    fn bad_limits_name_the_field() {
        let bad = Limits {
            position_min_m: 1.0,
            ..Limits::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("position_min_m"));
        let bad = Limits {
            command_timeout_s: 0.0,
            ..Limits::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("command_timeout_s"));
        assert!(Limits::default().validate().is_ok());
    }

    #[test]
    fn after_a_link_loss_it_holds_where_the_tendon_is_and_keeps_the_lease() {
        let mut g = CommandGuard::new(Limits::default(), [1e-3, 1e-3]);
        let lease = Lease {
            instance_id: 7,
            epoch: 1,
        };
        g.grant(lease);
        let cmd = Command {
            from: lease,
            axes: [AxisSetpoint {
                position_m: 1.05e-3,
                tension_ff_n: 2.0,
            }; AXES],
        };
        g.accept(0.0, &cmd).unwrap();
        assert!(!g.output(0.0, 1e-3).holding);
        // The link is lost; it comes back with the board relaxed to 0.2 mm.
        g.restart_at([0.2e-3, f64::NAN]);
        let out = g.output(0.5, 1e-3);
        assert!(
            out.holding,
            "the command from before the loss is not applied"
        );
        assert_eq!(out.axes[0].position_m, 0.2e-3);
        assert_eq!(
            out.axes[1].position_m, 0.0,
            "a non-finite reading holds at 0"
        );
        assert_eq!(g.lease(), Some(lease));
        // A fresh command from the holder moves on, slew-limited.
        g.accept(0.501, &cmd).unwrap();
        let out = g.output(0.501, 1e-3);
        let step = Limits::default().max_speed_m_per_s * 1e-3;
        assert!((out.axes[0].position_m - (0.2e-3 + step)).abs() < 1e-12);
    }
}
