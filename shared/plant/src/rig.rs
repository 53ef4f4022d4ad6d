//! The simulated rig: one endoscope (two bending DOFs in one insertion tube),
//! its motor servos and sensors, the configuration schedule and the ADS.
//!
//! The outputs are split by who may see them: [`BoardReading`] and
//! [`AdsSample`] are what a controller gets; [`Truth`] is for evaluation only.

use crate::ads::{AdsModel, AdsParams, AdsSample};
use crate::chain::SheathChain;
use crate::endoscope::Endoscope;
use crate::motor::{MotorServo, ServoParams};
use crate::schedule::ConfigSchedule;
use crate::sensors::{read_axis, AxisReading};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use board::AxisSetpoint;

/// The motor board's report: both axes, sampled at the step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BoardReading {
    pub axes: [AxisReading; 2],
}

impl BoardReading {
    /// The axes of the board's state frame: the counts in the frame's
    /// widths, saturated rather than wrapped (the unused third axis reads 0).
    pub fn frame_axes(&self) -> [board::AxisState; board::AXES] {
        let mut axes = [board::AxisState::default(); board::AXES];
        for (a, r) in axes.iter_mut().zip(&self.axes) {
            a.encoder_count =
                r.encoder_count
                    .clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
            a.torque_count =
                r.torque_count
                    .clamp(i32::from(i16::MIN), i32::from(i16::MAX)) as i16;
        }
        axes
    }
}

/// Ground truth, for evaluation only.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    pub time_s: f64,
    pub phi_l_rad: f64,
    pub chi_in_m: [f64; 2],
    pub chi_out_m: [f64; 2],
    pub t_in_n: [f64; 2],
    pub t_out_n: [f64; 2],
    pub theta_rad: [f64; 2],
}

/// The bench instruments on a detached bending section (calibration only):
/// tendon displacement and tension measured where the tendon enters it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchReading {
    pub chi_out_m: [f64; 2],
    pub t_out_n: [f64; 2],
}

/// Bench instrument noise (the paper's measurement accuracy, 0.01 mm).
const BENCH_DISPLACEMENT_NOISE_M: f64 = 0.01e-3;
const BENCH_TENSION_NOISE_N: f64 = 0.05;

#[derive(Debug, Clone)]
pub struct Rig {
    endoscope: Endoscope,
    schedule: ConfigSchedule,
    chains: [SheathChain; 2],
    motors: [MotorServo; 2],
    /// Last finite setpoint per axis: what the board holds on a bad command.
    held_setpoint_m: [f64; 2],
    ads: AdsModel,
    rng: ChaCha8Rng,
    time_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigOutput {
    pub board: BoardReading,
    /// A new ADS sample, when one is delivered at this step.
    pub ads: Option<AdsSample>,
    pub truth: Truth,
}

impl Rig {
    pub fn new(endoscope: Endoscope, schedule: ConfigSchedule, ads: AdsParams, seed: u64) -> Self {
        Self {
            chains: endoscope.dofs.map(|d| SheathChain::new(d.chain)),
            motors: [MotorServo::new(ServoParams::default()); 2],
            held_setpoint_m: [0.0; 2],
            endoscope,
            schedule,
            ads: AdsModel::new(ads),
            rng: ChaCha8Rng::seed_from_u64(seed),
            time_s: 0.0,
        }
    }

    pub fn endoscope(&self) -> &Endoscope {
        &self.endoscope
    }

    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Runs `schedule` (in scenario time) again from `in_s` from now: the
    /// tube returns from where it is to the schedule's start, then follows
    /// it. The tendons and their friction keep their state, as on a bench.
    /// A run that began already (`in_s` <= 0) is joined where it is.
    pub fn rerun(&mut self, schedule: &ConfigSchedule, in_s: f64) {
        let now_s = self.time_s;
        self.schedule = if in_s > 0.0 {
            let from_deg = self.schedule.phi_l_rad(now_s).to_degrees();
            ConfigSchedule::rerun(schedule, from_deg, now_s, now_s + in_s)
        } else {
            schedule.clone().delayed(now_s + in_s)
        };
    }

