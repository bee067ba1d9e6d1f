//! The neural estimate of the inter-arm distance: the feature encoding (the one definition the
//! training script reads its features from), the model signature kept in the model card beside
//! each `.onnx`, inference with tract-onnx, and the metrics of `clearance eval`.

pub mod encoding;
pub mod error;
pub mod metrics;
pub mod model;
pub mod signature;

pub use encoding::{Encoding, RawInput, MAX_FEATURES, RAW_COLUMNS};
pub use error::NeuralError;
pub use model::{Model, PAIR_ROWS};
pub use signature::Signature;

/// The model shipped with the repository, relative to the workspace root.
pub const DEFAULT_MODEL: &str = "models/clearance-axis.onnx";

/// The shipped model in this source tree (for tools run from a checkout).
pub fn default_model_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(DEFAULT_MODEL)
}
