//! Watching a pipeline from outside its sample path (the supervisor, tools): a topic read on the
//! watcher's own period without a listener, and the pipeline's nodes listed and cleaned.

use std::fmt::Debug;

use iceoryx2::config::Config;
use iceoryx2::node::NodeView;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::Service as IoxService;

use crate::error::iox;
use crate::Result;

/// A subscriber without a listener: its owner drains it on its own period and is never woken by
/// the publisher (the supervisor, so that it does not compete with the stages on every sample).
/// The same-named event service is opened (created, before any stage starts) and held, so that a
/// stage killed while it opens its ports can never leave that service half-created.
pub struct Watcher<S: IoxService, T: Debug + ZeroCopySend + 'static> {
    name: String,
    subscriber: Subscriber<S, T, ()>,
    _event: EventFactory<S>,
}

impl<S: IoxService, T: Debug + ZeroCopySend + Copy + 'static> Watcher<S, T> {
    /// Opens (or creates) topic `name` with the pipeline's QoS and subscribes with the pipeline's
    /// buffer ([`crate::ipc::SUBSCRIBER_BUFFER`]).
    pub fn open(node: &Node<S>, name: &str) -> Result<Self> {
        let subscriber = crate::ipc::pubsub::<S, T>(node, name)?
            .subscriber_builder()
            .buffer_size(crate::ipc::SUBSCRIBER_BUFFER)
            .create()
            .map_err(iox(format!("create subscriber on {name:?}")))?;
        let event = crate::ipc::event::<S>(node, name)?;
        Ok(Watcher {
            name: name.to_owned(),
            subscriber,
            _event: event,
        })
    }

    /// The next sample received, if any (no system call).
    pub fn receive(&self) -> Result<Option<T>> {
        crate::ipc::receive_copy(&self.subscriber, &self.name)
    }

    pub fn name(&self) -> &str {
        &self.name
    }
}

/// Removes the resources of every dead node under `cfg` (a killed stage leaves its node behind);
/// returns how many were removed.
pub fn remove_stale_nodes<S: IoxService>(cfg: &Config) -> usize {
    let mut removed = 0;
    let result = Node::<S>::list(cfg, |state| {
        if let NodeState::Dead(view) = state {
            match view.try_remove_stale_resources() {
                Ok(()) => removed += 1,
                Err(e) => tracing::warn!("cannot remove the resources of a dead node: {e:?}"),
            }
        }
        CallbackProgression::Continue
    });
    if let Err(e) = result {
        tracing::warn!("cannot list iceoryx2 nodes: {e:?}");
    }
    removed
}

/// Process ids of the nodes under `cfg` that are alive (a stage is up once its node exists).
pub fn alive_node_pids<S: IoxService>(cfg: &Config) -> Vec<u32> {
    let mut pids = Vec::new();
    let _ = Node::<S>::list(cfg, |state| {
        if let NodeState::Alive(view) = state {
            if let Ok(pid) = view.id().pid::<S>() {
                pids.push(pid.value() as u32);
            }
        }
        CallbackProgression::Continue
    });
    pids
}
