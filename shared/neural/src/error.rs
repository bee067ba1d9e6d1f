use std::path::PathBuf;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum NeuralError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("model card {path}: {message}")]
    Card { path: PathBuf, message: String },
    #[error("unknown feature encoding {0:?} (known: sincos8, sincos14+base, fkpoints48, fkpoints48+mid49, fkpoints48+sampled49)")]
    UnknownEncoding(String),
    #[error("model {path} does not match its card: {message}")]
    SignatureMismatch { path: PathBuf, message: String },
    #[error("tract could not load or run {path}: {message}")]
    Tract { path: PathBuf, message: String },
    #[error("input {field} is {value}, which is not a finite number")]
    InvalidInput { field: String, value: f64 },
    #[error("expected {expected} features (the model's encoding), got {got}")]
    FeatureCount { expected: usize, got: usize },
    #[error("row {row}: {source}")]
    Row {
        /// 0-based index of the row in the batch.
        row: usize,
        source: Box<NeuralError>,
    },
    #[error("model output is {0}, which is not a finite number")]
    InvalidOutput(f32),
}
