//! The tables of the stages, each with its keys, defaults and checks (the stage reads its own
//! through [`crate::Document::load_table`]; the supervisor checks them all at load).

pub mod acquire;
pub mod alert;
pub mod distance;
pub mod fk;
pub mod infer;
pub mod record;
pub mod ros2;
pub mod view;

pub use acquire::AcquireConfig;
pub use alert::AlertConfig;
pub use distance::DistanceConfig;
pub use fk::FkConfig;
pub use infer::InferConfig;
pub use record::RecordConfig;
pub use ros2::{Ros2Config, Ros2SourceConfig};
pub use view::ViewConfig;
