//! The clearance pipeline's recording formats (docs/recording.md), for every crate that writes or
//! reads them: the recorder (services/record), the acquire stage's `--record` and replay, the
//! CLI's `clearance recording` tools and the tests.
//!
//! The MCAP files: one channel per topic with a JSON Schema and JSON messages, log time = the
//! publish stamp of the stage that published it, the pipeline config and the model card
//! attached, lz4-compressed chunks, plus a derived `foxglove.SceneUpdate` channel (the arms as
//! capsules and the closest pair, 30 Hz) for Foxglove's 3D panel.
//!
//! - [`topics`]: the recorded topics, in one place.
//! - [`json`]: each payload's JSON form and JSON Schema (and ArmState read back for replay).
//! - [`scene`]: the derived 3D scene.
//! - [`file`]: one MCAP file; [`read`]: reading one back, complete, truncated or damaged.
//! - [`summary`], [`export`], [`recover`]: the offline tools behind `clearance recording`.
//! - [`replay`]: the replay recording (CSV, or MCAP through [`file`] and [`read`]).
//! - [`clock`]: wall-clock helpers (file names, the monotonic-to-UTC offset).

pub mod clock;
pub mod export;
pub mod file;
pub mod json;
pub mod read;
pub mod recover;
pub mod replay;
pub mod scene;
pub mod summary;
pub mod topics;

pub use read::{for_each_message, read_arm_states, Ending, ReadError, ReplaySample};
pub use replay::{read_recording, RecordedSample, RecordingWriter};
