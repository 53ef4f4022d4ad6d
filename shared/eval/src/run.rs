//! One run of one scheme on the simulated rig: the offline, faster than real
//! time counterpart of the live system, on the live motor path's own cores.
//! Only this evaluation code touches the plant's truth; the controller
//! gets the board's frames and the ADS samples, as live.

use crate::scenario::{Scenario, Sensing};
use crate::sensing::ImuSensing;
use board::BoardState;
use control::{Calibration, Command, Controller, Gains, Reference, Scheme, Schemes};
use motor_path::controller::{Inputs, Outputs};
use motor_path::{ControllerCore, Identity, MotorIoCore};
use plant::{AxisSetpoint, Endoscope, RigOutput, RigScenario};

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

/// The instance the offline loop runs as.
const INSTANCE: &str = "offline";

/// The live motor path on the in-process rig, one board cycle at a time:
/// the board's frame goes through `motor-io`'s core, the controller's
/// core answers it, and the answer passes `motor-io`'s command guard to
/// the board, as in the live system. What every offline run steps, and
/// what the tests that switch schemes mid-run drive.
pub struct RigLoop {
    rig: plant::Rig,
    /// The emulated modules when the scenario senses through them; else
    /// the rig's own ADS measurement model.
    imu: Option<ImuSensing>,
    motor: MotorIoCore,
    controller: ControllerCore,
    inputs: Inputs,
    outputs: Outputs,
    /// What the board is told for the next step.
    board: [AxisSetpoint; 2],
    /// The controller asked for the lease: `motor-io` answers next cycle.
    lease_asked: bool,
    /// The controller's last `motor/command`, which it sees again live.
    sent: Option<msgs::MotorCommand>,
    switch: Option<Scheme>,
    name: msgs::InstanceName,
    dt_s: f64,
}

impl RigLoop {
    /// `controller` runs on `endoscope`, switched on request to one of
    /// `schemes`. The rig's clock starts `schedule_delay_s` before
    /// scenario time 0.
    pub fn new(
        scenario: &Scenario,
        endoscope: Endoscope,
        seed: u64,
        schedule_delay_s: f64,
        schemes: &Schemes,
        controller: Box<dyn Controller>,
    ) -> Self {
        let schedule = scenario.schedule().delayed(schedule_delay_s);
        let name = msgs::InstanceName::parse(INSTANCE).expect("a valid constant name");
        let identity = Identity {
            name,
            primary: true,
        };
        let dt_s = scenario.control_period_s;
        let core = ControllerCore::new(identity, schemes.clone(), controller, dt_s, 0)
            .with_shape_rate(scenario.ads.rate_hz);
        Self {
            rig: plant::Rig::new(endoscope, schedule, scenario.ads_params(), seed),
            imu: (scenario.ads.sensing == Sensing::Imu).then(|| ImuSensing::new(scenario, seed)),
            motor: MotorIoCore::new(guard::Limits::default()),
            controller: core,
            inputs: Inputs::default(),
            outputs: Outputs::default(),
            board: [AxisSetpoint::default(); 2],
            lease_asked: false,
            sent: None,
            switch: None,
            name,
            dt_s,
        }
    }

    /// One cycle: the board's command drives the rig one period, and the
    /// frame it sampled is answered toward the reference at the rig's
    /// time. Returns the step and that reference.
    pub fn step(&mut self, reference_at: impl FnOnce(f64) -> Reference) -> (RigOutput, Reference) {
        let mut out = self.rig.step(self.board, self.dt_s);
        if let Some(imu) = &mut self.imu {
            out.ads = imu.sense(&out.truth);
        }
        let time_s = out.truth.time_s;
        let reference = reference_at(time_s);
        let now_ns = nanoseconds(time_s);
        let frame = BoardState {
            board_time_us: (time_s * 1e6).round() as u64 as u32,
            axes: out.board.frame_axes(),
            ..BoardState::default()
        };
        self.motor.on_frame(&frame);
        self.inputs.clear();
        if std::mem::take(&mut self.lease_asked) {
            self.inputs.lease_grant = Some(self.motor.grant(self.controller_id()));
        }
        self.inputs.state = Some(self.motor.state(now_ns, &frame, Default::default()));
        self.read_sensing(&out, now_ns, &reference);
        self.controller
            .cycle(now_ns, &self.inputs, &mut self.outputs);
        self.lease_asked = self.outputs.request_lease;
        self.sent = self.outputs.command;
        let answered = self
            .sent
            .is_some_and(|c| self.motor.take_command(time_s, &c));
        self.board = self.motor.answer(time_s, self.dt_s).axes;
        self.motor.sent(now_ns, now_ns, answered);
        (out, reference)
    }

