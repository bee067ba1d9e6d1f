//! Service names. Each pub-sub service has an event service of the same name: the publisher
//! notifies it after every send so consumers wait on a listener instead of polling.

pub const ARM_STATE: &str = "clearance/arm_state";
pub const ARM_GEOMETRY: &str = "clearance/arm_geometry";
pub const CLEARANCE: &str = "clearance/clearance";
pub const NEURAL_CLEARANCE: &str = "clearance/neural_clearance";
pub const ALERT: &str = "clearance/alert";
pub const HEALTH: &str = "clearance/health";

pub const ALL: [&str; 6] = [
    ARM_STATE,
    ARM_GEOMETRY,
    CLEARANCE,
    NEURAL_CLEARANCE,
    ALERT,
    HEALTH,
];
