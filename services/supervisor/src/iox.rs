//! The supervisor's iceoryx2 plumbing: the isolated config, opening topics as a watcher, the Health
//! publisher and stale-resource cleanup.

use std::path::Path as StdPath;

use anyhow::{anyhow, Result};
use iceoryx2::config::Config;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

/// The pipeline's isolation (`[isolation]` plus CLEARANCE_IOX_PREFIX / CLEARANCE_IOX_ROOT), as every
/// stage reads it.
#[derive(Debug, Clone, PartialEq)]
pub struct Isolation {
    pub prefix: Option<String>,
    pub root: Option<String>,
}

impl Isolation {
    pub fn from_pipeline_file(path: &StdPath) -> Result<Self> {
        let iso = clearance_runtime::config::Isolation::load(path)?;
        Ok(Self {
            prefix: iso.prefix,
            root: iso.root,
        })
    }

    /// The iceoryx2 config with this isolation applied.
    pub fn iceoryx_config(&self) -> Result<Config> {
        Ok(clearance_runtime::config::Isolation {
            prefix: self.prefix.clone(),
            root: self.root.clone(),
        }
        .iox_config()?)
    }
}

pub fn create_node(name: &str, cfg: &Config) -> Result<Node<ipc::Service>> {
    let node_name: NodeName = name
        .try_into()
        .map_err(|e| anyhow!("node name {name:?}: {e:?}"))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("cannot create iceoryx2 node {name:?}: {e:?}"))
}

/// A subscriber without a listener: its owner drains it on its own period and is never woken by
/// the publisher (the supervisor, so that it does not compete with the stages on every sample).
/// The same-named event service is opened (created, before any stage starts) and held, so that a
/// stage killed while it opens its ports can never leave that service half-created.
pub struct Subscription<T: std::fmt::Debug + ZeroCopySend + 'static> {
    pub subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    pub event: iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
}

pub fn subscribe<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<Subscription<T>> {
    let subscriber = clearance_runtime::ipc::pubsub::<ipc::Service, T>(node, name)?
        .subscriber_builder()
        .buffer_size(clearance_runtime::ipc::SUBSCRIBER_BUFFER)
        .create()
        .map_err(|e| anyhow!("cannot subscribe to {name}: {e:?}"))?;
    let event = clearance_runtime::ipc::event::<ipc::Service>(node, name)?;
    Ok(Subscription { subscriber, event })
}

/// A subscriber paired with the listener of the same-named event service.
pub struct Watch<T: std::fmt::Debug + ZeroCopySend + 'static> {
    pub subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    pub listener: iceoryx2::port::listener::Listener<ipc::Service>,
}

pub fn watch<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<Watch<T>> {
    let subscriber = subscribe::<T>(node, name)?.subscriber;
    let event = clearance_runtime::ipc::event::<ipc::Service>(node, name)?;
    let listener = event
        .listener_builder()
        .create()
        .map_err(|e| anyhow!("cannot listen on {name}: {e:?}"))?;
    Ok(Watch {
        subscriber,
        listener,
    })
}

/// A publisher paired with the notifier of the same-named event service.
pub struct Announce<T: std::fmt::Debug + ZeroCopySend + 'static> {
    pub publisher: iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
    pub notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Announce<T> {
    pub fn send(&self, value: T) -> Result<()> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| anyhow!("loan: {e:?}"))?;
        sample
            .write_payload(value)
            .send()
            .map_err(|e| anyhow!("send: {e:?}"))?;
        self.notifier
            .notify()
            .map_err(|e| anyhow!("notify: {e:?}"))?;
        Ok(())
    }
}

pub fn announce<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<Announce<T>> {
    let pubsub = clearance_runtime::ipc::pubsub::<ipc::Service, T>(node, name)?;
    let publisher = pubsub
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("cannot publish on {name}: {e:?}"))?;
    let notifier = clearance_runtime::ipc::event::<ipc::Service>(node, name)?
        .notifier_builder()
        .create()
        .map_err(|e| anyhow!("cannot notify on {name}: {e:?}"))?;
    Ok(Announce {
        publisher,
        notifier,
    })
}

/// Removes the resources of every dead node under `cfg` (a killed stage leaves its node behind);
/// returns how many were removed.
pub fn remove_stale_nodes(cfg: &Config) -> usize {
    let mut removed = 0;
    let result = Node::<ipc::Service>::list(cfg, |state| {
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

/// Number of nodes under `cfg` whose process is alive.
pub fn alive_nodes(cfg: &Config) -> usize {
    let mut alive = 0;
    let _ = Node::<ipc::Service>::list(cfg, |state| {
        if let NodeState::Alive(_) = state {
            alive += 1;
        }
        CallbackProgression::Continue
    });
    alive
}

/// Number of nodes of any state under `cfg`.
fn any_nodes(cfg: &Config) -> usize {
    let mut n = 0;
    let _ = Node::<ipc::Service>::list(cfg, |_| {
        n += 1;
        CallbackProgression::Continue
    });
    n
}

/// At the end of a run with its own prefix: once no node of that prefix is left, removes what
/// iceoryx2 leaves behind per prefix (the `.global_mgmt` file in /dev/shm and the empty folders of
/// the root path). Never touches the default prefix, which other programs share.
pub fn remove_prefix_leftovers(iso: &Isolation, cfg: &Config) {
    let Some(prefix) = iso
        .prefix
        .as_deref()
        .filter(|p| !p.is_empty() && *p != "iox2_")
    else {
        return;
    };
    if any_nodes(cfg) > 0 {
        return;
    }
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for e in entries.flatten() {
            let name = e.file_name();
            let name = name.to_string_lossy();
            if name.starts_with(prefix) && name.ends_with(".global_mgmt") {
                if let Err(err) = std::fs::remove_file(e.path()) {
                    tracing::warn!("cannot remove {}: {err}", e.path().display());
                }
            }
        }
    }
    if let Some(root) = &iso.root {
        remove_empty_dirs(StdPath::new(root));
    }
}

fn remove_empty_dirs(dir: &StdPath) {
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            if e.path().is_dir() {
                remove_empty_dirs(&e.path());
            }
        }
    }
    let _ = std::fs::remove_dir(dir); // fails (and is left) when not empty
}

/// Process ids of the nodes under `cfg` that are alive (a stage is up once its node exists).
pub fn alive_node_pids(cfg: &Config) -> Vec<u32> {
    let mut pids = Vec::new();
    let _ = Node::<ipc::Service>::list(cfg, |state| {
        if let NodeState::Alive(view) = state {
            if let Ok(pid) = view.id().pid::<ipc::Service>() {
                pids.push(pid.value() as u32);
            }
        }
        CallbackProgression::Continue
    });
    pids
}
