//! The view's read side of the pipeline: one polled input per topic, no listener
//! ([`clearance_runtime::SinkInput::polled`]), read once per display period (the view is a sink
//! of the runtime whose tick is the frame period).
//!
//! Why no listener: a publisher notifies every listener of its event service after each send
//! (a system call per listener, on the stage's own time). Subscribers without listeners cost a
//! publisher only the delivery of the sample's offset into one more queue; with safe overflow
//! a full queue drops its oldest sample and never blocks the publisher. Between two polls a
//! queue holds 64 samples (64 ms at 1 kHz); the view only needs the latest, so what overflows
//! is what it would have dropped anyway.

use clearance_messages::{
    monotonic_ns, services, AlarmAudio, Alert, ArmGeometry, Clearance, Health, NeuralClearance,
};
use clearance_runtime::{Inputs, PolledInput, SinkInput};
use iceoryx2::prelude::*;

use crate::model::Model;

type Sub<T> = SinkInput<ipc::Service, T>;

pub struct Feed {
    alert: Sub<Alert>,
    clearance: Sub<Clearance>,
    neural: Sub<NeuralClearance>,
    geometry: Sub<ArmGeometry>,
    health: Sub<Health>,
    /// The alert stage's sound (the audio pause's countdown): not a pipeline topic.
    audio: PolledInput<ipc::Service, AlarmAudio>,
}

impl Feed {
    pub fn open(node: &Node<ipc::Service>) -> anyhow::Result<Self> {
        Ok(Feed {
            alert: Sub::polled(node)?.latest_only(),
            clearance: Sub::polled(node)?.latest_only(),
            neural: Sub::polled(node)?.latest_only(),
            geometry: Sub::polled(node)?.latest_only(),
            health: Sub::polled(node)?.latest_only(),
            audio: PolledInput::open(node, services::ALARM_AUDIO)?,
        })
    }

    /// Its inputs, for the sink's loop (counted and logged there).
    pub fn inputs(&self) -> Inputs<'_, ipc::Service> {
        Inputs::new()
            .with(&self.alert)
            .with(&self.clearance)
            .with(&self.neural)
            .with(&self.geometry)
            .with(&self.health)
    }

    /// Take everything pending into `model`; the number of samples taken.
    pub fn poll(&self, model: &mut Model) -> anyhow::Result<usize> {
        let now = monotonic_ns();
        let mut n = self.health.receive_pending(|h| model.on_health(h, now))?;
        n += self.geometry.receive_pending(|g| model.on_geometry(g))?;
        n += self.clearance.receive_pending(|c| model.on_clearance(c))?;
        n += self.neural.receive_pending(|x| model.on_neural(x, now))?;
        n += self.audio.receive_pending(|a| model.on_audio(a, now))?;
        // Alert last: its receive time is what the staleness is measured from.
        let now = monotonic_ns();
        n += self.alert.receive_pending(|a| model.on_alert(a, now))?;
        Ok(n)
    }
}
