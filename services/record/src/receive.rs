//! The receive side: one polled input per topic, drained on the sink's tick into the bounded queue
//! of the writer thread. Nothing here blocks or touches the disk: a full queue drops the sample
//! and counts it, so that a slow disk never stalls the receive loop (and the 64-sample subscriber
//! buffers never overflow because of it).

use crate::topics::{Captured, Recorded};
use clearance_messages::Payload;
use clearance_runtime::SinkInput;
use crossbeam::channel::{Sender, TrySendError};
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
    /// A receive failed (the runtime's error names the topic).
    #[error(transparent)]
    Receive(#[from] clearance_runtime::RuntimeError),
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

/// A topic read by the recorder: a polled input of the runtime's sink role (no listener: the
/// loop reads every topic on its tick instead of waking for every sample, and no publisher pays
/// a notification for the recorder). The runtime counts its seqs; the queue's drops are ours.
pub struct TopicSub<S: IoxService, T: Recorded> {
    index: usize,
    input: SinkInput<S, T>,
    dropped: u64,
}

impl<S: IoxService, T: Recorded> TopicSub<S, T> {
    pub fn open(node: &Node<S>, index: usize) -> clearance_runtime::Result<Self> {
        Ok(TopicSub {
            index,
            input: SinkInput::polled(node)?,
            dropped: 0,
        })
    }

    pub fn index(&self) -> usize {
        self.index
    }
}

impl<S: IoxService, T: Recorded> Drain for TopicSub<S, T> {
    fn drain(&mut self, queue: &Sender<Captured>) -> Result<(), DrainError> {
        let dropped = &mut self.dropped;
        self.input.try_receive_pending(|sample: &T| {
            match queue.try_send((*sample).captured()) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    if *dropped == 0 {
                        tracing::warn!(
                            topic = T::SERVICE,
                            seq = Payload::seq(sample),
                            "the writer cannot keep up: dropping samples (counted)"
                        );
                    }
                    *dropped += 1;
                }
                Err(TrySendError::Disconnected(_)) => return Err(DrainError::WriterGone),
            }
            Ok(())
        })?;
        Ok(())
    }

    fn service(&self) -> &'static str {
        T::SERVICE
    }

    fn stats(&self) -> TopicStats {
        let st = self.input.stats();
        TopicStats {
            received: st.received,
            dropped: self.dropped,
            lost: st.lost,
            restarts: st.restarts,
            repeats: st.repeats,
            last_seq: st.last_seq,
        }
    }
}
