//! The recorded topics, in one place: a topic a later stage adds is one `Recorded` impl (its
//! service, schema, publish stamp and JSON form) and one name in the `topics!` list below.

use crate::json;
use clearance_messages::{
    services, AlarmPause, Alert, ArmGeometry, ArmState, Clearance, Health, NeuralClearance, Payload,
};
use iceoryx2::prelude::*;
use std::fmt::Debug;

/// A payload the recorder writes to its own MCAP channel.
/// What recording needs of a payload beyond [`Payload`] (its seq and publish stamp, the MCAP
/// log time, are the payload trait's).
pub trait Recorded: Payload + Debug + ZeroCopySend + Copy + 'static {
    /// The iceoryx2 service, also the MCAP channel's topic.
    const SERVICE: &'static str;
    /// The MCAP schema name.
    const SCHEMA_NAME: &'static str;
    fn schema() -> String;
    fn to_json(&self, out: &mut Vec<u8>);
    fn captured(self) -> Captured;
}

impl Recorded for ArmState {
    const SERVICE: &'static str = services::ARM_STATE;
    const SCHEMA_NAME: &'static str = "clearance.ArmState";
    fn schema() -> String {
        json::arm_state_schema()
    }
    fn to_json(&self, out: &mut Vec<u8>) {
        json::arm_state(self, out)
    }
    fn captured(self) -> Captured {
        Captured::ArmState(self)
    }
}

impl Recorded for ArmGeometry {
    const SERVICE: &'static str = services::ARM_GEOMETRY;
    const SCHEMA_NAME: &'static str = "clearance.ArmGeometry";
    fn schema() -> String {
        json::arm_geometry_schema()
    }
    fn to_json(&self, out: &mut Vec<u8>) {
        json::arm_geometry(self, out)
    }
    fn captured(self) -> Captured {
        Captured::ArmGeometry(self)
    }
}

impl Recorded for Clearance {
    const SERVICE: &'static str = services::CLEARANCE;
    const SCHEMA_NAME: &'static str = "clearance.Clearance";
    fn schema() -> String {
        json::clearance_schema()
    }
    fn to_json(&self, out: &mut Vec<u8>) {
        json::clearance(self, out)
    }
    fn captured(self) -> Captured {
        Captured::Clearance(self)
    }
}

impl Recorded for NeuralClearance {
    const SERVICE: &'static str = services::NEURAL_CLEARANCE;
    const SCHEMA_NAME: &'static str = "clearance.NeuralClearance";
    fn schema() -> String {
        json::neural_schema()
    }
    fn to_json(&self, out: &mut Vec<u8>) {
        json::neural(self, out)
    }
    fn captured(self) -> Captured {
        Captured::NeuralClearance(self)
    }
}

impl Recorded for Alert {
    const SERVICE: &'static str = services::ALERT;
    const SCHEMA_NAME: &'static str = "clearance.Alert";
    fn schema() -> String {
        json::alert_schema()
    }
    fn to_json(&self, out: &mut Vec<u8>) {
        json::alert(self, out)
    }
    fn captured(self) -> Captured {
        Captured::Alert(self)
    }
}

impl Recorded for Health {
    const SERVICE: &'static str = services::HEALTH;
    const SCHEMA_NAME: &'static str = "clearance.Health";
    fn schema() -> String {
        json::health_schema()
    }
    fn to_json(&self, out: &mut Vec<u8>) {
        json::health(self, out)
    }
    fn captured(self) -> Captured {
        // Boxed: about 1 KiB, published at ~10 Hz; keeps every queue slot small.
        Captured::Health(Box::new(self))
    }
}

impl Recorded for AlarmPause {
    const SERVICE: &'static str = services::ALARM_PAUSE;
    const SCHEMA_NAME: &'static str = "clearance.AlarmPause";
    fn schema() -> String {
        json::alarm_pause_schema()
    }
    fn to_json(&self, out: &mut Vec<u8>) {
        json::alarm_pause(self, out)
    }
    fn captured(self) -> Captured {
        Captured::AlarmPause(self)
    }
}

/// What is done per recorded topic's payload type (the recorder opens a subscriber on each).
pub trait TopicVisitor {
    type Error;
    fn visit<T: Recorded>(&mut self, index: usize) -> Result<(), Self::Error>;
}

/// One topic's identity, in channel order.
#[derive(Clone, Debug)]
pub struct TopicInfo {
    pub service: &'static str,
    pub schema_name: &'static str,
    pub schema: String,
}

macro_rules! topics {
    ($($ty:ident),* $(,)?) => {
        /// A received sample on its way to the writer thread.
        // Unboxed on purpose: the queue's slots are allocated once, a Box per sample would
        // allocate on the receive path at 1 kHz per topic (only the rare, large Health is boxed).
        #[allow(clippy::large_enum_variant)]
        #[derive(Debug)]
        pub enum Captured {
            $($ty(topic_payload!($ty)),)*
        }

        impl Captured {
            /// Index of its topic in [`topics`].
            pub fn topic(&self) -> usize {
                let mut i = 0;
                $(
                    if matches!(self, Captured::$ty(_)) { return i; }
                    i += 1;
                )*
                let _ = i;
                unreachable!()
            }

            pub fn seq(&self) -> u64 {
                match self { $(Captured::$ty(s) => s.seq(),)* }
            }

            pub fn publish_ns(&self) -> u64 {
                match self { $(Captured::$ty(s) => s.publish_ns(),)* }
            }

            pub fn to_json(&self, out: &mut Vec<u8>) {
                match self { $(Captured::$ty(s) => s.to_json(out),)* }
            }
        }

        /// Every recorded topic, in channel order.
        pub fn topics() -> Vec<TopicInfo> {
            vec![$(TopicInfo {
                service: <$ty as Recorded>::SERVICE,
                schema_name: <$ty as Recorded>::SCHEMA_NAME,
                schema: <$ty as Recorded>::schema(),
            },)*]
        }

        /// Every recorded topic's payload type with its index in [`topics`], last topic first
        /// (the recorder subscribes in this order: once the ArmState subscriber is visible,
        /// every downstream topic is already subscribed).
        pub fn visit_last_first<V: TopicVisitor>(visitor: &mut V) -> Result<(), V::Error> {
            let names = [$(stringify!($ty)),*];
            for index in (0..names.len()).rev() {
                let mut i = 0usize;
                $(
                    if i == index {
                        visitor.visit::<$ty>(index)?;
                    }
                    i += 1;
                )*
                let _ = i;
            }
            Ok(())
        }
    };
}

macro_rules! topic_payload {
    (Health) => {
        Box<Health>
    };
    ($ty:ident) => {
        $ty
    };
}

topics!(
    ArmState,
    ArmGeometry,
    Clearance,
    NeuralClearance,
    Alert,
    Health,
    AlarmPause
);

/// The derived 3D scene channel (not a pipeline topic).
pub const SCENE_TOPIC: &str = "clearance/scene";

#[cfg(test)]
mod tests {
    /// Every topic of the registry is recorded, in its order: `RecordStatus`'s per-topic
    /// counters are indexed by `Topic::ALL`, the recorder's by this list.
    #[test]
    fn the_recorded_topics_are_the_registry_in_its_order() {
        let ours: Vec<&str> = super::topics().iter().map(|t| t.service).collect();
        assert_eq!(ours, clearance_messages::Topic::names().to_vec());
    }
}
