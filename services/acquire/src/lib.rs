//! The acquire stage's library: scripted mock scenarios (also used by tests to compute the
//! expected samples offline), the recording format (write and replay) and the pacing clock.

pub mod kortex;
pub mod pacing;
pub mod paper;
pub mod recording;
pub mod scenario;
pub mod track_import;

pub use recording::{read_recording, RecordedSample, RecordingWriter};
pub use scenario::{Fault, FaultKind, Scenario, ScenarioError, ScenarioRun, Segment};
