//! The pipeline's topics, each tied to the one payload type it carries: the registry the stages,
//! the supervisor (its config check and its watchers), the recorder and the view share instead
//! of names typed in several places. A topic a later stage adds is one variant here, its name,
//! its payload, and its `Payload` impl.

use crate::{
    AlarmPause, Alert, AlertState, ArmGeometry, ArmState, Clearance, Health, NeuralClearance,
    Stage, Stamps,
};
use iceoryx2::prelude::ZeroCopySend;
use std::fmt::Debug;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    ArmState,
    ArmGeometry,
    Clearance,
    NeuralClearance,
    Alert,
    /// Published by the supervisor only.
    Health,
    /// The operator's audio pause request: an operator control ([`CONTROLS`]), published by the
    /// view (the page's button) and by `clearance-alert --pause`, read by the alert.
    AlarmPause,
}

impl Topic {
    pub const ALL: [Topic; 7] = [
        Topic::ArmState,
        Topic::ArmGeometry,
        Topic::Clearance,
        Topic::NeuralClearance,
        Topic::Alert,
        Topic::Health,
        Topic::AlarmPause,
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
            Topic::AlarmPause => "clearance/alarm_pause",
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
            Topic::AlarmPause => "AlarmPause",
        }
    }

    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }

    pub fn names() -> [&'static str; 7] {
        Topic::ALL.map(Topic::name)
    }

    /// An operator control ([`CONTROLS`]), not data: no deadline, never a stage's input.
    pub fn is_control(self) -> bool {
        CONTROLS.iter().any(|c| c.topic == self)
    }
}

impl std::fmt::Display for Topic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What every part of the pipeline needs to know about a payload: the one topic it travels on,
/// its sequence number, acquisition time and stamps, and its reason bits. The runtime's roles
/// (seq gaps, stamps, validity), the supervisor's watchers and the recorder use this trait alone.
pub trait Payload: Debug + ZeroCopySend + Copy + 'static {
    const TOPIC: Topic;
    /// The stage whose publish stamp dates it; None for Health (the supervisor's, dated by its
    /// `t_acquired_ns`).
    const PUBLISHER: Option<Stage>;
    fn seq(&self) -> u64;
    fn t_acquired_ns(&self) -> u64;
    fn stamps(&self) -> &Stamps;
    fn stamps_mut(&mut self) -> &mut Stamps;
    /// Its reason bits: why it is not valid (the alert's: why its state); 0 for Health.
    fn reason(&self) -> u32;
    /// The reason bits to add to; None for Health, which has none.
    fn reason_mut(&mut self) -> Option<&mut u32>;
    /// The publish time of the stage that published it (Health: its `t_acquired_ns`).
    fn publish_ns(&self) -> u64 {
        match Self::PUBLISHER {
            Some(stage) => self.stamps().get(stage),
            None => self.t_acquired_ns(),
        }
    }
    /// The source's late ticks so far (ArmState only).
    fn late_ticks(&self) -> Option<u32> {
        None
    }
    /// The source's permanent errors, `arm_state::source_error` bits (ArmState only).
    fn source_errors(&self) -> Option<u32> {
        None
    }
    /// The alert state (Alert only).
    fn alert_state(&self) -> Option<AlertState> {
        None
    }
}

/// The accessors of a payload with the common fields `seq`, `t_acquired_ns`, `stamps`, `reason`.
macro_rules! common_fields {
    () => {
        fn seq(&self) -> u64 {
            self.seq
        }
        fn t_acquired_ns(&self) -> u64 {
            self.t_acquired_ns
        }
        fn stamps(&self) -> &Stamps {
            &self.stamps
        }
        fn stamps_mut(&mut self) -> &mut Stamps {
            &mut self.stamps
        }
        fn reason(&self) -> u32 {
            self.reason
        }
        fn reason_mut(&mut self) -> Option<&mut u32> {
            Some(&mut self.reason)
        }
    };
}