    /// What arrives for the controller besides the state: the reference,
    /// the ADS sample and the change detector's view, its own last
    /// command, and a switch request.
    fn read_sensing(&mut self, out: &RigOutput, now_ns: u64, reference: &Reference) {
        let header = msgs::Header {
            seq: self.motor.seq(),
            sample_time_ns: now_ns,
        };
        self.inputs.references.push_newest(msgs::Reference {
            header,
            chi_ref_m: reference.chi_ref_m,
            chi_ref_rate_m_per_s: reference.chi_ref_rate_m_per_s,
            run_epoch_ns: 0,
            input_ns: 0,
            leader_id: 0,
        });
        self.inputs.shape = out.ads.map(|a| msgs::AdsShape {
            header: msgs::Header {
                sample_time_ns: nanoseconds(a.sample_time_s),
                ..header
            },
            theta_rad: a.theta_rad,
            phi_l_rad: a.phi_l_rad,
            failed_modules: 0,
        });
        let configuration = self.imu.as_mut().and_then(ImuSensing::take_configuration);
        self.inputs.configuration = configuration.map(|c| msgs::ConfigState {
            header,
            phi_l_rad: c.phi_l_rad,
            settled: u8::from(!c.changing),
            ..Default::default()
        });
        if let Some(c) = self.sent {
            self.inputs.observed_commands.push_newest(c);
        }
        if let Some(scheme) = self.switch.take() {
            let _ = self.inputs.switches.try_push(msgs::SwitchRequest {
                instance_id: self.controller_id(),
                scheme: scheme.code(),
                take_lease: 0,
            });
        }
    }

    fn controller_id(&self) -> u64 {
        self.name.id()
    }

    /// Asks the controller to switch to `scheme` at the next cycle, as
    /// `capstan switch` does.
    pub fn switch_to(&mut self, scheme: Scheme) {
        self.switch = Some(scheme);
    }

    /// The scheme running.
    pub fn scheme(&self) -> Scheme {
        self.controller.scheme()
    }

    /// The controller's last command.
    pub fn command(&self) -> Command {
        self.controller.last_command().unwrap_or_default()
    }

    /// How the last switch request was answered (`None`: none this cycle).
    pub fn switch_reply(&self) -> Option<msgs::SwitchReply> {
        self.outputs.switch_replies.first().copied().flatten()
    }
}

/// CLOCK_MONOTONIC of the offline loop: the rig's time, in whole ns.
fn nanoseconds(time_s: f64) -> u64 {
    (time_s * 1e9).round().max(0.0) as u64
}

/// Runs `controller` on `endoscope` through the scenario.
pub fn run_controller(
    scenario: &Scenario,
    endoscope: Endoscope,
    schemes: &Schemes,
    controller: Box<dyn Controller>,
    seed: u64,
) -> Trace {
    let refs = scenario.references(seed);
    run_with_reference(scenario, endoscope, schemes, controller, seed, |t| {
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
    schemes: &Schemes,
    controller: Box<dyn Controller>,
    seed: u64,
    reference_at: impl Fn(f64) -> Reference,
) -> Trace {
    let dt = scenario.control_period_s;
    let steps = (scenario.duration_s / dt).round() as usize;
    let pre_steps = (PRE_ROLL_S / dt).round() as usize;
    let mut rig = RigLoop::new(scenario, endoscope, seed, PRE_ROLL_S, schemes, controller);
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
        let (out, reference) = rig.step(|t| {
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
    let schemes = Schemes {
        cal: cal.clone(),
        gains: *gains,
    };
    run_controller(scenario, endoscope, &schemes, schemes.build(scheme), seed)
}
