//! `capstan calibrate`: the calibration protocol, offline on the
//! in-process plant or (`--live`) on the rig through its processes.
//!
//! Live, the modules come first: at six headings the tip bends back and
//! forth while `ads/imu` records the raw fields, whose spheres give each
//! turning module's hard-iron offset. The protocol's sweeps then run with
//! those corrected, and the ADS's `Phi_L` against each sweep's known
//! configuration gives the `Phi_L` offset. Each sweep lays the rig out as
//! the bench (`rig-sim --bench-*`; on hardware, the custom endoscope on
//! the board), starts
//! `motor-io` and `ads`, takes the motor lease and commands the sweep's
//! positions at every `motor/state`, recording the board's side
//! (`motor/state`), the bench instruments (`bench/reading`) and the ADS
//! (`ads/shape`). The recordings are aligned on their sample times into the
//! same [`Sweep`] the offline bench produces, so one protocol serves both.

use crate::system::{self, Spec, System};
use anyhow::{anyhow, bail, Context, Result};
use eval::calibrate::{
    Bench, CalibrationError, OfflineBench, Protocol, Sweep, SweepSetup, SweepStep,
};
use eval::calibration_file::{BenchKind, CalibrationFile, MadeFor};
use eval::pace::{self, Pace};
use eval::RigScenario;
use iceoryx2::prelude::*;
use std::path::PathBuf;
use std::time::{Duration, Instant};

type Ipc = ipc::Service;

/// The lease holder's name on `motor/state`.
const INSTANCE: &str = "calibrate";
/// How long the rig gets to come up and the ADS to settle.
const START_TIMEOUT: Duration = Duration::from_secs(30);
/// A sweep with fewer healthy ADS samples than this share of its length
/// at the ADS's nominal 100 Hz is refused.
const MIN_ADS_HZ: f64 = 50.0;

