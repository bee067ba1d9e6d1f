//! Service names. Each pub-sub service has an event service of the same name: the publisher
//! notifies it after every send so consumers wait on a listener instead of polling.
//! The names are those of the [`crate::topics::Topic`] registry (each tied to its payload type).

use crate::topics::Topic;

pub const ARM_STATE: &str = Topic::ArmState.name();
pub const ARM_GEOMETRY: &str = Topic::ArmGeometry.name();
pub const CLEARANCE: &str = Topic::Clearance.name();
pub const NEURAL_CLEARANCE: &str = Topic::NeuralClearance.name();
pub const ALERT: &str = Topic::Alert.name();
pub const HEALTH: &str = Topic::Health.name();
pub const ALARM_PAUSE: &str = Topic::AlarmPause.name();

/// The recorder's status, read by the supervisor ([`crate::RecordStatus`]); not a pipeline
/// topic (not in [`ALL`], no stage reads it, the recorder does not record it: Health carries it).
pub const RECORD_STATUS: &str = "clearance/record_status";

/// The alert stage's account of its sound ([`crate::AlarmAudio`]: the audio pause and its time
/// left), read by the view and `clearance-alert --pause`; not a pipeline topic (not in [`ALL`],
/// not recorded: the event log has every pause).
pub const ALARM_AUDIO: &str = "clearance/alarm_audio";

pub const ALL: [&str; 7] = [
    ARM_STATE,
    ARM_GEOMETRY,
    CLEARANCE,
    NEURAL_CLEARANCE,
    ALERT,
    HEALTH,
    ALARM_PAUSE,
];
