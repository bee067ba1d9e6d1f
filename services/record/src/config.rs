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

use std::path::PathBuf;

use clearance_config::Document;

/// The table's schema is in clearance-config (the supervisor checks it at load too).
pub use clearance_config::stages::record::{CompressionKind, RecordConfig};

/// The model infer loads (`[infer] model`, its default where the key is absent), whose card the
/// recorder attaches; None for a pipeline without an `[infer]` table. The table is read strictly,
/// as infer reads it (its files are infer's to verify).
pub fn infer_model(doc: &Document) -> Result<Option<PathBuf>, clearance_config::ConfigError> {
    if !doc.has("infer") {
        return Ok(None);
    }
    let infer: clearance_config::stages::InferConfig = doc.read_table()?;
    Ok(Some(infer.model))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn the_model_is_infers_read_strictly() {
        let doc = |t: &str| Document::parse(Path::new("p.toml"), t).unwrap();
        assert_eq!(infer_model(&doc("[record]\n")).unwrap(), None);
        assert_eq!(
            infer_model(&doc("[infer]\nmodel = \"m.onnx\"\n")).unwrap(),
            Some(PathBuf::from("m.onnx"))
        );
        assert_eq!(
            infer_model(&doc("[infer]\n")).unwrap(),
            Some(PathBuf::from(
                clearance_config::stages::infer::DEFAULT_MODEL
            ))
        );
        let e = infer_model(&doc("[infer]\nmodl = \"m.onnx\"\n")).unwrap_err();
        assert_eq!(e.suggestion.as_deref(), Some("model"), "{e}");
    }
}
