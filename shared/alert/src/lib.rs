//! The alert policy of the clearance pipeline, as a pure library.
//!
//! [`Policy`] is a deterministic state machine (SAFE / WARNING / FAULT with [`Reasons`]) driven by
//! samples and by times passed in by the caller: it never reads a clock, so the live alert stage,
//! the tests and offline replays ([`offline`]) compute exactly the same decisions. Around it:
//! the `[alert]` [`AlertConfig`], the JSONL [`EventLog`] of transitions, the audible warning
//! ([`sound`]) and the terminal [`status`] line. docs/alert.md documents the policy.

pub mod annunciator;
/// `[alert]`'s schema is clearance-config's (the supervisor checks it at load too).
pub use clearance_config::stages::alert as config;
pub mod event_log;
pub mod offline;
pub mod policy;
pub mod priority;
pub mod reasons;
pub mod sound;
pub mod status;
pub mod tone;

pub use annunciator::{Annunciator, AnnunciatorConfig, AnnunciatorEvent};
pub use config::{
    AlertConfig, ConfigError, SoundKind, StatusMode, DEFAULT_HORIZON_MS, DEFAULT_WARN_MESH_M,
};
pub use event_log::{EventLog, EventLogError, LoggedTransition};
pub use offline::{final_states, replay, OfflineSample};
pub use policy::{
    bad_arms_words, pair_words, AnalyticalInput, Counters, Decision, DecisionSource, HealthInput,
    NeuralInput, NeuralPairs, PairInput, Policy, Prediction, RateInput, Transition, MAX_PAIRS,
};
pub use priority::AlarmPriority;
pub use reasons::{AlertState, Reasons};
pub use tone::AlarmSignal;
