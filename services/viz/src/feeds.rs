//! The system's topics the views are made from, each a subscriber that
//! counts the samples it never saw (its buffer overflowed: the view fell
//! behind, the loop did not wait).

use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::service::ipc::Service as Ipc;
use msgs::{Stamped, Topic};

pub struct Feed<T: Stamped> {
    topic: &'static str,
    subscriber: Subscriber<Ipc, T, ()>,
    seq: tap::SeqTracker,
}

impl<T: Stamped> Feed<T> {
    pub fn open(node: &node::IpcNode, topic: Topic<T>) -> anyhow::Result<Self> {
        Ok(Self {
            topic: topic.name,
            subscriber: msgs::subscriber(node, topic)?,
            seq: tap::SeqTracker::default(),
        })
    }

    /// Hands every buffered sample to `f`, oldest first.
    pub fn take(&mut self, mut f: impl FnMut(&T)) -> usize {
        let mut count = 0;
        loop {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    self.seq
                        .observe(sample.origin().value(), sample.payload().header().seq);
                    f(sample.payload());
                    count += 1;
                }
                Ok(None) => return count,
                Err(e) => {
                    tracing::warn!("{}: receiving: {e:?}", self.topic);
                    return count;
                }
            }
        }
    }

    pub fn lost(&self) -> u64 {
        self.seq.lost()
    }
}