/// `capstan calibrate`: runs the protocol for the scenario's endoscope and
/// tool on `bench` and writes the calibration file to `out`.
pub fn calibrate(
    bench: BenchKind,
    scenario_path: Option<&std::path::Path>,
    seed: u64,
    out: &std::path::Path,
) -> Result<()> {
    crate::output::check_writable(out)?;
    let scenario = crate::offline::load_scenario(scenario_path)?;
    let protocol = Protocol {
        kind: scenario.endoscope,
        tool: scenario.tool,
        feedforward_phi_l_deg: scenario.calibration.feedforward_phi_l_deg,
        adaptive_phi_l_deg: scenario.calibration.adaptive_phi_l_deg,
        seed,
    };
    let started = Instant::now();
    let (calibration, ads) = match bench {
        // The in-process plant senses through the measurement model: it
        // has no modules of its own, and carries the simulated ones'.
        BenchKind::Offline => {
            let mut offline = OfflineBench {
                ads: scenario.ads_params(),
            };
            let calibration = eval::calibrate::calibrate_on(&mut offline, &protocol)?;
            (calibration, CalibrationFile::shipped_modules())
        }
        BenchKind::Live => {
            let mut live = LiveBench::new(scenario_path.map(Into::into))?;
            live.calibrate_modules(&protocol)?;
            let calibration = eval::calibrate::calibrate_on(&mut live, &protocol)?;
            (calibration, live.calibrator.finish()?)
        }
    };
    let made_for = MadeFor {
        endoscope: scenario.endoscope,
        tool: scenario.tool,
        bench,
        seed,
    };
    let file = CalibrationFile {
        made_for,
        ads,
        calibration,
    };
    crate::output::write_text(out, &file.to_toml())?;
    print!("{}", summary(&file));
    println!(
        "wrote {} ({bench:?} bench, {:.0} s)",
        out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The identified numbers a user checks: per DOF, then the modules'.
fn summary(file: &CalibrationFile) -> String {
    let mut text =
        String::from("dof   mu      P(L) rad  EA N     k N/m    gap@ff mm  gap@adaptive mm  servo Hz  damping  settles ms\n");
    for (d, dof) in file.calibration.dofs.iter().enumerate() {
        let m = &dof.capstan;
        text += &format!(
            "{d}     {:.4}  {:+.3}    {:<8.0} {:<8.1} {:.3}      {:.3}            {:<9.2} {:<8.3} {:.1}\n",
            m.mu,
            m.penalty.at(m.length_m),
            m.ea_n,
            m.k_distal_n_per_m,
            2e3 * dof.feedforward.half_gap_m(),
            2e3 * dof.adaptive_start.half_gap_m(),
            dof.servo.natural_hz,
            dof.servo.damping,
            1e3 * dof.servo.lag_decay_s(),
        );
    }
    for (m, [x, y, z]) in file.ads.hard_iron_ut.iter().enumerate() {
        text += &format!("module {}: hard iron [{x:.2}, {y:.2}, {z:.2}] uT\n", m + 1);
    }
    text += &format!(
        "Phi_L offset {:.2} deg\n",
        file.ads.phi_l_offset_rad.to_degrees()
    );
    text
}

struct LiveBench {
    scenario: Option<PathBuf>,
    sweeps: usize,
    /// Where the modules' calibration so far is written for `ads`.
    modules_file: PathBuf,
    calibrator: ads::calibration::ModuleCalibrator,
    /// Which calibration phase the sweeps serve.
    phase: Phase,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Raw fields for the hard iron, the ADS uncorrected.
    HardIron,
    /// The protocol, the hard iron corrected; `Phi_L` errors recorded.
    Protocol,
}

/// Headings of the hard-iron sweeps: the base module turns with `Phi_L`.
const HARD_IRON_HEADINGS_DEG: [f64; 6] = [0.0, 60.0, 120.0, 180.0, 240.0, 300.0];
const HARD_IRON_SWEEP_S: f64 = 4.0;

impl LiveBench {
    fn new(scenario: Option<PathBuf>) -> Result<Self> {
        let dir = system::run_dir(&format!("cal{}", std::process::id()));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let bench = Self {
            scenario,
            sweeps: 0,
            modules_file: dir.join("modules.toml"),
            calibrator: Default::default(),
            phase: Phase::HardIron,
        };
        bench.write_modules(&ads::ModuleCalibration::default())?;
        Ok(bench)
    }

    fn write_modules(&self, modules: &ads::ModuleCalibration) -> Result<()> {
        #[derive(serde::Serialize)]
        struct AdsTable<'a> {
            ads: &'a ads::ModuleCalibration,
        }
        let text = toml::to_string(&AdsTable { ads: modules })?;
        std::fs::write(&self.modules_file, text)
            .with_context(|| format!("writing {}", self.modules_file.display()))
    }

    /// The hard-iron sweeps; afterwards the protocol's sweeps run with
    /// the offsets corrected.
    fn calibrate_modules(&mut self, protocol: &Protocol) -> Result<()> {
        // The two DOFs bend differently, so the tip turns about two axes.
        let bending = |t: f64| {
            let up_down = 1.0 - (2.0 * t / HARD_IRON_SWEEP_S - 1.0).abs();
            [11e-3 * up_down, 11e-3 * up_down * up_down]
        };
        for (i, &heading_deg) in HARD_IRON_HEADINGS_DEG.iter().enumerate() {
            let setup = SweepSetup {
                kind: protocol.kind,
                tool: protocol.tool,
                length_m: protocol.kind.length_m(),
                phi_l_deg: heading_deg,
                seed: protocol.seed + 200 + i as u64,
            };
            eprintln!(
                "modules {}/{}: the tip bending at {heading_deg} deg, {HARD_IRON_SWEEP_S} s",
                i + 1,
                HARD_IRON_HEADINGS_DEG.len()
            );
            self.run(&setup, &bending, HARD_IRON_SWEEP_S)
                .with_context(|| format!("hard-iron sweep at {heading_deg} deg"))?;
        }
        let modules = self.calibrator.hard_iron()?;
        self.write_modules(&modules)?;
        self.phase = Phase::Protocol;
        Ok(())
    }
}

impl Bench for LiveBench {
    fn sweep(
        &mut self,
        setup: &SweepSetup,
        setpoint_m: &dyn Fn(f64) -> f64,
        duration_s: f64,
    ) -> Result<Sweep, CalibrationError> {
        self.sweeps += 1;
        eprintln!(
            "sweep {}/{}: sheath {} m at {} deg, {duration_s} s",
            self.sweeps,
            eval::calibrate::SWEEPS,
            setup.length_m,
            setup.phi_l_deg
        );
        self.run(setup, &|t| [setpoint_m(t); 2], duration_s)
            .map_err(|e| CalibrationError::Bench(format!("live sweep {}: {e:#}", self.sweeps)))
    }
}

/// What one sweep recorded, each stream in arrival order.
#[derive(Default)]
struct Recording {
    /// (time s, chi_in m, t_in N) per board cycle.
    states: Vec<(f64, [f64; 2], [f64; 2])>,
    bench: Vec<(f64, plant::BenchReading)>,
    /// Healthy ADS samples only: `theta`, and `Phi_L` apart.
    ads: Vec<(f64, [f64; 2])>,
    phi_l: Vec<(f64, f64)>,
    /// Raw magnetometer readings, by module.
    fields: Vec<(usize, nalgebra::Vector3<f64>)>,
    /// Board cycles `motor-io` sent without this sweep's answer: the fit
    /// takes each set-point as applied in the cycle it answered.
    missed_answers: u64,
}

struct Ports {
    motor: msgs::commanding::CommandPorts,
    bench: iceoryx2::port::subscriber::Subscriber<Ipc, msgs::BenchReading, ()>,
    shapes: iceoryx2::port::subscriber::Subscriber<Ipc, msgs::AdsShape, ()>,
    imu: iceoryx2::port::subscriber::Subscriber<Ipc, msgs::AdsImu, ()>,
}

impl Ports {
    fn open(node: &Node<Ipc>) -> Result<Self> {
        Ok(Self {
            motor: msgs::commanding::CommandPorts::open(node)?,
            bench: msgs::subscriber(node, msgs::service::BENCH_READING)?,
            shapes: msgs::subscriber(node, msgs::service::ADS_SHAPE)?,
            imu: msgs::subscriber(node, msgs::service::ADS_IMU)?,
        })
    }
}

/// A sweep with a gap between its board cycles longer than this ran on a
/// machine that did not keep real time (its samples no longer align).
const MAX_CYCLE_GAP_S: f64 = 0.025;

impl LiveBench {
    fn run(
        &mut self,
        setup: &SweepSetup,
        setpoints_m: &dyn Fn(f64) -> [f64; 2],
        duration_s: f64,
    ) -> Result<Sweep> {
        let what = format!("the sweep at {} m, {} deg", setup.length_m, setup.phi_l_deg);
        let recording = pace::repeat_until_kept(&what, MAX_CYCLE_GAP_S, |attempt| {
            let recording = self.record(setup, setpoints_m, duration_s, attempt)?;
            let pace = Pace::of(recording.states.iter().map(|s| s.0), duration_s)
                .with_missed_answers(recording.missed_answers, recording.states.len());
            Ok::<_, anyhow::Error>((recording, pace))
        })?
        .recording;
        match self.phase {
            Phase::HardIron => {
                for (m, field) in &recording.fields {
                    self.calibrator.add_field(*m, *field);
                }
            }
            Phase::Protocol => {
                let known_rad = setup.phi_l_deg.to_radians();
                for &(_, phi_rad) in &recording.phi_l {
                    self.calibrator.add_phi_l(phi_rad, known_rad);
                }
            }
        }
        align(&recording, duration_s)
    }

    /// One sweep on a freshly started bench.
    fn record(
        &mut self,
        setup: &SweepSetup,
        setpoints_m: &dyn Fn(f64) -> [f64; 2],
        duration_s: f64,
        attempt: u32,
    ) -> Result<Recording> {
        let domain = format!("cal{}-{}-{attempt}", std::process::id(), self.sweeps);
        let run_dir = system::run_dir(&domain);
        let spec = Spec {
            domain: domain.clone(),
            scheme: control::Scheme::Feedback,
            seed: setup.seed,
            scenario: self.scenario.clone(),
            epoch_ns: node::monotonic_ns(),
            run_dir: run_dir.clone(),
            log: None,
            service_logs: Some(run_dir.join("logs")),
            calibration: Some(self.modules_file.clone()),
            bench: Some((setup.length_m, setup.phi_l_deg)),
            gateway: None,
            viz: None,
        };
        let node = node::open_node(&node::Domain::new(&domain)?, "capstan-calibrate")?;
        let ports = Ports::open(&node)?;
        let mut system = System::start(&spec)?;
        let outcome = self.drive(&mut system, &node, &ports, setpoints_m, duration_s);
        for (name, status) in system.stop() {
            if !status.is_some_and(|s| s.success()) {
                eprintln!("{name} did not stop cleanly: {status:?}");
            }
        }
        outcome
    }

    /// Waits for a settled ADS and the lease, then commands the sweep.
    fn drive(
        &self,
        system: &mut System,
        node: &Node<Ipc>,
        ports: &Ports,
        setpoints_m: &dyn Fn(f64) -> [f64; 2],
        duration_s: f64,
    ) -> Result<Recording> {
        let instance = msgs::InstanceName::parse(INSTANCE)?.id();
        let deadline = Instant::now() + START_TIMEOUT;
        let epoch = self.take_lease(system, node, ports, instance, deadline)?;
        drop_buffered_states(ports)?;
        let mut rec = Recording::default();
        // The first state's stamp and `motor-io`'s count of unanswered
        // cycles then: the sweep's time 0 and what its own misses count from.
        let mut first: Option<(u64, u32)> = None;
        let mut seq = 0u64;
        loop {
            guard(system, node)?;
            let _ = ports
                .motor
                .state_ready
                .timed_wait(|_| {}, Duration::from_millis(10));
            while let Some(state) = ports.motor.states.receive().map_err(|e| anyhow!("{e:?}"))? {
                let (start, missed_before) =
                    *first.get_or_insert((state.header.sample_time_ns, state.missed_answers));
                let t = node::scenario_time_s(start, state.header.sample_time_ns);
                if t >= duration_s {
                    rec.missed_answers =
                        u64::from(state.missed_answers.wrapping_sub(missed_before));
                    drain(ports, &mut rec, start)?;
                    return Ok(rec);
                }
                seq += 1;
                let at_ns = node::monotonic_ns();
                let cmd = msgs::commanding::position_command(
                    &state,
                    (instance, epoch),
                    seq,
                    at_ns,
                    setpoints_m(t),
                );
                ports.motor.send(cmd);
                rec.states.push((
                    t,
                    state.axes.map(|a| a.chi_in_m),
                    state.axes.map(|a| a.t_in_n),
                ));
            }
            if let Some((start, _)) = first {
                drain(ports, &mut rec, start)?;
            }
        }
    }

    /// Waits for healthy `ads/shape` samples, then asks `motor-io` for the
    /// lease; returns its epoch.
    fn take_lease(
        &self,
        system: &mut System,
        node: &Node<Ipc>,
        ports: &Ports,
        instance: u64,
        deadline: Instant,
    ) -> Result<u64> {
        let mut healthy = 0;
        while healthy < 20 {
            guard(system, node)?;
            if Instant::now() > deadline {
                bail!("no settled ads/shape within {START_TIMEOUT:?}");
            }
            while let Some(s) = ports.shapes.receive().map_err(|e| anyhow!("{e:?}"))? {
                healthy = if s.is_healthy() { healthy + 1 } else { 0 };
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let alive = || guard(system, node).map_err(|e| format!("{e:#}"));
        ports
            .motor
            .take_lease(instance, deadline, alive)
            .map_err(|e| anyhow!("{e} (waited up to {START_TIMEOUT:?})"))
    }
}

/// Drops the states buffered while the lease was waited for: they are
/// history. A sweep begun at the oldest started 64 ms in the past, its
/// first 64 commands sent at once, and `motor-io` counted each a missed
/// answer.
fn drop_buffered_states(ports: &Ports) -> Result<()> {
    let states = &ports.motor.states;
    while states.receive().map_err(|e| anyhow!("{e:?}"))?.is_some() {}
    Ok(())
}

/// Fails when a service died or we were told to stop.
fn guard(system: &mut System, node: &Node<Ipc>) -> Result<()> {
    system.ensure_running("during the calibration sweep")?;
    if !node::keep_running(node, Duration::ZERO) {
        bail!("calibration sweep: interrupted");
    }
    Ok(())
}

/// Moves what arrived on `bench/reading` and `ads/shape` into the
/// recording, in sweep time.
fn drain(ports: &Ports, rec: &mut Recording, start_ns: u64) -> Result<()> {
    while let Some(b) = ports.bench.receive().map_err(|e| anyhow!("{e:?}"))? {
        let reading = plant::BenchReading {
            chi_out_m: b.chi_out_m,
            t_out_n: b.t_out_n,
        };
        rec.bench.push((
            node::scenario_time_s(start_ns, b.header.sample_time_ns),
            reading,
        ));
    }
    while let Some(s) = ports.shapes.receive().map_err(|e| anyhow!("{e:?}"))? {
        if s.is_healthy() {
            let t = node::scenario_time_s(start_ns, s.header.sample_time_ns);
            rec.ads.push((t, s.theta_rad));
            rec.phi_l.push((t, s.phi_l_rad));
        }
    }
    while let Some(imu) = ports.imu.receive().map_err(|e| anyhow!("{e:?}"))? {
        for (m, module) in imu.modules.iter().enumerate() {
            if module.valid & msgs::ImuSample::FIELD != 0 {
                let field = module.mag_ut.map(f64::from);
                rec.fields.push((m, nalgebra::Vector3::from(field)));
            }
        }
    }
    Ok(())
}

/// The recording as a [`Sweep`]: each board cycle with the bench reading
/// nearest in time, each ADS sample with the cycle nearest in time.
fn align(rec: &Recording, duration_s: f64) -> Result<Sweep> {
    if rec.bench.is_empty() {
        bail!("no bench/reading arrived: is rig-sim laid out as the bench?");
    }
    let nearest = |times: &[f64], t: f64| -> usize {
        let i = times.partition_point(|&x| x < t);
        match (i.checked_sub(1), times.get(i)) {
            (Some(j), Some(&after)) if t - times[j] <= after - t => j,
            (Some(j), None) => j,
            _ => i,
        }
    };
    let bench_times: Vec<f64> = rec.bench.iter().map(|b| b.0).collect();
    let steps: Vec<SweepStep> = rec
        .states
        .iter()
        .map(|&(time_s, chi_in_m, t_in_n)| SweepStep {
            time_s,
            chi_in_m,
            t_in_n,
            bench: rec.bench[nearest(&bench_times, time_s)].1,
        })
        .collect();
    let step_times: Vec<f64> = steps.iter().map(|s| s.time_s).collect();
    let ads: Vec<(usize, [f64; 2])> = rec
        .ads
        .iter()
        .filter(|(t, _)| (0.0..duration_s).contains(t))
        .map(|&(t, theta)| (nearest(&step_times, t), theta))
        .collect();
    if (ads.len() as f64) < MIN_ADS_HZ * duration_s {
        bail!(
            "{} healthy ADS samples in {duration_s} s (at least {MIN_ADS_HZ} Hz expected)",
            ads.len()
        );
    }
    Ok(Sweep { steps, ads })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn align_pairs_each_stream_with_the_nearest_cycle() {
        let bench = |chi: f64| plant::BenchReading {
            chi_out_m: [chi; 2],
            t_out_n: [0.0; 2],
        };
        let rec = Recording {
            states: (0..100)
                .map(|k| (k as f64 * 1e-3, [k as f64; 2], [0.0; 2]))
                .collect(),
            bench: (0..100)
                .map(|k| (k as f64 * 1e-3 + 0.4e-3, bench(k as f64)))
                .collect(),
            ads: (0..20)
                .map(|k| (k as f64 * 5e-3 + 0.2e-3, [k as f64; 2]))
                .collect(),
            ..Recording::default()
        };
        let s = align(&rec, 0.1).unwrap();
        assert_eq!(s.steps.len(), 100);
        assert_eq!(s.steps[10].bench.chi_out_m[0], 10.0);
        assert_eq!(s.ads.len(), 20);
        assert_eq!(s.ads[3].0, 15);
        let refused = align(&Recording { ads: vec![], ..rec }, 0.1);
        assert!(refused.is_err());
    }
}
