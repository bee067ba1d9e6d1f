//! Nodes and paired ports. Every pub-sub service has an event service of the same name; the
//! [`Output`] notifies it after each send and the [`Input`]'s listener wakes the WaitSet.
//! All services are opened with the QoS below (`open_or_create`), so any process may come first.

use crate::error::{iox, iox_at};
use crate::Result;
use iceoryx2::config::Config;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::Service as IoxService;
use std::fmt::Debug;

/// Subscriber buffer: 64 samples, 64 ms at 1 kHz, so a briefly descheduled consumer loses none.
pub const SUBSCRIBER_BUFFER: usize = 64;
pub const MAX_PUBLISHERS: usize = 4;
pub const MAX_SUBSCRIBERS: usize = 8;
pub const MAX_NOTIFIERS: usize = 8;
pub const MAX_LISTENERS: usize = 8;
pub const MAX_NODES: usize = 16;

/// A node named `name` with iceoryx2's signal handling disabled (we own the signals). When the
/// process exits, the last process of the prefix removes what iceoryx2 leaves of it
/// ([`crate::leftovers`]). The process's first node applies its real-time settings
/// ([`crate::realtime::init`]: `CLEARANCE_REALTIME`, set by the supervisor), so that every
/// stage honours them.
pub fn create_node<S: IoxService>(name: &str, cfg: &Config) -> Result<Node<S>> {
    crate::realtime::init(name);
    let node_name = NodeName::new(name).map_err(iox(format!("node name {name:?}")))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(iox(format!("create node {name:?}")))?;
    crate::leftovers::remove_at_exit::<S>(cfg);
    Ok(node)
}

/// A node under the pipeline's isolation (from `config` and the environment) for a process that
/// only has to be seen alive by the supervisor, such as a hardware simulator started as a stage.
/// Named `<role>-<pid>`; keep it for the life of the process.
pub fn register_presence(config: &std::path::Path, role: &str) -> Result<Node<ipc::Service>> {
    let isolation = crate::config::Isolation::load(config)?;
    create_node::<ipc::Service>(
        &format!("{role}-{}", std::process::id()),
        &isolation.iox_config()?,
    )
}

fn service_name(name: &str) -> Result<ServiceName> {
    ServiceName::new(name).map_err(iox(format!("service name {name:?}")))
}

/// Open (or create) the pub-sub service `name` for `T` with the pipeline's QoS.
pub fn pubsub<S: IoxService, T: Debug + ZeroCopySend + 'static>(
    node: &Node<S>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, ()>> {
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .history_size(0)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(iox(format!("open pub-sub service {name:?}")))
}

/// Open (or create) the event service `name` with the pipeline's QoS.
pub fn event<S: IoxService>(
    node: &Node<S>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<S>> {
    node.service_builder(&service_name(name)?)
        .event()
        .max_notifiers(MAX_NOTIFIERS)
        .max_listeners(MAX_LISTENERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(iox(format!("open event service {name:?}")))
}

/// A publisher paired with a notifier on the service of the same name.
pub struct Output<S: IoxService, T: Debug + ZeroCopySend + 'static> {
    name: String,
    service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, ()>,
    publisher: Publisher<S, T, ()>,
    notifier: Notifier<S>,
}

impl<S: IoxService, T: Debug + ZeroCopySend + Copy + 'static> Output<S, T> {
    pub fn open(node: &Node<S>, name: &str) -> Result<Self> {
        let service = pubsub::<S, T>(node, name)?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(iox(format!("create publisher on {name:?}")))?;
        let notifier = event(node, name)?
            .notifier_builder()
            .create()
            .map_err(iox(format!("create notifier on {name:?}")))?;
        Ok(Output {
            name: name.to_owned(),
            service,
            publisher,
            notifier,
        })
    }

    /// Send `value` and wake the listeners. No allocation.
    pub fn publish(&self, value: T) -> Result<()> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(iox_at("loan on", &self.name))?;
        sample
            .write_payload(value)
            .send()
            .map_err(iox_at("send on", &self.name))?;
        self.notifier
            .notify()
            .map_err(iox_at("notify on", &self.name))?;
        Ok(())
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of subscribers currently connected to the service.
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Wait (sleeping 1 ms steps) until at least `n` subscribers exist or `timeout` passes;
    /// returns whether they do. For start-up ordering in tests and `wait_for_subscribers`.
    pub fn wait_for_subscribers(&self, n: usize, timeout: std::time::Duration) -> bool {
        let end = std::time::Instant::now() + timeout;
        while self.subscribers() < n {
            if std::time::Instant::now() >= end {
                return false;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        true
    }
}

/// A subscriber without a listener: read when another input wakes the stage, never a wake-up of
/// its own. For an input that must not preempt the stage's main one: the alert stage reads the
/// neural estimate this way, so that its arrival never interrupts the analytical path
/// (docs/pipeline.md, "The neural path").
pub struct PolledInput<S: IoxService, T: Debug + ZeroCopySend + 'static> {
    name: String,
    service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, ()>,
    subscriber: Subscriber<S, T, ()>,
}

impl<S: IoxService, T: Debug + ZeroCopySend + Copy + 'static> PolledInput<S, T> {
    pub fn open(node: &Node<S>, name: &str) -> Result<Self> {
        let service = pubsub::<S, T>(node, name)?;
        let subscriber = service
            .subscriber_builder()
            .create()
            .map_err(iox(format!("create subscriber on {name:?}")))?;
        Ok(PolledInput {
            name: name.to_owned(),
            service,
            subscriber,
        })
    }

    /// Number of publishers currently connected to the service.
    pub fn publishers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    /// Hand the samples already received to `f` in order (no system call).
    pub fn receive_pending(&self, mut f: impl FnMut(&T)) -> Result<usize> {
        let mut n = 0;
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(iox_at("receive on", &self.name))?
        {
            f(&sample);
            n += 1;
        }
        Ok(n)
    }

    /// [`Self::receive_pending`] with a fallible `f`: stops at its first error.
    pub fn try_receive_pending<E: From<crate::RuntimeError>>(
        &self,
        mut f: impl FnMut(&T) -> std::result::Result<(), E>,
    ) -> std::result::Result<usize, E> {
        let mut n = 0;
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(iox_at("receive on", &self.name))?
        {
            f(&sample)?;
            n += 1;
        }
        Ok(n)
    }

    /// The next sample already received, if any.
    fn receive_one(&self) -> Result<Option<T>> {
        receive_copy(&self.subscriber, &self.name)
    }

    pub fn name(&self) -> &str {
        &self.name
    }
}

