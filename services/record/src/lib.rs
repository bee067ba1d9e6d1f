//! The recorder of the clearance pipeline (docs/recording.md): `clearance-record` subscribes to
//! every topic and writes every sample into MCAP files in the format of clearance-recording
//! (shared/recording), never slowing a stage.
//!
//! - [`receive`]: the subscribers and the bounded queue to the writer thread (never blocks);
//!   [`subscribe`]: a subscriber on every recorded topic.
//! - [`writer`]: the writer thread: files, rotation, flushing, counters.
//! - [`config`]: its `[record]` table.
//!
//! The format's modules are re-exported under their old names for the recorder's own code.

pub mod config;
pub mod receive;
pub mod subscribe;
pub mod writer;

pub use clearance_recording::{clock, file, json, read, scene};
pub use config::RecordConfig;

/// The recorded topics (clearance-recording's table) and the subscribers on them.
pub mod topics {
    pub use crate::subscribe::subscribe_all;
    pub use clearance_recording::topics::*;
}
