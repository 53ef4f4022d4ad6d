//! One pass of the live view: take what the system published since the
//! last, tell what changed to the log, and send each view when its rate
//! says so. Every buffer is bounded: a view that falls behind loses
//! samples (counted), the loop never waits for it.

use crate::channels::{at, Channels};
use crate::events::{Event, Level, Watch};
use crate::feeds::Feed;
use crate::scene::{self, Dimensions, SceneInput};
use crate::views::{FoxgloveTime, Latest, Stats, UnixClock};
use control::lookup::LookupTable;
use foxglove::messages::{log, Log};
use msgs::service as topics;
use msgs::{AdsShape, ConfigState, ControllerStatus, MotorState, Reference, TeleopState, Truth};
use remote::Decimator;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// The view's own health goes out once a second.
const STATS_RATE_HZ: f64 = 1.0;

struct Feeds {
    reference: Feed<Reference>,
    shape: Feed<AdsShape>,
    truth: Feed<Truth>,
    motor: Feed<MotorState>,
    config: Feed<ConfigState>,
    teleop: Feed<TeleopState>,
    controller: Feed<ControllerStatus>,
}

impl Feeds {
    fn open(node: &node::IpcNode) -> anyhow::Result<Self> {
        Ok(Self {
            reference: Feed::open(node, topics::REFERENCE)?,
            shape: Feed::open(node, topics::ADS_SHAPE)?,
            truth: Feed::open(node, topics::TRUTH)?,
            motor: Feed::open(node, topics::MOTOR_STATE)?,
            config: Feed::open(node, topics::CONFIG_STATE)?,
            teleop: Feed::open(node, topics::TELEOP_STATE)?,
            controller: Feed::open(node, topics::CONTROLLER_STATUS)?,
        })
    }

    fn lost(&self) -> u64 {
        self.reference.lost()
            + self.shape.lost()
            + self.truth.lost()
            + self.motor.lost()
            + self.config.lost()
            + self.teleop.lost()
            + self.controller.lost()
    }
}

/// Each view's rate.
struct Rates {
    views: Decimator,
    scene: Decimator,
    stats: Decimator,
}

pub struct LiveView {
    feeds: Feeds,
    latest: Latest,
    watch: Watch,
    channels: Channels,
    rates: Rates,
    clock: UnixClock,
    lookup: [LookupTable; msgs::DOFS],
    dims: Dimensions,
    backlog: usize,
    requests_refused: Arc<AtomicU64>,
}

impl LiveView {
    pub fn open(
        node: &node::IpcNode,
        config: &crate::config::VizConfig,
        lookup: [LookupTable; msgs::DOFS],
        dims: Dimensions,
        requests_refused: Arc<AtomicU64>,
    ) -> anyhow::Result<Self> {
        Ok(Self {
            feeds: Feeds::open(node)?,
            latest: Latest::default(),
            watch: Watch::default(),
            channels: Channels::new()?,
            rates: Rates {
                views: Decimator::new(config.rate_hz),
                scene: Decimator::new(config.scene_rate_hz),
                stats: Decimator::new(STATS_RATE_HZ),
            },
            clock: UnixClock::now(),
            lookup,
            dims,
            backlog: config.backlog,
            requests_refused,
        })
    }

    /// Takes every new sample and sends what is due; returns the messages sent.
    pub fn pass(&mut self, now_ns: u64, clients: usize) -> u64 {
        let mut events = Vec::new();
        self.take(&mut events);
        let mut sent = 0;
        for event in &events {
            sent += u64::from(self.log(event));
        }
        if self.rates.views.due(now_ns) {
            sent += self.send_views(now_ns);
        }
        if self.rates.scene.due(now_ns) {
            sent += u64::from(self.send_scene());
        }
        if self.rates.stats.due(now_ns) {
            let stats = Stats {
                timestamp: self.clock.time(now_ns),
                clients,
                samples_lost: self.feeds.lost(),
                requests_refused: self.requests_refused.load(Ordering::Relaxed),
                backlog: self.backlog,
            };
            sent += u64::from(self.channels.stats.log(&stats, self.clock.unix_ns(now_ns)));
        }
        sent
    }

