//! `[fk]`: the kinematics stage.
//!
//! ```toml
//! [fk]
//! input_deadline_ms = 100     # StageSettings (also tick_ms, health_stage)
//! health_stage = "acquire"
//! tool_length_m = [0.0, 0.0]  # instrument length per arm along the flange z axis; 0 = none
//! ```

use serde::{Deserialize, Serialize};

use crate::{keys_of, Document, Invalid, StageSettings, Table};

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct FkConfig {
    #[serde(flatten)]
    pub stage: StageSettings,
    pub tool_length_m: [f64; 2],
}

impl Default for FkConfig {
    fn default() -> Self {
        FkConfig {
            stage: StageSettings::watching("acquire"),
            tool_length_m: [0.0; 2],
        }
    }
}

impl FkConfig {
    pub fn check(&self) -> Result<(), String> {
        self.verify_values()
            .map_err(|e| format!("[fk] {} = {}", e.key, e.message))
    }

    fn verify_values(&self) -> Result<(), Invalid> {
        self.stage.verify()?;
        for (arm, l) in self.tool_length_m.iter().enumerate() {
            if !(l.is_finite() && *l >= 0.0 && *l <= 2.0) {
                return Err(Invalid::new(
                    format!("tool_length_m[{arm}]"),
                    format!("{l} must be in [0, 2] m"),
                ));
            }
        }
        Ok(())
    }
}

impl Table for FkConfig {
    const NAME: &'static str = "fk";

    fn verify(&self, _doc: &Document) -> Result<(), Invalid> {
        self.verify_values()
    }

    fn keys() -> Vec<String> {
        keys_of::<Self>()
    }

    fn finish(&mut self, raw: &toml::Table) {
        self.stage.finish(raw, "acquire");
    }
}
