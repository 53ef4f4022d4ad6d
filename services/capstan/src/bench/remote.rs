//! `capstan bench remote`: Capstan across two machines on one. The live
//! simulated system and its gateway run in network namespace "sbc", a
//! console in "console" (this process, moved there), joined by a veth
//! pair. It measures telemetry from motor state made on the SBC to its
//! arrival on the console, and console input to the command frame written
//! on the SBC; cuts the link with the stick deflected and watches the tip
//! hold and teleop wait for an explicit enable after the console is back;
//! adds 100 ms delay and 5 % loss; and tries the peers that must be
//! refused. The two-machine test asserts on its JSON.

use super::edge::{self, SYSTEM};
use super::netem::Delay;
use super::netns::{Link, Side};
use super::summary::Summary;
use crate::remote::{self as console, RemoteDevice};
use crate::system::{self, System};
use anyhow::{bail, Context, Result};
use remote::message::{Reply, Request, TelemetryStamp};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use teleop::js_event::{JsEvent, JsKind};
use zlink::zenoh::Wait;

const PORT: u16 = 7447;
const QUEUE: u16 = 7;
const DELAY: Duration = Duration::from_millis(100);
const LOSS: f64 = 0.05;
const CUT: Duration = Duration::from_secs(5);
/// After a configuration change's onset, how long until the tube is still.
const TUBE_SETTLES_S: f64 = 6.0;
const TELEMETRY_P99_TARGET_NS: u64 = 1_000_000;
const COMMAND_P99_TARGET_NS: u64 = 2_000_000;

