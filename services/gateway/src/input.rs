//! The console's master device in: snapshots from zenoh, fresh ones
//! turned into joystick events on the teleop process's device, stale ones
//! dropped and counted. On a thread of its own, woken by each snapshot,
//! so input reaches teleop as it arrives.

use crate::counters::Counters;
use crate::device::{Applied, Device};
use anyhow::{Context, Result};
use remote::message::InputSnapshot;
use remote::{Dropped, Freshness, MasterOutput, RemoteMaster};
use std::time::Duration;
use zlink::zenoh::Wait;

/// How often silence is checked between snapshots.
const TICK: Duration = Duration::from_millis(10);

pub fn spawn(
    session: zlink::zenoh::Session,
    config: &remote::GatewayConfig,
    counters: Counters,
) -> Result<()> {
    let key = config.keys().input();
    let subscriber = session
        .declare_subscriber(key.clone())
        .wait()
        .map_err(|e| anyhow::anyhow!("subscribing to {key}: {e}"))?;
    let i = &config.input;
    let mut master = RemoteMaster::new(Freshness::from_ms(i.max_age_ms), i.silence_ms * 1_000_000);
    let mut device = Device::new(i.device.clone());
    std::thread::Builder::new()
        .name("input".into())
        .spawn(move || {
            while let Ok(sample) = subscriber.recv_timeout(TICK) {
                if let Some(sample) = sample {
                    on_snapshot(
                        &sample.payload().to_bytes(),
                        &mut master,
                        &mut device,
                        &counters,
                    );
                }
                let out = master.tick(remote::unix_now_ns());
                apply(&mut device, &mut master, out, &counters, None);
            }
        })
        .context("starting the input thread")?;
    Ok(())
}

fn on_snapshot(bytes: &[u8], master: &mut RemoteMaster, device: &mut Device, counters: &Counters) {
    let snapshot = match InputSnapshot::decode(bytes) {
        Ok(s) => s,
        Err(e) => {
            if counters.count(&counters.input_invalid) == 1 {
                tracing::warn!("input: {e} (dropped; further ones are counted)");
            }
            return;
        }
    };
    let now_unix_ns = remote::unix_now_ns();
    let now_ms = (node::monotonic_ns() / 1_000_000) as u32;
    match master.on_snapshot(&snapshot, now_unix_ns, now_ms) {
        Ok(out) => {
            let age_ns = now_unix_ns.saturating_sub(snapshot.sent_unix_ns);
            apply(device, master, out, counters, Some(age_ns));
        }
        Err(Dropped::Stale(e)) => {
            if counters.count(&counters.input_stale) == 1 {
                tracing::warn!("input: {e} (dropped; further ones are counted)");
            }
        }
        Err(Dropped::OutOfOrder { .. }) => {
            counters.count(&counters.input_out_of_order);
        }
    }
}

fn apply(
    device: &mut Device,
    master: &mut RemoteMaster,
    out: MasterOutput,
    counters: &Counters,
    age_ns: Option<u64>,
) {
    let plugging = matches!(out, MasterOutput::Plug(_));
    match device.apply(out) {
        Ok(applied) => {
            if let Some(age_ns) = age_ns {
                counters.applied(age_ns);
            }
            match applied {
                Applied::Plugged => {
                    counters.count(&counters.plugs);
                    tracing::info!(
                        "a console's master device plugged in as {}",
                        device.path().display()
                    );
                }
                Applied::Unplugged => {
                    counters.count(&counters.unplugs);
                    tracing::warn!("the console's input fell silent: its master device is unplugged (teleop holds)");
                }
                Applied::Written | Applied::Nothing => {}
            }
        }
        Err(e) => {
            if counters.count(&counters.device_errors) == 1 || plugging {
                tracing::warn!(
                    "the master device {}: {e} (is teleop reading it?)",
                    device.path().display()
                );
            }
            // What the device did not take is lost: start over from the
            // next snapshot, plugged in afresh with the whole state.
            let _ = device.apply(MasterOutput::Unplug);
            master.forget();
        }
    }
}