    /// Advances the rig by `dt_s` under the board commands.
    pub fn step(&mut self, commands: [AxisSetpoint; 2], dt_s: f64) -> RigOutput {
        self.time_s += dt_s;
        let phi_l = self.schedule.phi_l_rad(self.time_s);
        for (dof, cmd) in commands.into_iter().enumerate() {
            let chain = &mut self.chains[dof];
            let load = chain.t_in_n() - chain.params().t0_n;
            if cmd.position_m.is_finite() {
                self.held_setpoint_m[dof] = cmd.position_m;
            }
            let setpoint = self.held_setpoint_m[dof];
            let ff = if cmd.tension_ff_n.is_finite() {
                cmd.tension_ff_n
            } else {
                0.0
            };
            self.motors[dof].step(setpoint, load, ff, dt_s);
            let interior = (chain.params().nodes - 1) as f64;
            chain.step(self.motors[dof].position_m(), |_| phi_l / interior);
        }
        let truth = self.truth(phi_l);
        let board = BoardReading {
            axes: [0, 1].map(|d| read_axis(truth.chi_in_m[d], truth.t_in_n[d], &mut self.rng)),
        };
        let ads = self
            .ads
            .step(self.time_s, truth.theta_rad, phi_l, &mut self.rng);
        RigOutput { board, ads, truth }
    }

    fn truth(&self, phi_l_rad: f64) -> Truth {
        let chi_out_m = [0, 1].map(|d| self.chains[d].chi_out_m());
        Truth {
            time_s: self.time_s,
            phi_l_rad,
            chi_in_m: [0, 1].map(|d| self.chains[d].chi_in_m()),
            chi_out_m,
            t_in_n: [0, 1].map(|d| self.chains[d].t_in_n()),
            t_out_n: [0, 1].map(|d| self.chains[d].t_out_n()),
            theta_rad: [0, 1].map(|d| chi_out_m[d] / self.endoscope.dofs[d].bend_radius_m),
        }
    }

    /// Reads the calibration bench instruments (only on the calibration rig).
    pub fn bench_reading(&mut self) -> BenchReading {
        let dn = Normal::new(0.0, BENCH_DISPLACEMENT_NOISE_M).expect("valid constant");
        let tn = Normal::new(0.0, BENCH_TENSION_NOISE_N).expect("valid constant");
        BenchReading {
            chi_out_m: [0, 1].map(|d| self.chains[d].chi_out_m() + dn.sample(&mut self.rng)),
            t_out_n: [0, 1].map(|d| self.chains[d].t_out_n() + tn.sample(&mut self.rng)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::endoscope::{EndoscopeKind, Tool};

    fn rig(phi_deg: f64) -> Rig {
        Rig::new(
            Endoscope::nominal(EndoscopeKind::Gastroscope, Tool::BiopsyForceps),
            ConfigSchedule::constant(phi_deg),
            AdsParams::default(),
            9,
        )
    }

    #[test]
    fn same_seed_same_trajectory() {
        let run = || {
            let mut r = rig(160.0);
            (0..3000)
                .map(|k| {
                    let x = 4e-3 * (k as f64 * 1e-3).sin();
                    r.step(
                        [AxisSetpoint {
                            position_m: x,
                            tension_ff_n: 0.0,
                        }; 2],
                        1e-3,
                    )
                    .truth
                    .chi_out_m[0]
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(), run());
    }

    #[test]
    fn non_finite_command_holds_position() {
        let mut r = rig(90.0);
        for _ in 0..500 {
            r.step(
                [AxisSetpoint {
                    position_m: 3e-3,
                    tension_ff_n: 0.0,
                }; 2],
                1e-3,
            );
        }
        let before = r.step(
            [AxisSetpoint {
                position_m: 3e-3,
                tension_ff_n: 0.0,
            }; 2],
            1e-3,
        );
        let mut last = before;
        for _ in 0..100 {
            last = r.step(
                [AxisSetpoint {
                    position_m: f64::NAN,
                    tension_ff_n: f64::INFINITY,
                }; 2],
                1e-3,
            );
        }
        assert!((last.truth.chi_in_m[0] - before.truth.chi_in_m[0]).abs() < 1e-5);
    }

    #[test]
    fn distal_lags_more_at_larger_angle() {
        let lag = |deg: f64| {
            let mut r = rig(deg);
            let mut worst = 0.0_f64;
            for k in 0..6000 {
                let x = 4e-3 + 3e-3 * (std::f64::consts::TAU * 0.3 * k as f64 * 1e-3).sin();
                let o = r.step(
                    [AxisSetpoint {
                        position_m: x,
                        tension_ff_n: 0.0,
                    }; 2],
                    1e-3,
                );
                if k > 2000 {
                    worst = worst.max((o.truth.chi_in_m[0] - o.truth.chi_out_m[0]).abs());
                }
            }
            worst
        };
        assert!(lag(45.0) < lag(160.0) && lag(160.0) < lag(450.0));
    }
}
