//! `change-detector`: watches `Phi_L` on `ads/shape` for configuration
//! changes (the `detect` core's CUSUM). Every healthy sample yields a
//! `config/state`; an onset and a settling also notify `config/change`, so
//! a consumer can react the moment a change is seen.

use anyhow::Result;
use clap::Parser;
use detect::{ChangeDetector, DetectorParams, Event, Phase};
use iceoryx2::prelude::EventId;
use std::time::Duration;

#[derive(Parser)]
#[command(name = "change-detector", about = "Configuration-change detection")]
struct Args {
    #[command(flatten)]
    service: node::ServiceArgs,
    /// Noise of one `Phi_L` sample, deg: the CUSUM's scale (default:
    /// `DetectorParams::for_fused_ads`, which says why).
    #[arg(long, default_value_t = DetectorParams::for_fused_ads().noise_rad.to_degrees())]
    noise_deg: f64,
    /// Alarm threshold, in noise deviations.
    #[arg(long, default_value_t = DetectorParams::default().threshold_sigma)]
    threshold_sigma: f64,
}

/// `ads/shape` comes at 100-200 Hz: polling at 1 kHz adds under 1 ms.
const POLL: Duration = Duration::from_millis(1);
/// Modules 2 and 3 measure `Phi_L`.
const PHI_L_MODULES: u8 = 0b110;

fn params(args: &Args) -> Result<DetectorParams> {
    if !(args.noise_deg.is_finite() && args.noise_deg > 0.0 && args.noise_deg <= 30.0) {
        anyhow::bail!(
            "--noise-deg {}: expected above 0 and at most 30",
            args.noise_deg
        );
    }
    if !(args.threshold_sigma.is_finite() && (1.0..=100.0).contains(&args.threshold_sigma)) {
        anyhow::bail!(
            "--threshold-sigma {}: expected 1 to 100",
            args.threshold_sigma
        );
    }
    Ok(DetectorParams {
        noise_rad: args.noise_deg.to_radians(),
        threshold_sigma: args.threshold_sigma,
        ..DetectorParams::for_fused_ads()
    })
}

fn main() -> Result<()> {
    node::init_tracing();
    let args = Args::parse();
    let mut detector = ChangeDetector::new(params(&args)?);
    let domain = args.service.domain()?;
    let node = node::open_node(&domain, "change-detector")?;
    let shapes = msgs::subscriber::<msgs::AdsShape>(&node, msgs::service::ADS_SHAPE)?;
    let states = msgs::publisher::<msgs::ConfigState>(&node, msgs::service::CONFIG_STATE)?;
    let changes = msgs::notifier(&node, msgs::service::CONFIG_CHANGE)?;
    node::systemd::notify_ready();
    let mut watchdog = node::Watchdog::from_env();
    let mut ticker = node::Ticker::new(POLL);
    let mut state = Published::default();
    tracing::info!(noise_deg = args.noise_deg, "change-detector ready");
    while node::keep_running(&node, Duration::ZERO) {
        while let Ok(Some(shape)) = shapes.receive() {
            if shape.failed_modules & PHI_L_MODULES != 0 || !shape.phi_l_rad.is_finite() {
                continue;
            }
            let event = state.observe(&mut detector, &shape);
            let _ = states.send_copy(state.message());
            if let Some(e) = event {
                log(&e);
                let id = match e {
                    Event::Onset { .. } => msgs::config_change::ONSET,
                    Event::Settled { .. } => msgs::config_change::SETTLED,
                };
                let _ = changes.notify_with_custom_event_id(EventId::new(id));
            }
        }
        watchdog.tick();
        ticker.wait();
    }
    tracing::info!(samples = state.seq, "change-detector stopping");
    Ok(())
}

fn log(e: &Event) {
    match *e {
        Event::Onset { onset_s, from_rad } => tracing::info!(
            onset_s,
            from_deg = from_rad.to_degrees(),
            "configuration change began"
        ),
        Event::Settled {
            phi_l_rad,
            magnitude_rad,
            ..
        } => tracing::info!(
            phi_l_deg = phi_l_rad.to_degrees(),
            magnitude_deg = magnitude_rad.to_degrees(),
            "configuration settled"
        ),
    }
}

/// What `config/state` says, kept between samples.
#[derive(Default)]
struct Published {
    seq: u64,
    sample_time_ns: u64,
    phi_l_rad: f64,
    settled: bool,
    onset_time_ns: u64,
    from_rad: f64,
    magnitude_rad: f64,
}

impl Published {
    fn observe(&mut self, detector: &mut ChangeDetector, shape: &msgs::AdsShape) -> Option<Event> {
        let t_ns = shape.header.sample_time_ns;
        let event = detector.update(t_ns as f64 * 1e-9, shape.phi_l_rad);
        match event {
            Some(Event::Onset { onset_s, from_rad }) => {
                self.onset_time_ns = (onset_s.max(0.0) * 1e9) as u64;
                self.from_rad = from_rad;
            }
            Some(Event::Settled { magnitude_rad, .. }) => self.magnitude_rad = magnitude_rad,
            None => {}
        }
        self.settled = detector.phase() == Phase::Settled;
        self.phi_l_rad = detector.current_rad(shape.phi_l_rad);
        if !self.settled && self.onset_time_ns != 0 {
            self.magnitude_rad = self.phi_l_rad - self.from_rad;
        }
        self.seq += 1;
        self.sample_time_ns = t_ns;
        event
    }

    fn message(&self) -> msgs::ConfigState {
        msgs::ConfigState {
            header: msgs::Header {
                seq: self.seq,
                sample_time_ns: self.sample_time_ns,
            },
            phi_l_rad: self.phi_l_rad,
            settled: u8::from(self.settled),
            onset_time_ns: self.onset_time_ns,
            magnitude_rad: self.magnitude_rad,
        }
    }
}
