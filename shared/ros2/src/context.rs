//! A ROS 2 "context" over RustDDS: one DomainParticipant on the domain `ROS_DOMAIN_ID` says,
//! topics under their ROS 2 wire names (`rt/` + the ROS name), and the QoS profiles ROS 2 uses.

use crate::msg::RosMessage;
use rustdds::no_key::{DataReader, DataWriter};
use rustdds::policy::{Durability, History, Reliability};
use rustdds::serialization::{CDRDeserializerAdapter, CDRSerializerAdapter};
use rustdds::{
    DomainParticipant, DomainParticipantBuilder, QosPolicies, QosPolicyBuilder, TopicKind,
};
use thiserror::Error;

pub type Reader<M> = DataReader<M, CDRDeserializerAdapter<M>>;
pub type Writer<M> = DataWriter<M, CDRSerializerAdapter<M>>;

#[derive(Debug, Error)]
pub enum Ros2Error {
    #[error("ROS_DOMAIN_ID={0:?}: not a domain id (an integer 0..=232)")]
    DomainId(String),
    #[error("ROS 2 topic {topic:?}: {what}: {detail}")]
    Dds {
        topic: String,
        what: &'static str,
        detail: String,
    },
    #[error("ROS 2 topic name {0:?}: must start with '/' and contain no spaces")]
    TopicName(String),
    #[error("[ros2_source.tracker] {0}")]
    Tracker(String),
}

/// The domain of `ROS_DOMAIN_ID` (unset or empty: 0, as in ROS 2).
pub fn domain_id_from_env() -> Result<u16, Ros2Error> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(v) if v.trim().is_empty() => Ok(0),
        Ok(v) => v
            .trim()
            .parse::<u16>()
            .ok()
            .filter(|d| *d <= 232)
            .ok_or(Ros2Error::DomainId(v)),
    }
}

/// The DDS topic of a ROS 2 topic: `/joint_states` is `rt/joint_states`.
pub fn dds_topic_name(ros_name: &str) -> Result<String, Ros2Error> {
    match ros_name.strip_prefix('/') {
        Some(rest) if !rest.is_empty() && !rest.contains(char::is_whitespace) => {
            Ok(format!("rt/{rest}"))
        }
        _ => Err(Ros2Error::TopicName(ros_name.to_owned())),
    }
}

/// The QoS a topic is read or written with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Qos {
    /// ROS 2's default profile (what ros2_kortex's controllers publish with): reliable,
    /// volatile, keep last `depth`.
    Reliable { depth: i32 },
    /// The sensor-data profile: best effort, volatile, keep last `depth`. A reliable publisher
    /// also serves a best-effort reader.
    BestEffort { depth: i32 },
    /// `/tf_static`: reliable, transient local, keep last 1 (late joiners get the tree).
    Latched,
}

impl Qos {
    pub fn policies(self) -> QosPolicies {
        let reliable = Reliability::Reliable {
            max_blocking_time: rustdds::Duration::from_millis(100),
        };
        let b = QosPolicyBuilder::new();
        match self {
            Qos::Reliable { depth } => b
                .reliability(reliable)
                .durability(Durability::Volatile)
                .history(History::KeepLast { depth }),
            Qos::BestEffort { depth } => b
                .reliability(Reliability::BestEffort)
                .durability(Durability::Volatile)
                .history(History::KeepLast { depth }),
            Qos::Latched => b
                .reliability(reliable)
                .durability(Durability::TransientLocal)
                .history(History::KeepLast { depth: 1 }),
        }
        .build()
    }
}

/// One participant; readers and writers of ROS 2 topics on it.
pub struct Context {
    participant: DomainParticipant,
}

impl Context {
    /// On the domain of `ROS_DOMAIN_ID`.
    pub fn from_env() -> Result<Self, Ros2Error> {
        Self::new(domain_id_from_env()?)
    }

    pub fn new(domain_id: u16) -> Result<Self, Ros2Error> {
        let participant = DomainParticipantBuilder::new(domain_id)
            .build()
            .map_err(|e| Ros2Error::Dds {
                topic: String::new(),
                what: "create the DDS participant",
                detail: format!("{e:?}"),
            })?;
        Ok(Context { participant })
    }

    pub fn domain_id(&self) -> u16 {
        self.participant.domain_id()
    }

    fn topic<M: RosMessage>(
        &self,
        ros_name: &str,
        qos: &QosPolicies,
    ) -> Result<rustdds::Topic, Ros2Error> {
        let name = dds_topic_name(ros_name)?;
        self.participant
            .create_topic(name, M::TYPE_NAME.to_owned(), qos, TopicKind::NoKey)
            .map_err(|e| dds_error(ros_name, "create topic", e))
    }

    pub fn reader<M: RosMessage>(&self, ros_name: &str, qos: Qos) -> Result<Reader<M>, Ros2Error> {
        let qos = qos.policies();
        let topic = self.topic::<M>(ros_name, &qos)?;
        let sub = self
            .participant
            .create_subscriber(&qos)
            .map_err(|e| dds_error(ros_name, "create subscriber", e))?;
        sub.create_datareader_no_key_cdr::<M>(&topic, Some(qos))
            .map_err(|e| dds_error(ros_name, "create reader", e))
    }

    pub fn writer<M: RosMessage>(&self, ros_name: &str, qos: Qos) -> Result<Writer<M>, Ros2Error> {
        let qos = qos.policies();
        let topic = self.topic::<M>(ros_name, &qos)?;
        let publisher = self
            .participant
            .create_publisher(&qos)
            .map_err(|e| dds_error(ros_name, "create publisher", e))?;
        publisher
            .create_datawriter_no_key_cdr::<M>(&topic, Some(qos))
            .map_err(|e| dds_error(ros_name, "create writer", e))
    }

    /// The number of readers of `ros_name` discovered so far (other participants').
    pub fn readers_of(&self, ros_name: &str) -> usize {
        let Ok(name) = dds_topic_name(ros_name) else {
            return 0;
        };
        self.participant
            .discovered_readers()
            .iter()
            .filter(|r| r.subscription_topic_data.topic_name == name)
            .count()
    }

    /// The number of writers of `ros_name` discovered so far (other participants' and ours).
    pub fn writers_of(&self, ros_name: &str) -> usize {
        let Ok(name) = dds_topic_name(ros_name) else {
            return 0;
        };
        self.participant
            .discovered_writers()
            .iter()
            .filter(|w| w.publication_topic_data.topic_name == name)
            .count()
    }
}

fn dds_error(topic: &str, what: &'static str, e: impl std::fmt::Debug) -> Ros2Error {
    Ros2Error::Dds {
        topic: topic.to_owned(),
        what,
        detail: format!("{e:?}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ros_names_become_dds_names() {
        assert_eq!(dds_topic_name("/joint_states").unwrap(), "rt/joint_states");
        assert_eq!(
            dds_topic_name("/clearance/velocity_scale").unwrap(),
            "rt/clearance/velocity_scale"
        );
        assert!(dds_topic_name("joint_states").is_err());
        assert!(dds_topic_name("/").is_err());
    }
}
