//! The `[record]` table of the pipeline TOML.
//!
//! ```toml
//! [record]
//! dir = "recordings"       # where the files go (relative: from the working directory); created;
//!                          # CLEARANCE_RUN_DIR (set by scripts/demo) wins: $CLEARANCE_RUN_DIR/recordings
//! prefix = "clearance"     # file names: <prefix>-<UTC start>-<part>.mcap
//! compression = "lz4"      # "lz4" or "none"
//! chunk_kib = 1024         # target uncompressed chunk size
//! flush_ms = 1000          # close the open chunk at least this often (what a crash can lose)
//! fsync = true             # and put it on the disk (what a power cut can lose)
//! max_file_mb = 1024       # rotate to a new file past this size (0 = never)
//! max_file_s = 3600        # rotate to a new file after this long (0 = never)
//! queue_samples = 8192     # bounded queue between the receive loop and the writer thread
//! poll_ms = 5              # receive period; the 64-sample subscriber buffers hold 64 ms at 1 kHz
//! scene_hz = 30            # the derived foxglove.SceneUpdate channel (0 = none)
//! attach = []              # more files to attach (the config and the model card always are)
//! ```

use serde::Deserialize;
use std::path::PathBuf;

/// The table's schema is in clearance-config (the supervisor checks it at load too).
pub use clearance_config::stages::record::{CompressionKind, RecordConfig};

/// The one key of `[infer]` the recorder reads: the model, whose card it attaches.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(default)]
pub struct InferModel {
    pub model: Option<PathBuf>,
}
