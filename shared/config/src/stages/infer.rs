//! `[infer]`: the neural stage.
//!
//! ```toml
//! [infer]
//! input_deadline_ms = 100               # StageSettings (also tick_ms, health_stage, ...)
//! health_stage = "acquire"
//! model = "models/clearance-axis.onnx"  # card: models/clearance-axis.toml; relative: from the CWD, the config's folder or its parent
//! encoding = "fkpoints48"               # expected signature; omit a key to accept the card's
//! input_shape = [1, 48]
//! output_shape = [1, 1]
//! quantity = "axis_distance_m"
//! anticipate_lead_us = 0                # opt-in anticipation (docs/pipeline.md); 0 = off
//! anticipate_tail_us = 300
//! anticipate_poll_us = 0                # between polls: 0 spins, otherwise sleep this long
//! extrapolate = true                    # the network's own prediction at [alert] horizon_ms
//! ```

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::{keys_of, Document, Invalid, StageSettings, Table};

/// The model shipped with the repository (clearance_neural::DEFAULT_MODEL, which the infer
/// crate asserts equal).
pub const DEFAULT_MODEL: &str = "models/clearance-axis.onnx";

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct InferConfig {
    #[serde(flatten)]
    pub stage: StageSettings,
    pub model: PathBuf,
    pub encoding: Option<String>,
    pub input_shape: Option<[usize; 2]>,
    pub output_shape: Option<[usize; 2]>,
    pub quantity: Option<String>,
    /// Opt-in anticipation: wake this long (µs) before the next sample is due, run the network
    /// once to warm it and poll for the sample; 0 = off (docs/pipeline.md).
    pub anticipate_lead_us: u64,
    /// With anticipation: poll until this long (µs) after the sample was due, then wait.
    pub anticipate_tail_us: u64,
    /// With anticipation: sleep this long (µs) between two polls; 0 = spin.
    pub anticipate_poll_us: u64,
    /// Also evaluate the network on the configuration extrapolated over `[alert] horizon_ms`
    /// (`q + q_dot x horizon`): its own prediction, fused by the alert like the neural distance
    /// (docs/prediction.md).
    pub extrapolate: bool,
}

impl Default for InferConfig {
    fn default() -> Self {
        InferConfig {
            stage: StageSettings::watching("acquire"),
            model: PathBuf::from(DEFAULT_MODEL),
            encoding: None,
            input_shape: None,
            output_shape: None,
            quantity: None,
            anticipate_lead_us: 0,
            anticipate_tail_us: 300,
            anticipate_poll_us: 0,
            extrapolate: true,
        }
    }
}

impl Table for InferConfig {
    const NAME: &'static str = "infer";

    /// The model and its card must exist (their contents are checked by the stage at load).
    fn verify(&self, doc: &Document) -> Result<(), Invalid> {
        self.stage.verify()?;
        // Beyond a 10 ms period anticipation saves nothing worth its CPU time.
        for (key, us) in [
            ("anticipate_lead_us", self.anticipate_lead_us),
            ("anticipate_tail_us", self.anticipate_tail_us),
            ("anticipate_poll_us", self.anticipate_poll_us),
        ] {
            if us > 10_000 {
                return Err(Invalid::new(key, format!("{us} µs is above 10000")));
            }
        }
        let model = doc.resolve(&self.model);
        if !model.is_file() {
            return Err(Invalid::new(
                "model",
                format!("{} not found", self.model.display()),
            ));
        }
        let card = model.with_extension("toml");
        if !card.is_file() {
            return Err(Invalid::new(
                "model",
                format!("its model card {} not found", card.display()),
            ));
        }
        Ok(())
    }

    fn keys() -> Vec<String> {
        keys_of::<Self>()
    }

    fn finish(&mut self, raw: &toml::Table) {
        self.stage.finish(raw, "acquire");
    }
}
