//! Forward kinematics of the Kinova Gen3 7-DOF arm (classic DH table of docs/gen3.md), joint-limit
//! checks, optional instrument segments, the two-arm scene: both arms in robot 1's base
//! frame and the exact minimum distance between them, for one configuration or a batch; with
//! joint velocities, the velocity of every model point and the exact rate of change of both
//! distances; and scenes of two to four arms ([`arms`]), every pair the two-arm computation.

pub mod arms;
pub mod base;
pub mod batch;
pub mod gen3;
pub mod geometry;
pub mod scene;

pub use arms::{
    pair_count, pair_index, ArmsConfig, ArmsError, ArmsResult, ArmsScene, MAX_ARMS, MAX_PAIRS,
    PAIRS,
};
pub use base::BasePose;
pub use batch::{
    axis_distance_batch, distance_batch, distance_rate_batch, AxisRow, ConfigRow, DistanceRateRow,
    DistanceRow, MotionRow, BATCH_LANES,
};
/// The joint limits are clearance-messages' (they define a valid ArmState).
pub use clearance_messages::limits;
pub use gen3::{forward, forward_velocity, ArmMotion, ArmPose, JOINTS, POINTS};
pub use geometry::GeometryFk;
pub use limits::{
    check_limits, velocities_plausible, wrap_angle, LimitViolation, JOINT_LIMITS,
    JOINT_SPEED_LIMITS, VELOCITY_PLAUSIBILITY_FACTOR,
};
pub use scene::{Scene, SceneResult, Tool};