impl Payload for ArmState {
    const TOPIC: Topic = Topic::ArmState;
    const PUBLISHER: Option<Stage> = Some(Stage::Acquire);
    common_fields!();
    fn late_ticks(&self) -> Option<u32> {
        Some(self.late_ticks)
    }
    fn source_errors(&self) -> Option<u32> {
        Some(self.source_errors)
    }
}
impl Payload for ArmGeometry {
    const TOPIC: Topic = Topic::ArmGeometry;
    const PUBLISHER: Option<Stage> = Some(Stage::Fk);
    common_fields!();
}
impl Payload for Clearance {
    const TOPIC: Topic = Topic::Clearance;
    const PUBLISHER: Option<Stage> = Some(Stage::Distance);
    common_fields!();
}
impl Payload for NeuralClearance {
    const TOPIC: Topic = Topic::NeuralClearance;
    const PUBLISHER: Option<Stage> = Some(Stage::Infer);
    common_fields!();
}
impl Payload for Alert {
    const TOPIC: Topic = Topic::Alert;
    const PUBLISHER: Option<Stage> = Some(Stage::Alert);
    common_fields!();
    fn alert_state(&self) -> Option<AlertState> {
        Some(self.state())
    }
}
impl Payload for Health {
    const TOPIC: Topic = Topic::Health;
    const PUBLISHER: Option<Stage> = None;
    fn seq(&self) -> u64 {
        self.seq
    }
    fn t_acquired_ns(&self) -> u64 {
        self.t_acquired_ns
    }
    fn stamps(&self) -> &Stamps {
        &self.stamps
    }
    fn stamps_mut(&mut self) -> &mut Stamps {
        &mut self.stamps
    }
    fn reason(&self) -> u32 {
        0
    }
    fn reason_mut(&mut self) -> Option<&mut u32> {
        None
    }
}

impl Payload for AlarmPause {
    const TOPIC: Topic = Topic::AlarmPause;
    const PUBLISHER: Option<Stage> = None;
    common_fields!();
}

// The graph of the pipeline, declared once: what every kind of stage reads and publishes. The
// stages open these topics (the stage loop's `INPUT` / `OUTPUT` are taken from here) and the
// supervisor derives the graph of a pipeline file from the binaries of its enabled stages: the
// file names no topic.

/// The ports of one kind of stage (or of a process the supervisor starts beside the pipeline,
/// such as a hardware simulator: no ports). Health, the supervisor's own topic, is read by every
/// stage that watches its upstream and by the observers; it is no stage's port.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ports {
    /// The kind: its table and its binary (`fk`: `[fk]`, `clearance-fk`).
    pub stage: &'static str,
    /// Read always: an enabled stage must publish each one.
    pub inputs: &'static [Topic],
    /// Read where the run has them: where an enabled stage publishes it (what an observer shows
    /// or records), and for the alert's neural estimate only with `[alert] use_neural`.
    pub optional_inputs: &'static [Topic],
    pub publishes: Option<Topic>,
}

impl Ports {
    /// The one input of a stage with one (fk, distance, infer).
    pub const fn input(&self) -> Topic {
        match self.inputs {
            [t] => *t,
            _ => panic!("not a stage with one input"),
        }
    }

    /// The topic it publishes, for a stage that publishes one.
    pub const fn output(&self) -> Topic {
        match self.publishes {
            Some(t) => t,
            None => panic!("not a stage with an output"),
        }
    }
}

pub const ACQUIRE: Ports = Ports {
    stage: "acquire",
    inputs: &[],
    optional_inputs: &[],
    publishes: Some(Topic::ArmState),
};
pub const FK: Ports = Ports {
    stage: "fk",
    inputs: &[Topic::ArmState],
    optional_inputs: &[],
    publishes: Some(Topic::ArmGeometry),
};
pub const DISTANCE: Ports = Ports {
    stage: "distance",
    inputs: &[Topic::ArmGeometry],
    optional_inputs: &[],
    publishes: Some(Topic::Clearance),
};
pub const INFER: Ports = Ports {
    stage: "infer",
    inputs: &[Topic::ArmState],
    optional_inputs: &[],
    publishes: Some(Topic::NeuralClearance),
};
pub const ALERT: Ports = Ports {
    stage: "alert",
    inputs: &[Topic::Clearance],
    optional_inputs: &[Topic::NeuralClearance],
    publishes: Some(Topic::Alert),
};
/// The recorder records every pipeline topic the run has (its RecordStatus is no pipeline
/// topic: the supervisor reads it apart).
pub const RECORD: Ports = Ports {
    stage: "record",
    inputs: &[],
    optional_inputs: &[
        Topic::ArmState,
        Topic::ArmGeometry,
        Topic::Clearance,
        Topic::NeuralClearance,
        Topic::Alert,
    ],
    publishes: None,
};
/// The operator page shows the arms, the distances, the neural estimate and the decision.
pub const VIEW: Ports = Ports {
    stage: "view",
    inputs: &[],
    optional_inputs: &[
        Topic::ArmGeometry,
        Topic::Clearance,
        Topic::NeuralClearance,
        Topic::Alert,
    ],
    publishes: None,
};
/// The ROS 2 observer (services/ros2, docs/ros2.md): the decision into ROS 2, with the closest
/// links and the arms' capsules where the run has them; publishes nothing of the pipeline's.
pub const ROS2: Ports = Ports {
    stage: "ros2",
    inputs: &[Topic::Alert],
    optional_inputs: &[Topic::Clearance, Topic::ArmGeometry],
    publishes: None,
};
/// The simulated Gen3 arm (TCP/UDP on loopback, no iceoryx2 topic).
pub const SIM_GEN3: Ports = Ports {
    stage: "sim-gen3",
    inputs: &[],
    optional_inputs: &[],
    publishes: None,
};
/// The simulated NDI tracker (TCP on loopback, no iceoryx2 topic).
pub const SIM_NDI: Ports = Ports {
    stage: "sim-ndi",
    inputs: &[],
    optional_inputs: &[],
    publishes: None,
};