/// The next sample `subscriber` (of service `name`) has received, copied out, if any (no
/// system call).
pub(crate) fn receive_copy<S: IoxService, T: Debug + ZeroCopySend + Copy + 'static>(
    subscriber: &Subscriber<S, T, ()>,
    name: &str,
) -> Result<Option<T>> {
    Ok(subscriber
        .receive()
        .map_err(iox_at("receive on", name))?
        .map(|s| *s))
}

/// A subscriber paired with a listener on the service of the same name.
pub struct Input<S: IoxService, T: Debug + ZeroCopySend + 'static> {
    polled: PolledInput<S, T>,
    listener: Listener<S>,
}

impl<S: IoxService, T: Debug + ZeroCopySend + Copy + 'static> Input<S, T> {
    pub fn open(node: &Node<S>, name: &str) -> Result<Self> {
        // Listener first: once the subscriber is visible (wait_for_subscribers), the
        // publisher's notifications reach us.
        let listener = event(node, name)?
            .listener_builder()
            .create()
            .map_err(iox(format!("create listener on {name:?}")))?;
        Ok(Input {
            polled: PolledInput::open(node, name)?,
            listener,
        })
    }

    /// Number of publishers currently connected to the service: 0 once the upstream process
    /// has stopped (its ports are gone), which tells a clean stop from a silent publisher.
    pub fn publishers(&self) -> usize {
        self.polled.publishers()
    }

    /// The listener, to attach to a WaitSet.
    pub fn listener(&self) -> &Listener<S> {
        &self.listener
    }

    /// Hand every received sample to `f` in order and consume the pending notifications.
    /// Always call this when the listener fired, or the WaitSet wakes again at once.
    ///
    /// Samples first: consuming the notifications is a system call, and it need not delay the
    /// sample. Every notification consumed was sent after its sample, so the second pass takes
    /// each sample whose notification the first pass had not yet seen.
    pub fn drain(&self, mut f: impl FnMut(&T)) -> Result<usize> {
        let mut n = self.receive_pending(&mut f)?;
        self.listener
            .try_wait(|_| {})
            .map_err(iox_at("listener on", self.name()))?;
        n += self.receive_pending(&mut f)?;
        Ok(n)
    }

    /// Hand the samples already received to `f` in order without consuming the listener's
    /// notifications (no system call): for a second input read on another input's wake-up. The
    /// notifications stay pending, so the WaitSet wakes for this input again and [`Self::drain`]
    /// consumes them then.
    pub fn receive_pending(&self, f: impl FnMut(&T)) -> Result<usize> {
        self.polled.receive_pending(f)
    }

    /// Wait up to `timeout` for the next sample (tests and tools; stages use the WaitSet loop).
    pub fn recv_timeout(&self, timeout: std::time::Duration) -> Result<Option<T>> {
        let end = std::time::Instant::now() + timeout;
        loop {
            if let Some(s) = self.polled.receive_one()? {
                return Ok(Some(s));
            }
            let now = std::time::Instant::now();
            if now >= end {
                return Ok(None);
            }
            self.listener
                .timed_wait(|_| {}, end - now)
                .map_err(iox_at("listener on", self.name()))?;
        }
    }

    pub fn name(&self) -> &str {
        self.polled.name()
    }
}
