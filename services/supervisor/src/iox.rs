//! Raw iceoryx2 ports for the end-to-end tests and the latency harness (a subscriber with its
//! listener, a publisher with its notifier, the pipeline's isolation), opened with the runtime's
//! QoS. The supervisor itself uses clearance-runtime: its node, its Health output
//! (`clearance_runtime::Output`), its watchers and the node listing and cleanup
//! (`clearance_runtime::watch`), the per-prefix leftovers (`clearance_runtime::leftovers`).

use std::path::Path as StdPath;

use anyhow::{anyhow, Result};
use iceoryx2::config::Config;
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

/// A node of the pipeline (clearance-runtime's `create_node`).
pub fn create_node(name: &str, cfg: &Config) -> Result<Node<ipc::Service>> {
    Ok(clearance_runtime::create_node::<ipc::Service>(name, cfg)?)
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
    let subscriber = clearance_runtime::ipc::pubsub::<ipc::Service, T>(node, name)?
        .subscriber_builder()
        .buffer_size(clearance_runtime::ipc::SUBSCRIBER_BUFFER)
        .create()
        .map_err(|e| anyhow!("cannot subscribe to {name}: {e:?}"))?;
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