/// Every kind of stage the supervisor may start.
pub const PORTS: &[Ports] = &[
    ACQUIRE, FK, DISTANCE, INFER, ALERT, RECORD, VIEW, ROS2, SIM_GEN3, SIM_NDI,
];

/// An operator control: a topic an observer (or a short-lived tool) publishes for a stage of the
/// safety path to act on. Not data: no deadline is watched on it, it is no stage's input (its
/// publisher being down never closes the reader's input nor excuses its silence), and the
/// reader never lets it change a decision. The supervisor allows exactly these observer ->
/// pipeline edges and refuses every other.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Control {
    pub topic: Topic,
    /// The kind of stage (an observer) that publishes it.
    pub publisher: &'static str,
    /// The kind of stage that reads it.
    pub reader: &'static str,
}

/// The operator controls: the page's audio pause, from the view to the alert (it silences the
/// sound for at most 5 minutes; the decision, the Alert topic and the event log's states stay
/// the same). `clearance-alert --pause` publishes it too, from outside the supervised graph.
pub const CONTROLS: &[Control] = &[Control {
    topic: Topic::AlarmPause,
    publisher: "view",
    reader: "alert",
}];

/// The ports of the stage kind `stage` (`fk`).
pub fn ports(stage: &str) -> Option<&'static Ports> {
    PORTS.iter().find(|p| p.stage == stage)
}

/// The ports of a binary of the pipeline (`clearance-fk`, or a path to it); None for any other.
pub fn ports_of_binary(binary: &str) -> Option<&'static Ports> {
    let file = std::path::Path::new(binary).file_name()?.to_str()?;
    ports(file.strip_prefix("clearance-")?)
}

/// The names of the stage kinds, for messages.
pub fn kinds() -> Vec<&'static str> {
    PORTS.iter().map(|p| p.stage).collect()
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
        assert!(Topic::AlarmPause.is_control() && !Topic::Alert.is_control());
        // A control is read by a stage of the registry and is none of its data inputs.
        for c in CONTROLS {
            let reader = ports(c.reader).expect("a pipeline stage reads it");
            assert!(
                !reader.inputs.contains(&c.topic) && !reader.optional_inputs.contains(&c.topic)
            );
        }
    }

    #[test]
    fn a_payload_is_dated_by_its_publishers_stamp() {
        let mut c = Clearance::invalid(7, 100, Stamps::default(), 0);
        c.stamps.distance_ns = 300;
        assert_eq!((c.seq(), c.t_acquired_ns(), c.publish_ns()), (7, 100, 300));
        *c.reason_mut().unwrap() |= 4;
        assert_ne!(c.reason() & 4, 0);
        let mut h = Health::EMPTY;
        h.t_acquired_ns = 50;
        assert_eq!(h.publish_ns(), 50);
        assert!(h.reason_mut().is_none());
    }

    #[test]
    fn the_registry_knows_each_binary_once_and_no_stage_publishes_health() {
        let mut kinds = kinds();
        kinds.sort();
        kinds.dedup();
        assert_eq!(kinds.len(), PORTS.len());
        assert_eq!(ports_of_binary("/x/target/release/clearance-fk"), Some(&FK));
        assert_eq!(ports_of_binary("clearance-sim-ndi"), Some(&SIM_NDI));
        assert_eq!(ports_of_binary("clearance-supervisor"), None);
        assert_eq!(ports_of_binary("/tmp/mock-publisher"), None);
        for p in PORTS {
            assert_ne!(p.publishes, Some(Topic::Health), "{}", p.stage);
            assert!(!p.inputs.contains(&Topic::Health), "{}", p.stage);
        }
        assert_eq!(FK.input(), Topic::ArmState);
        assert_eq!(DISTANCE.output(), Topic::Clearance);
    }
}
