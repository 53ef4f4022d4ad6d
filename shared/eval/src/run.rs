//! One run of one scheme on the simulated rig: the offline, faster than real
//! time counterpart of the live system. Only this evaluation code touches
//! the plant's truth; the controller gets [`Measurements`] built from the
//! board and ADS readings.

use crate::scenario::{Scenario, Sensing};
use crate::sensing::ImuSensing;
use control::{
    Calibration, Command, Controller, Gains, Handover, Measurements, Proximal, Reference, Scheme,
    Shape, Travel, DOFS,
};
use plant::{AxisCommand, Endoscope, RigOutput, RigScenario};

/// What a run leaves for metrics and plots, one row per control cycle.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    pub time_s: Vec<f64>,
    pub chi_ref_m: Vec<[f64; 2]>,
    pub chi_out_m: Vec<[f64; 2]>,
    pub chi_in_m: Vec<[f64; 2]>,
    pub phi_l_rad: Vec<f64>,
}

impl Trace {
    /// The samples before `duration_s`.
    pub fn truncated(&self, duration_s: f64) -> Trace {
        let n = self.time_s.partition_point(|&t| t < duration_s);
        Trace {
            time_s: self.time_s[..n].to_vec(),
            chi_ref_m: self.chi_ref_m[..n].to_vec(),
            chi_out_m: self.chi_out_m[..n].to_vec(),
            chi_in_m: self.chi_in_m[..n].to_vec(),
            phi_l_rad: self.phi_l_rad[..n].to_vec(),
        }
    }

    /// Appends one sample.
    pub fn push(
        &mut self,
        time_s: f64,
        chi_ref_m: [f64; 2],
        chi_out_m: [f64; 2],
        chi_in_m: [f64; 2],
        phi_l_rad: f64,
    ) {
        self.time_s.push(time_s);
        self.chi_ref_m.push(chi_ref_m);
        self.chi_out_m.push(chi_out_m);
        self.chi_in_m.push(chi_in_m);
        self.phi_l_rad.push(phi_l_rad);
    }
}

/// What the controller may see of one rig step.
pub fn measurements(out: &RigOutput) -> Measurements {
    Measurements {
        time_s: out.truth.time_s,
        proximal: out.board.axes.map(|a| Proximal {
            chi_in_m: a.chi_in_m(),
            t_in_n: a.t_in_n(),
        }),
        shape: out.ads.map(|a| Shape {
            sample_time_s: a.sample_time_s,
            theta_rad: a.theta_rad,
            phi_l_rad: a.phi_l_rad,
        }),
        configuration: None,
    }
}

/// `motor-io`'s command guard (limits, slew rate, finite checks) between
/// the controller and the board offline too, so offline runs see what the
/// live motor path does to a command.
pub struct OfflineGuard(guard::CommandGuard);

impl OfflineGuard {
    const LEASE: guard::Lease = guard::Lease {
        instance_id: 1,
        epoch: 1,
    };

    pub fn new() -> Self {
        let mut g = guard::CommandGuard::new(guard::Limits::default(), [0.0; 2]);
        g.grant(Self::LEASE);
        Self(g)
    }

    /// What the board is told at `time_s` when the controller sent `cmd`.
    pub fn apply(&mut self, time_s: f64, cmd: &Command, dt_s: f64) -> [AxisCommand; 2] {
        let command = guard::Command {
            from: Self::LEASE,
            axes: cmd.axes.map(|a| guard::AxisSetpoint {
                position_m: a.position_m,
                tension_ff_n: a.tension_ff_n,
            }),
        };
        // A refused (non-finite) command leaves the guard holding, as live.
        let _ = self.0.accept(time_s, &command);
        self.0.output(time_s, dt_s).axes.map(|a| AxisCommand {
            position_m: a.position_m,
            tension_ff_n: a.tension_ff_n,
        })
    }
}

impl Default for OfflineGuard {
    fn default() -> Self {
        Self::new()
    }
}

/// The rig, sensed as the scenario says, behind the offline command guard,
/// one control cycle at a time: what every offline run steps, and what the
/// tests that switch schemes mid-run drive.
pub struct GuardedRig {
    rig: plant::Rig,
    /// The emulated modules when the scenario senses through them; else
    /// the rig's own ADS measurement model.
    imu: Option<ImuSensing>,
    guard: OfflineGuard,
    command: Command,
    /// Each tendon's measured path, for a scheme switched in.
    travel: [Travel; DOFS],
    dt_s: f64,
}

