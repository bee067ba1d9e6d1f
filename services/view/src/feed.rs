//! The view's read side of the pipeline: one subscriber per topic and no listener, polled once
//! per display period.
//!
//! Why no listener: a publisher notifies every listener of its event service after each send
//! (a system call per listener, on the stage's own time). Subscribers without listeners cost a
//! publisher only the delivery of the sample's offset into one more queue; with safe overflow
//! a full queue drops its oldest sample and never blocks the publisher. Between two polls a
//! queue holds 64 samples (64 ms at 1 kHz); the view only needs the latest, so what overflows
//! is what it would have dropped anyway.

use clearance_messages::{
    monotonic_ns, services, Alert, ArmGeometry, Clearance, Health, NeuralClearance,
};
use clearance_runtime::ipc::pubsub;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::fmt::Debug;

use crate::model::Model;

type Sub<T> = Subscriber<ipc::Service, T, ()>;

pub struct Feed {
    alert: Sub<Alert>,
    clearance: Sub<Clearance>,
    neural: Sub<NeuralClearance>,
    geometry: Sub<ArmGeometry>,
    health: Sub<Health>,
}

fn subscribe<T: Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
) -> anyhow::Result<Sub<T>> {
    pubsub::<ipc::Service, T>(node, name)?
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("create subscriber on {name:?}: {e:?}"))
}

/// Hand every pending sample of `sub` to `f`; the number taken.
fn drain<T: Debug + ZeroCopySend + Copy + 'static>(
    sub: &Sub<T>,
    mut f: impl FnMut(&T),
) -> anyhow::Result<usize> {
    let mut n = 0;
    while let Some(s) = sub
        .receive()
        .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
    {
        f(&s);
        n += 1;
    }
    Ok(n)
}

impl Feed {
    pub fn open(node: &Node<ipc::Service>) -> anyhow::Result<Self> {
        Ok(Feed {
            alert: subscribe(node, services::ALERT)?,
            clearance: subscribe(node, services::CLEARANCE)?,
            neural: subscribe(node, services::NEURAL_CLEARANCE)?,
            geometry: subscribe(node, services::ARM_GEOMETRY)?,
            health: subscribe(node, services::HEALTH)?,
        })
    }

    /// Take everything pending into `model`; the number of samples taken.
    pub fn poll(&self, model: &mut Model) -> anyhow::Result<usize> {
        let now = monotonic_ns();
        let mut n = drain(&self.health, |h| model.on_health(h, now))?;
        n += drain(&self.geometry, |g| model.on_geometry(g))?;
        n += drain(&self.clearance, |c| model.on_clearance(c))?;
        n += drain(&self.neural, |x| model.on_neural(x, now))?;
        // Alert last: its receive time is what the staleness is measured from.
        let now = monotonic_ns();
        n += drain(&self.alert, |a| model.on_alert(a, now))?;
        Ok(n)
    }
}
