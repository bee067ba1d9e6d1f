//! The pipeline's topics, each tied to the one payload type it carries: the registry the stages,
//! the supervisor (its config check and its watchers), the recorder and the view share instead
//! of names typed in several places. A topic a later stage adds is one variant here, its name,
//! its payload, and its `Payload` impl.

use crate::{Alert, ArmGeometry, ArmState, Clearance, Health, NeuralClearance};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    ArmState,
    ArmGeometry,
    Clearance,
    NeuralClearance,
    Alert,
    /// Published by the supervisor only.
    Health,
}

impl Topic {
    pub const ALL: [Topic; 6] = [
        Topic::ArmState,
        Topic::ArmGeometry,
        Topic::Clearance,
        Topic::NeuralClearance,
        Topic::Alert,
        Topic::Health,
    ];

    /// The iceoryx2 service name (its event service has the same name).
    pub const fn name(self) -> &'static str {
        match self {
            Topic::ArmState => "clearance/arm_state",
            Topic::ArmGeometry => "clearance/arm_geometry",
            Topic::Clearance => "clearance/clearance",
            Topic::NeuralClearance => "clearance/neural_clearance",
            Topic::Alert => "clearance/alert",
            Topic::Health => "clearance/health",
        }
    }

    /// The name of the payload type it carries.
    pub const fn payload(self) -> &'static str {
        match self {
            Topic::ArmState => "ArmState",
            Topic::ArmGeometry => "ArmGeometry",
            Topic::Clearance => "Clearance",
            Topic::NeuralClearance => "NeuralClearance",
            Topic::Alert => "Alert",
            Topic::Health => "Health",
        }
    }

    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }

    pub fn names() -> [&'static str; 6] {
        Topic::ALL.map(Topic::name)
    }
}

impl std::fmt::Display for Topic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A payload type and the one topic it travels on.
pub trait Payload {
    const TOPIC: Topic;
}

impl Payload for ArmState {
    const TOPIC: Topic = Topic::ArmState;
}
impl Payload for ArmGeometry {
    const TOPIC: Topic = Topic::ArmGeometry;
}
impl Payload for Clearance {
    const TOPIC: Topic = Topic::Clearance;
}
impl Payload for NeuralClearance {
    const TOPIC: Topic = Topic::NeuralClearance;
}
impl Payload for Alert {
    const TOPIC: Topic = Topic::Alert;
}
impl Payload for Health {
    const TOPIC: Topic = Topic::Health;
}

/// The topics a pipeline stage binary reads and publishes: the supervisor checks each
/// `[[supervisor.stages]]` entry of these binaries against it (and the e2e tests check it against
/// the stages' own `Stage` constants).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ports {
    /// The stage's table and binary (`fk`: `[fk]`, `clearance-fk`).
    pub stage: &'static str,
    /// Read always.
    pub inputs: &'static [Topic],
    /// Read when configured so (the alert's neural estimate: `[alert] use_neural`).
    pub optional_inputs: &'static [Topic],
    pub publishes: Option<Topic>,
}

pub const PORTS: &[Ports] = &[
    Ports {
        stage: "acquire",
        inputs: &[],
        optional_inputs: &[],
        publishes: Some(Topic::ArmState),
    },
    Ports {
        stage: "fk",
        inputs: &[Topic::ArmState],
        optional_inputs: &[],
        publishes: Some(Topic::ArmGeometry),
    },
    Ports {
        stage: "distance",
        inputs: &[Topic::ArmGeometry],
        optional_inputs: &[],
        publishes: Some(Topic::Clearance),
    },
    Ports {
        stage: "infer",
        inputs: &[Topic::ArmState],
        optional_inputs: &[],
        publishes: Some(Topic::NeuralClearance),
    },
    Ports {
        stage: "alert",
        inputs: &[Topic::Clearance],
        optional_inputs: &[Topic::NeuralClearance],
        publishes: Some(Topic::Alert),
    },
];

/// The ports of stage `stage` (its table's name), if it is one of the pipeline's own.
pub fn ports(stage: &str) -> Option<&'static Ports> {
    PORTS.iter().find(|p| p.stage == stage)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_round_trip() {
        for t in Topic::ALL {
            assert_eq!(Topic::from_name(t.name()), Some(t));
        }
        let mut names = Topic::names().to_vec();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), Topic::ALL.len());
        assert_eq!(Topic::from_name("clearance/alrt"), None);
        assert_eq!(<ArmState as Payload>::TOPIC.payload(), "ArmState");
    }
}
