//! The keys every stage's table has (flattened into the stage's own table struct). A stage's
//! real-time settings are not among them: they are its `realtime` table in the supervisor's
//! stage list ([`crate::Realtime`]).

use serde::{Deserialize, Serialize};
use std::time::Duration;

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(default)]
pub struct StageSettings {
    /// The input must deliver a sample at least this often (ms); a miss stops publishing until
    /// fresh data arrives and is logged.
    pub input_deadline_ms: u64,
    /// Interval of the housekeeping tick (shutdown flag, Health), ms.
    pub tick_ms: u64,
    /// The upstream stage whose Health is watched: while it is not alive, outputs carry
    /// reason UPSTREAM_DOWN. Empty = not watched. The supervisor checks that it publishes one
    /// of this stage's inputs.
    pub health_stage: String,
}

impl Default for StageSettings {
    fn default() -> Self {
        StageSettings {
            input_deadline_ms: 100,
            tick_ms: 50,
            health_stage: String::new(),
        }
    }
}

impl StageSettings {
    pub fn input_deadline(&self) -> Duration {
        Duration::from_millis(self.input_deadline_ms.max(1))
    }

    pub fn tick(&self) -> Duration {
        Duration::from_millis(self.tick_ms.max(1))
    }

    /// A stage with these settings whose health stage defaults to `upstream`.
    pub fn watching(upstream: &str) -> Self {
        StageSettings {
            health_stage: upstream.into(),
            ..StageSettings::default()
        }
    }

    /// `health_stage` is `upstream` unless the table `raw` sets it (also to "": not watched).
    pub(crate) fn finish(&mut self, raw: &toml::Table, upstream: &str) {
        if !raw.contains_key("health_stage") {
            self.health_stage = upstream.into();
        }
    }

    pub(crate) fn verify(&self) -> Result<(), crate::Invalid> {
        Ok(())
    }
}