impl GuardedRig {
    /// The rig's clock starts `schedule_delay_s` before scenario time 0.
    pub fn new(
        scenario: &Scenario,
        endoscope: Endoscope,
        seed: u64,
        schedule_delay_s: f64,
    ) -> Self {
        let schedule = scenario.schedule().delayed(schedule_delay_s);
        Self {
            rig: plant::Rig::new(endoscope, schedule, scenario.ads_params(), seed),
            imu: (scenario.ads.sensing == Sensing::Imu).then(|| ImuSensing::new(scenario, seed)),
            guard: OfflineGuard::new(),
            command: Command::default(),
            travel: Default::default(),
            dt_s: scenario.control_period_s,
        }
    }

    /// One cycle: the last command through the guard to the board, then
    /// `controller`'s next from what that step measured, toward the
    /// reference at the rig's time. Returns the step and that reference.
    pub fn step(
        &mut self,
        controller: &mut dyn Controller,
        reference_at: impl FnOnce(f64) -> Reference,
    ) -> (RigOutput, Reference) {
        let dt = self.dt_s;
        let board = self.guard.apply(self.rig.time_s(), &self.command, dt);
        let mut out = self.rig.step(board, dt);
        if let Some(imu) = &mut self.imu {
            out.ads = imu.sense(&out.truth);
        }
        let reference = reference_at(out.truth.time_s);
        let m = Measurements {
            configuration: self.imu.as_mut().and_then(ImuSensing::take_configuration),
            ..measurements(&out)
        };
        for (t, p) in self.travel.iter_mut().zip(&m.proximal) {
            t.observe(p.chi_in_m);
        }
        self.command = controller.step(&m, &reference, dt);
        (out, reference)
    }

    /// The controller's last command.
    pub fn command(&self) -> &Command {
        &self.command
    }

    /// What a scheme switched in now takes over.
    pub fn handover(&self) -> Handover {
        Handover {
            command: self.command,
            travel: self.travel,
        }
    }
}

/// Runs `controller` on `endoscope` through the scenario.
pub fn run_controller(
    scenario: &Scenario,
    endoscope: Endoscope,
    controller: &mut dyn Controller,
    seed: u64,
) -> Trace {
    let refs = scenario.references(seed);
    run_with_reference(scenario, endoscope, controller, seed, |t| {
        let r = refs.each_ref().map(|r| r.at(t));
        Reference {
            chi_ref_m: r.map(|x| x.0),
            chi_ref_rate_m_per_s: r.map(|x| x.1),
        }
    })
}

/// How long a run holds the reference's start before scenario time 0, as
/// the live system does: it is up and commanding (about 2-2.5 s of the
/// experiment's 3 s start margin), so the tendons sit at the first
/// set-point when the reference starts to move.
pub const PRE_ROLL_S: f64 = 1.0;

/// Runs `controller` through the scenario's configuration schedule with
/// the reference given as a function of scenario time, after the
/// [`PRE_ROLL_S`] hold at its start.
pub fn run_with_reference(
    scenario: &Scenario,
    endoscope: Endoscope,
    controller: &mut dyn Controller,
    seed: u64,
    reference_at: impl Fn(f64) -> Reference,
) -> Trace {
    let dt = scenario.control_period_s;
    let steps = (scenario.duration_s / dt).round() as usize;
    let pre_steps = (PRE_ROLL_S / dt).round() as usize;
    let mut rig = GuardedRig::new(scenario, endoscope, seed, PRE_ROLL_S);
    let mut trace = Trace {
        time_s: Vec::with_capacity(steps),
        chi_ref_m: Vec::with_capacity(steps),
        chi_out_m: Vec::with_capacity(steps),
        chi_in_m: Vec::with_capacity(steps),
        phi_l_rad: Vec::with_capacity(steps),
    };
    let start = reference_at(0.0);
    let held = Reference {
        chi_ref_rate_m_per_s: [0.0; 2],
        ..start
    };
    for k in 0..pre_steps + steps {
        let rolling = k < pre_steps;
        let (out, reference) = rig.step(controller, |t| {
            if rolling {
                held
            } else {
                reference_at(t - PRE_ROLL_S)
            }
        });
        if !rolling {
            let t = &out.truth;
            trace.push(
                t.time_s - PRE_ROLL_S,
                reference.chi_ref_m,
                t.chi_out_m,
                t.chi_in_m,
                t.phi_l_rad,
            );
        }
    }
    trace
}

/// Runs one scheme, built from its calibration and gains.
pub fn run_scheme(
    scenario: &Scenario,
    endoscope: Endoscope,
    cal: &Calibration,
    gains: &Gains,
    scheme: Scheme,
    seed: u64,
) -> Trace {
    let mut controller = control::build(scheme, cal, gains);
    run_controller(scenario, endoscope, controller.as_mut(), seed)
}
