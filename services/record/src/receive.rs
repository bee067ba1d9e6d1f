//! The receive side: one subscriber per topic, drained on a short period into the bounded queue
//! of the writer thread. Nothing here blocks or touches the disk: a full queue drops the sample
//! and counts it, so that a slow disk never stalls the receive loop (and the 64-sample subscriber
//! buffers never overflow because of it).

use crate::topics::{Captured, Recorded};
use crossbeam::channel::{Sender, TrySendError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::Service as IoxService;

/// Counters of one topic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TopicStats {
    /// Samples taken from the subscriber.
    pub received: u64,
    /// Dropped because the writer's queue was full (the disk did not keep up).
    pub dropped: u64,
    /// Missing from the seq sequence (overwritten in the subscriber buffer before we read them).
    pub lost: u64,
    /// Times the seq went backwards: the publisher restarted.
    pub restarts: u64,
    /// Samples with seq 0 or the previous seq again (the alert's decisions on silence).
    pub repeats: u64,
    pub last_seq: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum DrainError {
    #[error("receive on {topic}: {detail}")]
    Receive { topic: &'static str, detail: String },
    #[error("the writer thread has stopped")]
    WriterGone,
}

/// A topic's subscriber, type-erased so that the receive loop holds all topics in one list.
pub trait Drain {
    /// Move every pending sample into the queue.
    fn drain(&mut self, queue: &Sender<Captured>) -> Result<(), DrainError>;
    fn service(&self) -> &'static str;
    fn stats(&self) -> TopicStats;
}

pub struct TopicSub<S: IoxService, T: Recorded> {
    index: usize,
    subscriber: Subscriber<S, T, ()>,
    stats: TopicStats,
}

impl<S: IoxService, T: Recorded> TopicSub<S, T> {
    pub fn open(node: &Node<S>, index: usize) -> clearance_runtime::Result<Self> {
        // No listener: the loop polls on a period instead of waking for every sample.
        let subscriber = clearance_runtime::ipc::pubsub::<S, T>(node, T::SERVICE)?
            .subscriber_builder()
            .create()
            .map_err(|e| clearance_runtime::RuntimeError::Iox {
                what: format!("create subscriber on {:?}", T::SERVICE),
                detail: format!("{e:?}"),
            })?;
        Ok(TopicSub {
            index,
            subscriber,
            stats: TopicStats::default(),
        })
    }

    pub fn index(&self) -> usize {
        self.index
    }
}

impl<S: IoxService, T: Recorded> Drain for TopicSub<S, T> {
    fn drain(&mut self, queue: &Sender<Captured>) -> Result<(), DrainError> {
        loop {
            let sample = match self.subscriber.receive() {
                Ok(Some(s)) => *s,
                Ok(None) => return Ok(()),
                Err(e) => {
                    return Err(DrainError::Receive {
                        topic: T::SERVICE,
                        detail: format!("{e:?}"),
                    })
                }
            };
            let st = &mut self.stats;
            st.received += 1;
            let seq = sample.seq();
            if seq == 0 || seq == st.last_seq {
                // A decision without a new sample (alert on silence): not a loss, not a restart.
                st.repeats += 1;
            } else if st.last_seq != 0 && seq > st.last_seq + 1 {
                let lost = seq - st.last_seq - 1;
                if st.lost == 0 {
                    tracing::warn!(
                        topic = T::SERVICE,
                        seq,
                        lost,
                        "samples lost before the recorder read them (subscriber buffer overflowed)"
                    );
                }
                st.lost += lost;
            } else if st.last_seq != 0 && seq < st.last_seq {
                st.restarts += 1;
                tracing::info!(
                    topic = T::SERVICE,
                    seq,
                    "the publisher restarted its sequence"
                );
            }
            if seq != 0 {
                st.last_seq = seq;
            }
            match queue.try_send(sample.captured()) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    if st.dropped == 0 {
                        tracing::warn!(
                            topic = T::SERVICE,
                            seq,
                            "the writer cannot keep up: dropping samples (counted)"
                        );
                    }
                    st.dropped += 1;
                }
                Err(TrySendError::Disconnected(_)) => return Err(DrainError::WriterGone),
            }
        }
    }

    fn service(&self) -> &'static str {
        T::SERVICE
    }

    fn stats(&self) -> TopicStats {
        self.stats
    }
}