    fn take(&mut self, events: &mut Vec<Event>) {
        let (f, latest, watch) = (&mut self.feeds, &mut self.latest, &mut self.watch);
        f.reference.take(|s| latest.reference = Some(*s));
        f.shape.take(|s| latest.shape = Some(*s));
        f.truth.take(|s| latest.truth = Some(*s));
        f.motor.take(|s| {
            events.extend(watch.guard(s));
            latest.motor = Some(*s);
        });
        f.config.take(|s| {
            events.extend(watch.config(s));
            latest.config = Some(*s);
        });
        f.teleop.take(|s| {
            events.extend(watch.teleop(s));
            latest.teleop = Some(*s);
        });
        f.controller.take(|s| {
            events.extend(watch.controller(s));
            latest.controllers.insert(s.instance_id, *s);
        });
    }

    fn send_views(&mut self, now_ns: u64) -> u64 {
        let (c, clock, latest) = (&mut self.channels, &self.clock, &mut self.latest);
        let stamp = |t: crate::views::Time| u64::from(t.sec) * 1_000_000_000 + u64::from(t.nsec);
        let mut sent = 0;
        if let Some(tip) = latest.tip(clock, &self.lookup) {
            sent += u64::from(c.tip.log(&tip, stamp(tip.timestamp)));
        }
        if let Some(tendons) = latest.tendons(clock) {
            sent += u64::from(c.tendons.log(&tendons, stamp(tendons.timestamp)));
        }
        if let Some(shape) = latest.shape(clock) {
            sent += u64::from(c.shape.log(&shape, stamp(shape.timestamp)));
        }
        if let Some(guard) = latest.guard(clock) {
            sent += u64::from(c.guard.log(&guard, stamp(guard.timestamp)));
        }
        if let Some(teleop) = latest.teleop(clock) {
            sent += u64::from(c.teleop.log(&teleop, stamp(teleop.timestamp)));
        }
        let controllers = latest.controllers(clock, now_ns);
        sent += u64::from(c.controller.log(&controllers, clock.unix_ns(now_ns)));
        sent
    }

    fn send_scene(&mut self) -> bool {
        let Some(shape) = self.latest.shape else {
            return false;
        };
        if !self.channels.scene.has_sinks() {
            return false;
        }
        let unix_ns = self.clock.unix_ns(shape.header.sample_time_ns);
        let input = SceneInput {
            timestamp: timestamp(unix_ns),
            phi_l_rad: shape.phi_l_rad,
            theta_rad: shape.is_healthy().then_some(shape.theta_rad),
            reference_theta_rad: self
                .latest
                .reference
                .map(|r| [0, 1].map(|d| self.lookup[d].theta_for_chi_rad(r.chi_ref_m[d]))),
        };
        let update = scene::scene(&input, &self.dims);
        self.channels.scene.log_with_meta(&update, at(unix_ns));
        true
    }

    fn log(&self, event: &Event) -> bool {
        let unix_ns = self.clock.unix_ns(event.time_ns);
        let level = match event.level {
            Level::Info => log::Level::Info,
            Level::Warning => log::Level::Warning,
        };
        let line = Log {
            timestamp: Some(timestamp(unix_ns)),
            level: level as i32,
            message: event.message.clone(),
            name: event.source.into(),
            file: String::new(),
            line: 0,
        };
        self.channels.log.log_with_meta(&line, at(unix_ns));
        true
    }
}

fn timestamp(unix_ns: u64) -> foxglove::messages::Timestamp {
    let t = crate::views::Time::from_unix_ns(unix_ns);
    foxglove::messages::Timestamp::new(t.sec, t.nsec)
}
