//! netem's delay in user space: this machine's kernel has no `sch_netem`
//! ("Specified qdisc kind is unknown"), so the packets iptables hands to
//! an NFQUEUE are held for the delay and then let through, in order. Loss
//! stays the kernel's (iptables `statistic`).

use super::netns::{Link, Side};
use anyhow::{Context, Result};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::Arc;
use std::time::{Duration, Instant};

pub struct Delay {
    stop: Arc<AtomicBool>,
    pub held: Arc<AtomicU64>,
    thread: Option<std::thread::JoinHandle<Result<()>>>,
}

impl Delay {
    /// Holds every packet queued on `queue` in the SBC's namespace for `by`.
    pub fn start(link: &Link, queue: u16, by: Duration) -> Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let held = Arc::new(AtomicU64::new(0));
        let (s, h) = (stop.clone(), held.clone());
        let sbc = link.path(Side::Sbc);
        let thread = std::thread::Builder::new()
            .name("netem-delay".into())
            .spawn(move || {
                super::netns::enter(&sbc)?;
                hold(queue, by, &s, &h)
            })
            .context("starting the delay thread")?;
        Ok(Self {
            stop,
            held,
            thread: Some(thread),
        })
    }
}

fn hold(queue: u16, by: Duration, stop: &AtomicBool, held: &AtomicU64) -> Result<()> {
    let mut q = nfq::Queue::open().context("opening NFQUEUE")?;
    q.bind(queue).context("binding NFQUEUE")?;
    q.set_queue_max_len(queue, 65_536)
        .context("sizing NFQUEUE")?;
    q.set_nonblocking(true);
    let mut waiting: VecDeque<(Instant, nfq::Message)> = VecDeque::new();
    while !stop.load(Relaxed) {
        let mut idle = true;
        while let Ok(msg) = q.recv() {
            waiting.push_back((Instant::now() + by, msg));
            held.fetch_add(1, Relaxed);
            idle = false;
        }
        while waiting
            .front()
            .is_some_and(|(due, _)| *due <= Instant::now())
        {
            let (_, mut msg) = waiting.pop_front().expect("checked");
            msg.set_verdict(nfq::Verdict::Accept);
            q.verdict(msg).context("releasing a packet")?;
            idle = false;
        }
        if idle {
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    for (_, mut msg) in waiting {
        msg.set_verdict(nfq::Verdict::Accept);
        let _ = q.verdict(msg);
    }
    Ok(())
}

impl Drop for Delay {
    fn drop(&mut self) {
        self.stop.store(true, Relaxed);
        if let Some(t) = self.thread.take() {
            if let Ok(Err(e)) = t.join() {
                eprintln!("the link's delay: {e:#}");
            }
        }
    }
}
