//! The recorder of the clearance pipeline and its file format (docs/recording.md).
//!
//! `clearance-record` subscribes to every topic and writes every sample into an MCAP file: one
//! channel per topic with a JSON Schema and JSON messages, log time = the publish stamp of the
//! stage that published it, the pipeline config and the model card attached, lz4-compressed
//! chunks, plus a derived `foxglove.SceneUpdate` channel (the arms as capsules and the closest
//! pair, 30 Hz) for Foxglove's 3D panel.
//!
//! - [`topics`]: the recorded topics, in one place.
//! - [`json`]: each payload's JSON form and JSON Schema (and ArmState read back for replay).
//! - [`scene`]: the derived 3D scene.
//! - [`receive`]: the subscribers and the bounded queue to the writer thread (never blocks).
//! - [`writer`]: the writer thread: files, rotation, flushing, counters.
//! - [`file`]: one MCAP file; [`read`]: reading one back, complete, truncated or damaged.
//! - [`summary`], [`export`], [`recover`]: the offline tools behind `clearance recording`.

pub mod clock;
pub mod config;
pub mod export;
pub mod file;
pub mod json;
pub mod read;
pub mod receive;
pub mod recover;
pub mod scene;
pub mod summary;
pub mod topics;
pub mod writer;

pub use config::RecordConfig;
pub use read::{for_each_message, read_arm_states, Ending, ReadError, ReplaySample};
