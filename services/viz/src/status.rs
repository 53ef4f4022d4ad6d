//! `/services`: `capstan status`'s report, built on a thread with an
//! iceoryx2 node of its own (a report listens to every topic for half a
//! second; the main loop must not wait for it).

use crate::channels::{topic, JsonChannel};
use crate::views::{FoxgloveTime, Services, UnixClock};
use std::time::Duration;

/// One report a second: each takes half of it.
const PERIOD: Duration = Duration::from_secs(1);

pub fn spawn(domain: node::Domain) -> anyhow::Result<()> {
    let mut channel = JsonChannel::<Services>::new(topic::SERVICES, "capstan.viz.Services.v1")?;
    std::thread::Builder::new()
        .name("services".into())
        .spawn(move || {
            let node = match node::open_node(&domain, "viz-status") {
                Ok(n) => n,
                Err(e) => return tracing::error!("services view: {e}"),
            };
            let clock = UnixClock::now();
            let name = domain.to_string();
            let mut ticker = node::Ticker::new(PERIOD);
            loop {
                ticker.wait();
                if !channel.listened() {
                    continue;
                }
                match tap::status::report(&node, &name) {
                    Ok(report) => {
                        let now_ns = node::monotonic_ns();
                        let services = Services {
                            timestamp: clock.time(now_ns),
                            report,
                        };
                        channel.log(&services, clock.unix_ns(now_ns));
                    }
                    Err(e) => tracing::warn!("services view: {e}"),
                }
            }
        })?;
    Ok(())
}