#[derive(clap::Args, Debug)]
pub struct RemoteArgs {
    /// Seconds to measure telemetry and command latency over.
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(args: &RemoteArgs) -> Result<()> {
    if let Some(path) = &args.json {
        crate::output::check_writable(path)?;
    }
    let tag = std::process::id() % 10_000;
    let link = Link::create(tag)?;
    let domain = format!("remote-{tag}");
    let dir = system::run_dir(&domain);
    std::fs::create_dir_all(&dir)?;
    let result = bench(&link, &domain, &dir, args.seconds);
    if result.is_err() {
        eprintln!("logs: {}", dir.display());
    }
    let report = result?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    if let Some(path) = &args.json {
        crate::output::write_json(path, &report)?;
    }
    Ok(())
}

/// The certificates a run needs (the system's CA, the SBC's, a console's
/// and a monitor's), and a console certificate of another CA (beside the
/// system's CA, so that it trusts the gateway and only it is refused).
fn make_certs(dir: &Path, sbc_ip: &str) -> Result<(PathBuf, PathBuf)> {
    let (certs, foreign) = (dir.join("certs"), dir.join("foreign"));
    edge::make_certs(&certs, sbc_ip)?;
    let _ = std::fs::remove_dir_all(&foreign);
    crate::certs::make_ca(&foreign, 30)?;
    crate::certs::issue(&foreign, "console", &[], 30)?;
    std::fs::copy(certs.join("ca.pem"), foreign.join("ca.pem"))?;
    Ok((certs, foreign))
}

fn bench(link: &Link, domain: &str, dir: &Path, seconds: f64) -> Result<Value> {
    let (certs, foreign) = make_certs(dir, &link.sbc_ip)?;
    // The SBC: the live system and its gateway start in its namespace.
    link.enter(Side::Sbc)?;
    let live = crate::live::LiveArgs::with_scheme(control::Scheme::Mixed);
    let mut spec = crate::live::spec(domain, &live, Some(dir.join("logs")));
    spec.log = None;
    let endpoint = format!("tls/{}:{PORT}", link.sbc_ip);
    let device = spec.master_device();
    spec.gateway = Some(edge::gateway_toml(dir, &certs, &endpoint, &device)?);
    let node = crate::live::observer(&crate::live::own_domain(domain)?, "capstan-bench")?;
    let mut watch = Watch::open(&node)?;
    let mut sys = System::start(&spec)?;
    crate::live::wait_until_commanding(Some(&mut sys), &node)?;
    let delay = Delay::start(link, QUEUE, DELAY)?;
    // The console: this process, from here on.
    link.enter(Side::Console)?;
    let args = |certs: &Path, identity: &str| console::RemoteArgs {
        remote: Some(endpoint.clone()),
        certs: certs.to_path_buf(),
        identity: identity.into(),
        system: SYSTEM.into(),
    };
    let console = args(&certs, "console").link(true)?.expect("--remote given");
    let telemetry = TelemetryLog::subscribe(&console)?;
    let mut stick = Stick::open(&console)?;
    watch.until(
        Duration::from_secs(10),
        "teleop to see the console's device",
        |w| w.teleop_state == Some(0),
    )?;
    expect_teleop(&console, msgs::TeleopCommand::ENABLE, "ENABLED")?;

    eprintln!("measuring telemetry and commands for {seconds} s");
    let measured = measure(&mut watch, &mut stick, &telemetry, seconds)?;
    eprintln!("{} ms delay and {} % loss", DELAY.as_millis(), LOSS * 100.0);
    let impaired = impaired(link, &mut watch, &mut stick, &telemetry, &delay)?;
    drop(delay);
    // The cut shows the network's rule, not the schemes' answer to a
    // moving tube: it waits for the scenario's last configuration change
    // to settle (and reports Phi_L over the cut).
    let scenario = setup::Scenario::load(spec.scenario.as_deref())?;
    let last_change_s = scenario.change_onsets_s().into_iter().fold(0.0, f64::max);
    let still_from_ns = spec.epoch_ns + ((last_change_s + TUBE_SETTLES_S) * 1e9) as u64;
    let wait = still_from_ns.saturating_sub(node::monotonic_ns());
    eprintln!(
        "cutting the link for {} s ({:.0} s on, once the tube is still)",
        CUT.as_secs(),
        wait as f64 * 1e-9
    );
    std::thread::sleep(Duration::from_nanos(wait));
    enabled(&mut watch, &console)?;
    let partition = partition(link, &mut watch, &mut stick, &console, &telemetry)?;
    let header = "t_ns,tip_dof1_mm,reference_dof1_mm,teleop_reference_dof1_mm,teleop_state,hold,teleop_leading,leader_id,phi_l_deg\n";
    std::fs::write(
        dir.join("partition-trace.csv"),
        header.to_string() + &watch.trace.join("\n"),
    )?;
    eprintln!("peers that must be refused");
    let refused = refusals(
        &mut watch,
        &mut stick,
        &console,
        &telemetry,
        &args(&certs, "monitor"),
        &args(&foreign, "console"),
        &endpoint,
        &certs,
    )?;
    let _ = console.command(Request::Teleop(msgs::TeleopCommand {
        command: msgs::TeleopCommand::DISABLE,
    }));
    sys.ensure_running("during the benchmark")?;
    drop(sys);
    Ok(json!({
        "bench": "remote",
        "link": { "kind": "veth between network namespaces, TLS with mutual authentication", "delay_in_user_space": "NFQUEUE (no sch_netem in this kernel)" },
        "telemetry": measured.telemetry,
        "rates": measured.rates,
        "command": measured.command,
        "partition": partition,
        "impaired": impaired,
        "refused": refused,
        "targets": {
            "telemetry_p99_ns": TELEMETRY_P99_TARGET_NS,
            "command_p99_ns": COMMAND_P99_TARGET_NS,
            "partition_drift_mm": 0.1,
        },
        "machine": super::machine(),
    }))
}

/// Teleop ENABLED again, if the link's troubles left it unplugged.
fn enabled(watch: &mut Watch, console: &console::Link) -> Result<()> {
    watch.poll();
    if !matches!(watch.teleop_state, Some(1 | 2)) {
        watch.until(Duration::from_secs(5), "teleop to see the console", |w| {
            w.teleop_state == Some(0)
        })?;
        expect_teleop(console, msgs::TeleopCommand::ENABLE, "ENABLED")?;
    }
    Ok(())
}

fn expect_teleop(link: &console::Link, command: u8, state: &str) -> Result<()> {
    match link.command(Request::Teleop(msgs::TeleopCommand { command }))? {
        Reply::Teleop(r) if r.accepted == 1 => {
            let got = teleop::OperatingState::from_code(r.state).map_or("UNKNOWN", |s| s.crtk());
            if got != state {
                bail!("teleop is {got}, {state} expected");
            }
            Ok(())
        }
        other => bail!("teleop command {command}: {other:?}"),
    }
}

/// What the SBC's processes publish, watched here through iceoryx2 (the
/// machine is one, so the clock is too).
/// A subscriber on the system's iceoryx2 domain.
type Sub<T> = iceoryx2::port::subscriber::Subscriber<iceoryx2::prelude::ipc::Service, T, ()>;

struct Watch {
    truth: Sub<msgs::Truth>,
    states: Sub<msgs::MotorState>,
    teleop: Sub<msgs::TeleopState>,
    controller: Sub<msgs::ControllerStatus>,
    reference: Sub<msgs::Reference>,
    /// The system's reference and whose it is.
    system_reference: Option<(msgs::Reference, u64)>,
    /// What [`Watch::drift`] saw, each poll (written beside the JSON).
    trace: Vec<String>,
    tip_m: Option<[f64; msgs::DOFS]>,
    phi_l_rad: Option<f64>,
    teleop_state: Option<u8>,
    /// Teleop's hold (0: the tip may move).
    hold: Option<u8>,
    /// The operator's reference, as teleop publishes it.
    reference_m: Option<[f64; msgs::DOFS]>,
    /// Whether teleop's reference is the system's.
    leading: Option<bool>,
    scheme: Option<u8>,
    /// Input arrivals and their first frames written: (input_ns, wire_ns).
    inputs: Vec<(u64, u64)>,
}

impl Watch {
    fn open(node: &iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>) -> Result<Self> {
        use msgs::service::*;
        Ok(Self {
            truth: msgs::subscriber(node, TRUTH)?,
            states: msgs::subscriber(node, MOTOR_STATE)?,
            teleop: msgs::subscriber(node, TELEOP_STATE)?,
            controller: msgs::subscriber(node, CONTROLLER_STATUS)?,
            reference: msgs::subscriber(node, REFERENCE)?,
            system_reference: None,
            trace: vec![],
            tip_m: None,
            phi_l_rad: None,
            teleop_state: None,
            hold: None,
            reference_m: None,
            leading: None,
            scheme: None,
            inputs: vec![],
        })
    }

