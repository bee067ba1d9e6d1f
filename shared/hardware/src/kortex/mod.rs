//! Kinova Kortex API over TCP 10000 and UDP 10001 (docs/hardware.md).

pub mod client;
pub mod sim;
pub mod source;
pub mod wire;

pub use client::{
    ArmClient, ArmConfig, ArmReading, ArmStats, Credentials, KortexError, PermanentError,
    ReadingSource, SessionOptions,
};
pub use wire::{DecodeError, JointFeedback};
