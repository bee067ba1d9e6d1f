//! Labelled two-arm (and three- or four-arm: [`generate_arms`]) configurations for training and evaluating the neural estimate: sampled by
//! a seeded protocol (docs/gen3.md's uniform protocol by default, plus an optional share of
//! near-collision samples), labelled with the exact distances of `distance_batch`, encoded with
//! clearance-neural's feature encodings, and written as .npy files with a metadata JSON.

pub mod generate;
pub mod npy;
pub mod protocol;
pub mod read;
pub mod write;

pub use generate::{
    arms_config, arms_row_len, generate, generate_arms, lex_pairs, Dataset, GenerateError,
    MeshLabels, PairLabels,
};
pub use protocol::{Protocol, Range};
pub use read::Labelled;
pub use write::{write_dataset, Metadata, WriteError};