    fn poll(&mut self) {
        while let Ok(Some(t)) = self.truth.receive() {
            self.tip_m = Some(t.chi_out_m);
            self.phi_l_rad = Some(t.phi_l_rad);
        }
        while let Ok(Some(s)) = self.states.receive() {
            if s.input_ns != 0 && self.inputs.last().is_none_or(|&(i, _)| i != s.input_ns) {
                self.inputs
                    .push((s.input_ns, s.input_ns + u64::from(s.input_to_wire_ns)));
            }
        }
        while let Ok(Some(s)) = self.teleop.receive() {
            self.teleop_state = Some(s.state);
            self.hold = Some(s.hold);
            self.reference_m = Some(s.reference_m);
            self.leading = Some(s.leading == 1);
        }
        while let Ok(Some(r)) = self.reference.receive() {
            self.system_reference = Some((*r, r.leader_id));
        }
        while let Ok(Some(s)) = self.controller.receive() {
            if s.active == 1 {
                self.scheme = Some(s.scheme);
            }
        }
    }

    fn until(&mut self, within: Duration, what: &str, done: impl Fn(&Self) -> bool) -> Result<()> {
        let deadline = Instant::now() + within;
        loop {
            self.poll();
            if done(self) {
                return Ok(());
            }
            if Instant::now() > deadline {
                let state = self
                    .teleop_state
                    .and_then(teleop::OperatingState::from_code)
                    .map_or("unknown", |s| s.crtk());
                bail!(
                    "waited {} s for {what} (teleop is {state})",
                    within.as_secs_f64()
                );
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// The tip's largest distance from where it was, over `window`, with
    /// teleop's states seen on the way.
    fn drift(&mut self, window: Duration, mut each: impl FnMut(&Self)) -> (f64, Vec<u8>) {
        self.poll();
        let start = self.tip_m.unwrap_or_default();
        let (mut worst, mut states) = (0.0f64, vec![]);
        let end = Instant::now() + window;
        while Instant::now() < end {
            self.poll();
            if let Some(tip) = self.tip_m {
                worst = worst.max(distance_mm(tip, start));
            }
            if let Some(s) = self.teleop_state {
                if states.last() != Some(&s) {
                    states.push(s);
                }
            }
            each(self);
            let mm = |v: Option<[f64; msgs::DOFS]>| v.map_or(f64::NAN, |v| v[0] * 1e3);
            let (sys, leader) = self
                .system_reference
                .map_or((f64::NAN, 0), |(r, l)| (r.chi_ref_m[0] * 1e3, l));
            self.trace.push(format!(
                "{},{:.4},{:.4},{:.4},{},{},{},{},{:.2}",
                node::monotonic_ns(),
                mm(self.tip_m),
                sys,
                mm(self.reference_m),
                self.teleop_state.unwrap_or(u8::MAX),
                self.hold.unwrap_or(u8::MAX),
                u8::from(self.leading == Some(true)),
                leader,
                self.phi_l_rad.unwrap_or(f64::NAN).to_degrees()
            ));
            std::thread::sleep(Duration::from_millis(2));
        }
        (worst, states)
    }
}

fn distance_mm(a: [f64; msgs::DOFS], b: [f64; msgs::DOFS]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
        * 1e3
}

/// The console's stick, on the generic gamepad's numbers.
struct Stick {
    device: RemoteDevice,
    mapping: teleop::Mapping,
}

impl Stick {
    fn open(link: &console::Link) -> Result<Self> {
        let mapping = teleop::Mapping::generic_gamepad();
        let at_rest = [
            (JsKind::Axis, mapping.x.axis, 0),
            (JsKind::Axis, mapping.y.axis, 0),
            (JsKind::Button, mapping.deadman_button, 0),
            (JsKind::Button, mapping.clutch_button, 0),
        ];
        let mut s = Self {
            device: RemoteDevice::open(link)?,
            mapping,
        };
        s.send(&at_rest)?;
        Ok(s)
    }

    fn send(&mut self, events: &[(JsKind, u8, i16)]) -> Result<()> {
        let bytes: Vec<u8> = events
            .iter()
            .flat_map(|&(kind, number, value)| JsEvent::change(kind, number, value, 0).to_bytes())
            .collect();
        self.device.write_all(&bytes)?;
        Ok(())
    }

    fn deadman(&mut self, held: bool) -> Result<()> {
        self.send(&[(JsKind::Button, self.mapping.deadman_button, i16::from(held))])
    }

    /// The x axis at `fraction` of full deflection.
    fn deflect(&mut self, fraction: f64) -> Result<()> {
        self.send(&[(
            JsKind::Axis,
            self.mapping.x.axis,
            (fraction * 32767.0) as i16,
        )])
    }
}

/// Telemetry as the console receives it: per key, how many arrived and
/// how many the network lost (by the gateway's send count); motor state's
/// age on arrival; the gateway's newest counters.
#[derive(Default)]
struct Received {
    count: BTreeMap<String, u64>,
    lost: BTreeMap<String, u64>,
    last_sent: BTreeMap<String, u64>,
    motor_age_ns: Vec<u64>,
    /// Per motor state: sample to the gateway's put, put to arrival.
    motor_hops_ns: Vec<[u64; 2]>,
    gateway: Option<Value>,
}

struct TelemetryLog {
    received: Arc<Mutex<Received>>,
    _subscriber: zlink::zenoh::pubsub::Subscriber<()>,
    keys: remote::Keys,
}

impl TelemetryLog {
    fn subscribe(link: &console::Link) -> Result<Self> {
        let received = Arc::new(Mutex::new(Received::default()));
        let r = received.clone();
        let keys = link.keys.clone();
        let motor = keys.telemetry(msgs::service::MOTOR_STATE.name);
        let gateway = keys.gateway_status();
        let subscriber = link
            .session
            .declare_subscriber(keys.telemetry_all())
            .callback(move |sample| {
                let now = node::monotonic_ns();
                let key = sample.key_expr().as_str().to_string();
                let bytes = sample.payload().to_bytes();
                let mut r = r.lock().unwrap_or_else(|p| p.into_inner());
                let stamp = sample
                    .attachment()
                    .and_then(|a| TelemetryStamp::decode(&a.to_bytes()));
                if key == motor {
                    if let Some(t) = sample_time_ns(&bytes) {
                        r.motor_age_ns.push(now.saturating_sub(t));
                        if let Some(s) = stamp {
                            let put = s.put_monotonic_ns;
                            r.motor_hops_ns
                                .push([put.saturating_sub(t), now.saturating_sub(put)]);
                        }
                    }
                } else if key == gateway {
                    r.gateway = serde_json::from_slice(&bytes).ok();
                }
                if let Some(sent) = stamp.map(|s| s.sent) {
                    if let Some(last) = r.last_sent.insert(key.clone(), sent) {
                        *r.lost.entry(key.clone()).or_default() += sent.saturating_sub(last + 1);
                    }
                }
                *r.count.entry(key).or_default() += 1;
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to telemetry: {e}"))?;
        Ok(Self {
            received,
            _subscriber: subscriber,
            keys,
        })
    }

    fn with<T>(&self, f: impl FnOnce(&mut Received) -> T) -> T {
        f(&mut self.received.lock().unwrap_or_else(|p| p.into_inner()))
    }

    /// Counts per topic from now on, and the motor state ages.
    fn restart(&self) {
        self.with(|r| {
            r.count.clear();
            r.lost.clear();
            r.motor_age_ns.clear();
            r.motor_hops_ns.clear();
        });
    }

    /// Each topic's rate over `seconds` against the rate configured.
    fn rates(&self, seconds: f64) -> Value {
        let configured = remote::config::default_telemetry();
        self.with(|r| {
            let topics: serde_json::Map<String, Value> = configured
                .iter()
                .map(|(short, hz)| {
                    let key = self.keys.telemetry(&format!("capstan/{short}"));
                    let n = r.count.get(&key).copied().unwrap_or(0);
                    let lost = r.lost.get(&key).copied().unwrap_or(0);
                    (short.clone(), json!({ "configured_hz": hz, "received_hz": n as f64 / seconds, "lost": lost }))
                })
                .collect();
            Value::Object(topics)
        })
    }

    fn gateway(&self) -> Option<Value> {
        self.with(|r| r.gateway.clone())
    }
}

fn sample_time_ns(json: &[u8]) -> Option<u64> {
    let v: Value = serde_json::from_slice(json).ok()?;
    v["header"]["sample_time_ns"].as_u64()
}

struct Measured {
    telemetry: Value,
    rates: Value,
    command: Value,
}

/// Telemetry and command latency over `seconds`: the deadman held, the
/// stick stepped every 50 ms, each step timed from its sending here to
/// the first command frame written after teleop took it.
fn measure(
    watch: &mut Watch,
    stick: &mut Stick,
    telemetry: &TelemetryLog,
    seconds: f64,
) -> Result<Measured> {
    stick.deadman(true)?;
    watch.until(Duration::from_secs(5), "teleop to lead", |w| {
        w.teleop_state == Some(1)
    })?;
    telemetry.restart();
    let start = Instant::now();
    let mut latencies = vec![];
    let mut step = 0u32;
    while start.elapsed().as_secs_f64() < seconds {
        step += 1;
        let sent_ns = node::monotonic_ns();
        stick.deflect(if step.is_multiple_of(2) { 0.2 } else { -0.2 })?;
        let due = Instant::now() + Duration::from_millis(50);
        let mut timed = false;
        while Instant::now() < due {
            watch.poll();
            if !timed {
                if let Some(&(_, wire_ns)) = watch
                    .inputs
                    .iter()
                    .rev()
                    .find(|(input_ns, wire)| *input_ns > sent_ns && *wire > *input_ns)
                {
                    latencies.push(wire_ns - sent_ns);
                    timed = true;
                }
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        watch.inputs.clear();
    }
    stick.deflect(0.0)?;
    let elapsed = start.elapsed().as_secs_f64();
    let ages = telemetry.with(|r| std::mem::take(&mut r.motor_age_ns));
    let hops = telemetry.with(|r| std::mem::take(&mut r.motor_hops_ns));
    let hop = |i: usize| Summary::of(hops.iter().map(|h| h[i]).collect());
    let summary = Summary::of(ages);
    let command = Summary::of(latencies);
    let figure = |s: &Option<Summary>, target: u64| match s {
        Some(s) => {
            json!({ "samples": s.samples, "p50_ns": s.p50_ns, "p99_ns": s.p99_ns, "max_ns": s.max_ns, "target_met": s.p99_ns < target })
        }
        None => Value::Null,
    };
    let mut telemetry_figure = figure(&summary, TELEMETRY_P99_TARGET_NS);
    if let Some(t) = telemetry_figure.as_object_mut() {
        // Where the age goes: the SBC's share (motor-io's publish to the
        // gateway's put), the network's (the put to the console's callback).
        t.insert("to_put".into(), json!(hop(0)));
        t.insert("put_to_console".into(), json!(hop(1)));
    }
    Ok(Measured {
        telemetry: telemetry_figure,
        rates: telemetry.rates(elapsed),
        command: json!({ "steps": step, "timed": figure(&command, COMMAND_P99_TARGET_NS) }),
    })
}

/// The link cut for 5 s with the deadman held and the stick deflected:
/// how far the tip went once it held, how long the hold took to come,
/// whether the console came back by itself, and whether teleop waited for
/// an explicit enable.
fn partition(
    link: &Link,
    watch: &mut Watch,
    stick: &mut Stick,
    console: &console::Link,
    telemetry: &TelemetryLog,
) -> Result<Value> {
    stick.deflect(0.5)?;
    std::thread::sleep(Duration::from_secs(1));
    watch.poll();
    let plugs_before = gateway_count(telemetry, "/input/plugs");
    let at_cut = watch.tip_m.unwrap_or_default();
    link.cut(true)?;
    let cut = Instant::now();
    // Until the tip holds (teleop PAUSED or FAULT): how long, how far.
    let held = watch.until(Duration::from_secs(3), "the tip to hold", |w| {
        matches!(w.teleop_state, Some(2 | 3))
    });
    let hold_after_ms = cut.elapsed().as_secs_f64() * 1e3;
    watch.poll();
    let moved_before_hold_mm = distance_mm(watch.tip_m.unwrap_or_default(), at_cut);
    let reference_at_hold = watch.reference_m.unwrap_or_default();
    let tip_at_hold = watch.tip_m.unwrap_or_default();
    let (mut phi_min, mut phi_max) = (f64::INFINITY, f64::NEG_INFINITY);
    let (drift_mm, states) = watch.drift(CUT.saturating_sub(cut.elapsed()), |w| {
        let phi = w.phi_l_rad.unwrap_or(f64::NAN).to_degrees();
        (phi_min, phi_max) = (phi_min.min(phi), phi_max.max(phi));
    });
    let reference_moved_mm = distance_mm(watch.reference_m.unwrap_or_default(), reference_at_hold);
    let lag_at_hold_mm = distance_mm(tip_at_hold, reference_at_hold);
    link.cut(false)?;
    held?;
    // Back: the console reconnects by itself and its input plugs the
    // device in again; teleop must stay DISABLED until told.
    let back = Instant::now();
    let reconnected = watch.until(
        Duration::from_secs(20),
        "teleop to see the console again",
        |w| w.teleop_state == Some(0),
    );
    let reconnect_s = back.elapsed().as_secs_f64();
    // The stick is still over and its input flows again: the operator's
    // reference must not follow it until teleop is enabled.
    watch.poll();
    let operator_at_back = watch.reference_m.unwrap_or_default();
    let mut followed_mm = 0.0f64;
    let (moved_while_waiting_mm, waiting) = watch.drift(Duration::from_secs(2), |w| {
        let now = w.reference_m.unwrap_or_default();
        followed_mm = followed_mm.max(distance_mm(now, operator_at_back));
    });
    let stayed_disabled =
        reconnected.is_ok() && waiting.iter().all(|&s| s == 0) && followed_mm < 0.01;
    let plugs_after = gateway_count(telemetry, "/input/plugs");
    expect_teleop(console, msgs::TeleopCommand::ENABLE, "ENABLED")?;
    let (moved_after_enable_mm, _) = watch.drift(Duration::from_secs(2), |_| {});
    stick.deflect(0.0)?;
    let name = |s: &u8| teleop::OperatingState::from_code(*s).map_or("UNKNOWN", |s| s.crtk());
    Ok(json!({
        "cut_s": CUT.as_secs_f64(),
        "drift_mm": drift_mm,
        "phi_l_moved_deg": phi_max - phi_min,
        "hold_after_ms": hold_after_ms,
        "moved_before_hold_mm": moved_before_hold_mm,
        "reference_moved_while_held_mm": reference_moved_mm,
        "tip_behind_reference_at_hold_mm": lag_at_hold_mm,
        "states_while_cut": states.iter().map(name).collect::<Vec<_>>(),
        "reconnected": reconnected.is_ok(),
        "reconnect_s": reconnect_s,
        "gateway_plugs": [plugs_before, plugs_after],
        "moved_while_disabled_mm": moved_while_waiting_mm,
        "operator_reference_moved_while_disabled_mm": followed_mm,
        "moved_after_enable_mm": moved_after_enable_mm,
        "resumed_only_after_enable": stayed_disabled && moved_after_enable_mm > 0.1,
    }))
}

fn gateway_count(telemetry: &TelemetryLog, pointer: &str) -> Option<u64> {
    telemetry
        .gateway()
        .and_then(|g| g.pointer(pointer).and_then(Value::as_u64))
}

/// 100 ms delay and 5 % loss each way for 10 s, the operator moving:
/// telemetry's rates, and the oldest input the gateway applied.
fn impaired(
    link: &Link,
    watch: &mut Watch,
    stick: &mut Stick,
    telemetry: &TelemetryLog,
    delay: &Delay,
) -> Result<Value> {
    let held_before = delay.held.load(std::sync::atomic::Ordering::Relaxed);
    link.impair(LOSS, QUEUE)?;
    let window = Duration::from_secs(10);
    telemetry.restart();
    let start = Instant::now();
    let mut step = 0u32;
    let mut states = vec![];
    while start.elapsed() < window {
        step += 1;
        stick.deflect(if step.is_multiple_of(2) { 0.3 } else { -0.3 })?;
        std::thread::sleep(Duration::from_millis(100));
        watch.poll();
        if let Some(s) = watch.teleop_state.filter(|s| states.last() != Some(s)) {
            states.push(s);
        }
    }
    let name = |s: &u8| teleop::OperatingState::from_code(*s).map_or("UNKNOWN", |s| s.crtk());
    let rates = telemetry.rates(start.elapsed().as_secs_f64());
    // The gateway's counters of the window (they reach the console late).
    std::thread::sleep(Duration::from_secs(2));
    let gateway = telemetry.gateway();
    link.mend()?;
    stick.deflect(0.0)?;
    let age = gateway.as_ref().and_then(|g| {
        g.pointer("/input/max_applied_age_ns")
            .and_then(Value::as_u64)
    });
    let limit_ns = 150_000_000u64;
    Ok(json!({
        "delay_ms": DELAY.as_millis() as u64,
        "packets_delayed": delay.held.load(std::sync::atomic::Ordering::Relaxed) - held_before,
        "loss": LOSS,
        "rates": rates,
        "input": gateway.as_ref().map(|g| g["input"].clone()),
        "teleop_states": states.iter().map(name).collect::<Vec<_>>(),
        "max_applied_age_ns": age,
        "stale_limit_ns": limit_ns,
        "applied_within_limit": age.is_some_and(|a| a <= limit_ns),
    }))
}

/// A peer with no certificate and one with a certificate of another CA
/// get no session; a monitor's certificate that commands (input with the
/// deadman held and the stick over, an enable, a switch) is denied, and
/// the tip, paused by the console, does not move.
#[allow(clippy::too_many_arguments)]
fn refusals(
    watch: &mut Watch,
    stick: &mut Stick,
    console: &console::Link,
    telemetry: &TelemetryLog,
    monitor: &console::RemoteArgs,
    foreign: &console::RemoteArgs,
    endpoint: &str,
    certs: &Path,
) -> Result<Value> {
    let tls_before = gateway_count(telemetry, "/refused/tls").unwrap_or(0);
    let no_certificate = no_certificate_session(endpoint, certs).is_err();
    let foreign_ca = foreign.link(false).is_err();
    // The console lets go: the tip holds where it is (teleop enabled
    // again first, if the impaired link left it unplugged).
    enabled(watch, console)?;
    stick.deadman(true)?;
    std::thread::sleep(Duration::from_millis(300));
    stick.deadman(false)?;
    watch.until(
        Duration::from_secs(3),
        "teleop to hold on the deadman",
        |w| w.teleop_state == Some(1) && w.hold.is_some_and(|h| h != 0),
    )?;
    let scheme_before = watch.scheme;
    let monitor = monitor.link(false)?.context("a monitor's session")?;
    // The monitor's own stick: the deadman held and the stick right over.
    let mut rogue = Stick::open(&monitor)?;
    rogue.deadman(true)?;
    rogue.deflect(1.0)?;
    let disable = monitor.command(Request::Teleop(msgs::TeleopCommand {
        command: msgs::TeleopCommand::DISABLE,
    }));
    let switch = monitor.command(Request::Switch(msgs::SwitchRequest {
        instance_id: 0,
        scheme: control::Scheme::Feedback.code(),
        take_lease: 0,
    }));
    let (moved_mm, states) = watch.drift(Duration::from_secs(2), |_| {});
    drop(rogue);
    std::thread::sleep(Duration::from_secs(2));
    let tls_after = gateway_count(telemetry, "/refused/tls").unwrap_or(0);
    let acl = telemetry.gateway().map(|g| g["refused"].clone());
    let monitor_denied = disable.is_err()
        && switch.is_err()
        && moved_mm < 0.01
        && states.iter().all(|&s| s == 1)
        && watch.scheme == scheme_before;
    Ok(json!({
        "no_certificate": no_certificate,
        "foreign_ca": foreign_ca,
        "monitor_command_denied": monitor_denied,
        "monitor_moved_mm": moved_mm,
        "handshakes_refused": tls_after.saturating_sub(tls_before),
        "gateway_refused": acl,
    }))
}

/// A client that trusts the system's CA but has no certificate of its own.
fn no_certificate_session(endpoint: &str, certs: &Path) -> Result<zlink::zenoh::Session> {
    let mut config = zlink::zenoh::Config::default();
    for (key, value) in [
        ("mode", json!("client")),
        ("connect/endpoints", json!([endpoint])),
        ("connect/timeout_ms", json!(3000)),
        ("scouting/multicast/enabled", json!(false)),
        (
            "transport/link/tls/root_ca_certificate",
            json!(certs.join("ca.pem")),
        ),
    ] {
        config
            .insert_json5(key, &value.to_string())
            .map_err(|e| anyhow::anyhow!("{key}: {e}"))?;
    }
    Ok(zlink::open(config)?)
}
