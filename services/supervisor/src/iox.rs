//! The supervisor's iceoryx2 plumbing: the isolated config, opening topics as a watcher, the Health
//! publisher and stale-resource cleanup.

use std::path::Path as StdPath;

use anyhow::{anyhow, Context, Result};
use iceoryx2::config::Config;
use iceoryx2::prelude::*;

/// QoS the supervisor asks for when it opens (or is first to create) a pipeline topic. With
/// open_or_create these are minimums, so they are generous enough for every stage's own request.
pub const MAX_PUBLISHERS: usize = 2;
pub const MAX_SUBSCRIBERS: usize = 8;
pub const MAX_NODES: usize = 16;
pub const SUBSCRIBER_BUFFER: usize = 16;
pub const HISTORY: usize = 1;
pub const MAX_LISTENERS: usize = 8;
pub const MAX_NOTIFIERS: usize = 4;

/// The iceoryx2 prefix and root path of one pipeline: the `[isolation]` table of the pipeline file,
/// overridden by CLEARANCE_IOX_PREFIX / CLEARANCE_IOX_ROOT (tests set these per run).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Isolation {
    pub prefix: Option<String>,
    pub root: Option<String>,
}

impl Isolation {
    pub fn from_pipeline_file(path: &StdPath) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let value: toml::Table =
            toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
        let table = value.get("isolation").and_then(|v| v.as_table());
        let field = |name: &str| -> Result<Option<String>> {
            match table.and_then(|t| t.get(name)) {
                None => Ok(None),
                Some(toml::Value::String(s)) => Ok(Some(s.clone())),
                Some(other) => Err(anyhow!(
                    "{}: [isolation] {name}: expected a string, got {other}",
                    path.display()
                )),
            }
        };
        let mut iso = Isolation {
            prefix: field("prefix")?,
            root: field("root")?.or(field("root_path")?),
        };
        if let Ok(p) = std::env::var("CLEARANCE_IOX_PREFIX") {
            iso.prefix = Some(p);
        }
        if let Ok(r) = std::env::var("CLEARANCE_IOX_ROOT") {
            iso.root = Some(r);
        }
        Ok(iso)
    }

    /// The iceoryx2 config with this isolation applied (root path with a trailing '/').
    pub fn iceoryx_config(&self) -> Result<Config> {
        let mut cfg = Config::default();
        if let Some(prefix) = &self.prefix {
            cfg.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| {
                anyhow!("[isolation] prefix {prefix:?} is not a valid file name: {e:?}")
            })?;
        }
        if let Some(root) = &self.root {
            let root = if root.ends_with('/') {
                root.clone()
            } else {
                format!("{root}/")
            };
            let path = iceoryx2::prelude::Path::new(root.as_bytes())
                .map_err(|e| anyhow!("[isolation] root {root:?} is not a valid path: {e:?}"))?;
            cfg.global.set_root_path(&path);
        }
        Ok(cfg)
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

fn service_name(name: &str) -> Result<ServiceName> {
    name.try_into()
        .map_err(|e| anyhow!("service name {name:?}: {e:?}"))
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
    let svc_name = service_name(name)?;
    let pubsub = node
        .service_builder(&svc_name)
        .publish_subscribe::<T>()
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .history_size(HISTORY)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .open_or_create()
        .map_err(|e| anyhow!("cannot open topic {name}: {e:?}"))?;
    let subscriber = pubsub
        .subscriber_builder()
        .buffer_size(SUBSCRIBER_BUFFER)
        .create()
        .map_err(|e| anyhow!("cannot subscribe to {name}: {e:?}"))?;
    let event = open_event(node, &svc_name, name)?;
    let listener = event
        .listener_builder()
        .create()
        .map_err(|e| anyhow!("cannot listen on {name}: {e:?}"))?;
    Ok(Watch {
        subscriber,
        listener,
    })
}

fn open_event(
    node: &Node<ipc::Service>,
    svc_name: &ServiceName,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>> {
    node.service_builder(svc_name)
        .event()
        .max_listeners(MAX_LISTENERS)
        .max_notifiers(MAX_NOTIFIERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| anyhow!("cannot open event service {name}: {e:?}"))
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
    let svc_name = service_name(name)?;
    let pubsub = node
        .service_builder(&svc_name)
        .publish_subscribe::<T>()
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .history_size(HISTORY)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .open_or_create()
        .map_err(|e| anyhow!("cannot open topic {name}: {e:?}"))?;
    let publisher = pubsub
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("cannot publish on {name}: {e:?}"))?;
    let notifier = open_event(node, &svc_name, name)?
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
