//! ROS 2 without a ROS install (docs/ros2.md): RustDDS, the standard message types clearance
//! reads and writes ([`msg`], CDR as every ROS 2 RMW sends it), ROS 2 wire names and QoS and
//! `ROS_DOMAIN_ID` ([`context`]), the ROS clock ([`time`]), the tf tree ([`tf`]), the acquire
//! stage's `ros2` source ([`source`]) and a loopback-only network namespace for DDS ([`netns`]).

pub mod context;
pub mod msg;
pub mod netns;
pub mod source;
pub mod tf;
pub mod time;

pub use context::{Context, Qos, Reader, Ros2Error, Writer};
pub use source::Ros2Source;
