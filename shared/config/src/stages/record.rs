//! `[record]`: the recorder (services/record).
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

use serde::{Deserialize, Serialize};

use crate::{Document, Invalid, Table};
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum CompressionKind {
    #[default]
    Lz4,
    None,
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RecordConfig {
    pub dir: PathBuf,
    pub prefix: String,
    pub compression: CompressionKind,
    pub chunk_kib: u64,
    pub flush_ms: u64,
    pub fsync: bool,
    pub max_file_mb: u64,
    pub max_file_s: u64,
    pub queue_samples: usize,
    pub poll_ms: u64,
    pub scene_hz: f64,
    pub attach: Vec<PathBuf>,
}

impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig {
            dir: PathBuf::from("recordings"),
            prefix: "clearance".into(),
            compression: CompressionKind::Lz4,
            chunk_kib: 1024,
            flush_ms: 1000,
            fsync: true,
            max_file_mb: 1024,
            max_file_s: 3600,
            queue_samples: 8192,
            poll_ms: 5,
            scene_hz: 30.0,
            attach: Vec::new(),
        }
    }
}

impl RecordConfig {
    /// Values that cannot work, named.
    pub fn validate(&self) -> Result<(), String> {
        if self.prefix.is_empty() || self.prefix.contains('/') {
            return Err(format!(
                "[record] prefix = {:?} must be a non-empty file name",
                self.prefix
            ));
        }
        if self.queue_samples == 0 {
            return Err("[record] queue_samples must be >= 1".into());
        }
        if !(1..=50).contains(&self.poll_ms) {
            return Err(format!(
                "[record] poll_ms = {} must be in 1..=50 (the subscriber buffers hold 64 ms at 1 kHz)",
                self.poll_ms
            ));
        }
        if !(self.scene_hz.is_finite() && self.scene_hz >= 0.0) {
            return Err(format!(
                "[record] scene_hz = {} must be >= 0",
                self.scene_hz
            ));
        }
        if self.flush_ms == 0 {
            return Err("[record] flush_ms must be >= 1".into());
        }
        Ok(())
    }
}

impl Table for RecordConfig {
    const NAME: &'static str = "record";

    fn verify(&self, _doc: &Document) -> Result<(), Invalid> {
        self.validate().map_err(|e| {
            let e = e.trim_start_matches("[record] ");
            let key = e.split([' ', '=']).next().unwrap_or_default();
            Invalid::new(
                key,
                e.trim_start_matches(key).trim_start_matches(" = ").trim(),
            )
        })
    }
}
