//! `capstan bench zenoh`: zenoh alone, as the gateway and a console use it
//! (the gateway's router config with mutual TLS and its access control, a
//! client with a console's certificate), on loopback in this one process,
//! with nothing else running: each put on the gateway's kind of telemetry
//! publisher (`zlink::telemetry_publisher`) timed to the subscriber's
//! callback. It tells the network edge's own cost from the system's and the
//! machine's; `--awake` keeps the second CPU busy meanwhile, since on a
//! virtual machine an idle vCPU's wake-up is part of every hop.

use super::edge::{self, SYSTEM};
use super::summary::Summary;
use anyhow::{Context, Result};
use remote::message::TelemetryStamp;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zlink::zenoh::Wait;

/// About a motor state's JSON.
const PAYLOAD_BYTES: usize = 700;
/// For the router to learn of the subscriber before the first put.
const DISCOVERY: Duration = Duration::from_secs(1);

#[derive(clap::Args, Debug)]
pub struct ZenohArgs {
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    pub messages: u32,
    /// Puts a second (the gateway sends motor state at 100).
    #[arg(long, default_value_t = 100.0)]
    pub hz: f64,
    /// Keep the second CPU busy meanwhile (`bench loop`'s hog).
    #[arg(long)]
    pub awake: bool,
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(args: &ZenohArgs) -> Result<()> {
    if !(args.hz.is_finite() && (0.1..=10_000.0).contains(&args.hz)) {
        anyhow::bail!("--hz {}: expected 0.1 to 10000 puts a second", args.hz);
    }
    if let Some(path) = &args.json {
        crate::output::check_writable(path)?;
    }
    let hog = args
        .awake
        .then(super::control_loop::spawn_hog)
        .transpose()?;
    let result = measure(args);
    if let Some(mut h) = hog {
        let _ = h.kill();
        let _ = h.wait();
    }
    let summary = result?.context("no put reached the subscriber")?;
    println!("put to callback  {}", summary.line());
    if let Some(path) = &args.json {
        let value = serde_json::json!({
            "bench": "zenoh",
            "messages": args.messages,
            "hz": args.hz,
            "payload_bytes": PAYLOAD_BYTES,
            "awake": args.awake,
            "put_to_callback": summary,
            "machine": super::machine(),
        });
        crate::output::write_json(path, &value)?;
    }
    Ok(())
}

fn measure(args: &ZenohArgs) -> Result<Option<Summary>> {
    let dir = crate::system::run_dir(&format!("zenoh-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let certs = dir.join("certs");
    edge::make_certs(&certs, "127.0.0.1")?;
    let endpoint = format!("tls/127.0.0.1:{}", edge::free_port()?);
    let toml = edge::gateway_toml(&dir, &certs, &endpoint, &dir.join("master.fifo"))?;
    let config = remote::GatewayConfig::from_toml(&std::fs::read_to_string(&toml)?)?;
    let router = zlink::open(zlink::gateway_config(&config)?)?;
    let console = zlink::Certificates {
        ca: certs.join("ca.pem"),
        certificate: certs.join("console.pem"),
        key: certs.join("console.key"),
    };
    let client = zlink::Remote::new(&endpoint, console)?.open(false, 5000)?;
    let key = remote::Keys::new(SYSTEM)?.telemetry(msgs::service::MOTOR_STATE.name);
    let ages = Arc::new(Mutex::new(Vec::with_capacity(args.messages as usize)));
    let seen = ages.clone();
    let _subscriber = client
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            let now = node::monotonic_ns();
            let stamp = sample
                .attachment()
                .and_then(|a| TelemetryStamp::decode(&a.to_bytes()));
            if let Some(s) = stamp {
                let mut ages = seen.lock().unwrap_or_else(|p| p.into_inner());
                ages.push(now.saturating_sub(s.put_monotonic_ns));
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("subscribing to {key}: {e}"))?;
    let publisher = zlink::telemetry_publisher(&router, key.clone())?;
    std::thread::sleep(DISCOVERY);
    let period = Duration::from_secs_f64(1.0 / args.hz);
    let start = Instant::now();
    for sent in 1..=u64::from(args.messages) {
        let stamp = TelemetryStamp {
            sent,
            put_monotonic_ns: node::monotonic_ns(),
        };
        publisher
            .put(vec![b'x'; PAYLOAD_BYTES])
            .attachment(stamp.encode().to_vec())
            .wait()
            .map_err(|e| anyhow::anyhow!("putting on {key}: {e}"))?;
        if let Some(rest) = (start + period * sent as u32).checked_duration_since(Instant::now()) {
            std::thread::sleep(rest);
        }
    }
    std::thread::sleep(Duration::from_millis(200));
    let _ = std::fs::remove_dir_all(&dir);
    let ages = std::mem::take(&mut *ages.lock().unwrap_or_else(|p| p.into_inner()));
    Ok(Summary::of(ages))
}
