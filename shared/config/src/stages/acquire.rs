//! `[acquire]`: the acquisition stage (its `[kortex]` table is in shared/hardware/src/kortex/source.rs).
//!
//! ```toml
//! [acquire]
//! backend = "mock"                 # "mock", "replay", "kortex" (real arms: [kortex], docs/hardware.md) or "ros2" ([ros2_source], docs/ros2.md)
//! scenario = "config/scenarios/approach.toml"   # mock: the script (relative: from the CWD, the config's folder or its parent)
//! rate_hz = 1000                   # mock: overrides the scenario's rate
//! replay = "session.csv"           # replay: a recording (docs/recording.md)
//! replay_timing = "original"       # replay: "original" (recorded receive times) or "fast"
//! fast_period_us = 100             # replay fast: minimum period, so subscriber buffers never overflow
//! record = ""                      # record every published sample to this file ("" = off)
//! wait_for_subscribers = 0         # wait for this many ArmState subscribers before the first sample
//! subscriber_wait_ms = 10000       # ... at most this long (then start anyway, with a warning)
//! start_delay_ms = 0               # sleep before the first sample
//! at_end = "exit"                  # after the last sample: "exit", "repeat" (seq continues) or "idle"
//! ```

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::{Document, Invalid, Table};

#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    #[default]
    Mock,
    Replay,
    /// Real arms over the Kortex API and the NDI tracker ([kortex] table).
    Kortex,
    /// ROS 2 JointState and tf over DDS ([ros2_source] table, docs/ros2.md).
    Ros2,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Timing {
    #[default]
    Original,
    Fast,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum AtEnd {
    #[default]
    Exit,
    Repeat,
    Idle,
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct AcquireConfig {
    pub backend: Backend,
    pub scenario: Option<PathBuf>,
    pub rate_hz: Option<f64>,
    pub replay: Option<PathBuf>,
    pub replay_timing: Timing,
    pub fast_period_us: u64,
    pub record: Option<PathBuf>,
    pub wait_for_subscribers: usize,
    pub subscriber_wait_ms: u64,
    pub start_delay_ms: u64,
    pub at_end: AtEnd,
}

impl Default for AcquireConfig {
    fn default() -> Self {
        AcquireConfig {
            backend: Backend::Mock,
            scenario: None,
            rate_hz: None,
            replay: None,
            replay_timing: Timing::Original,
            fast_period_us: 100,
            record: None,
            wait_for_subscribers: 0,
            subscriber_wait_ms: 10_000,
            start_delay_ms: 0,
            at_end: AtEnd::Exit,
        }
    }
}

/// Set by the supervisor in the environment of the stage that publishes ArmState: how many
/// readers of ArmState this run has (the supervisor's own watcher and every enabled stage with
/// `clearance/arm_state` in its `inputs`, the recorder included), so that the source's start gate
/// counts exactly the stages started, whatever `--enable` turned on (docs/recording.md).
pub const READERS_ENV: &str = "CLEARANCE_ARM_STATE_READERS";

impl AcquireConfig {
    /// The ArmState subscribers to wait for before the first sample: `wait_for_subscribers`,
    /// or the readers the supervisor announced in [`READERS_ENV`] where that is more.
    pub fn subscribers_to_wait_for(&self, announced: Option<&str>) -> usize {
        let announced = announced.and_then(|v| v.trim().parse::<usize>().ok());
        self.wait_for_subscribers.max(announced.unwrap_or(0))
    }

    /// `rate_hz` where set: (0, 100 kHz].
    pub fn check_rate(&self) -> Result<(), Invalid> {
        match self.rate_hz {
            Some(rate) if !(rate.is_finite() && rate > 0.0 && rate <= 100_000.0) => Err(
                Invalid::new("rate_hz", format!("{rate} must be in (0, 100000]")),
            ),
            _ => Ok(()),
        }
    }
}

impl Table for AcquireConfig {
    const NAME: &'static str = "acquire";

    /// The backend's input file must exist (its contents are checked by the stage, and by the
    /// supervisor through the acquire library).
    fn verify(&self, doc: &Document) -> Result<(), Invalid> {
        self.check_rate()?;
        let (key, file) = match self.backend {
            Backend::Mock => ("scenario", &self.scenario),
            Backend::Replay => ("replay", &self.replay),
            Backend::Kortex | Backend::Ros2 => return Ok(()),
        };
        match file {
            None => Err(Invalid::new(
                key,
                format!(
                    "backend = \"{}\" needs {key} = \"<file>\"",
                    if key == "scenario" { "mock" } else { "replay" }
                ),
            )),
            Some(f) if !doc.resolve(f).is_file() => {
                Err(Invalid::new(key, format!("{} not found", f.display())))
            }
            Some(_) => Ok(()),
        }
    }
}
