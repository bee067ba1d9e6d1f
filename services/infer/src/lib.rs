//! The infer stage: the neural estimate of the axis distance from the joint angles and base
//! pose (ArmState -> NeuralClearance), with tract-onnx through clearance-neural. It subscribes
//! to ArmState directly, so it runs in parallel with fk + distance, not after them.
//!
//! The model's signature (encoding, input and output shapes, estimated quantity) is fixed in
//! config and checked against the model card at load: a mismatch stops the stage with an error
//! naming the field, the expected and the found value.
//!
//! Its section of the pipeline TOML:
//! ```toml
//! [infer]
//! input_deadline_ms = 100               # StageSettings (also tick_ms, health_stage)
//! health_stage = "acquire"
//! model = "models/clearance-axis.onnx"  # card: models/clearance-axis.toml; relative: from the CWD, the config's folder or its parent
//! encoding = "fkpoints48"               # expected signature; omit a key to accept the card's
//! input_shape = [1, 48]
//! output_shape = [1, 1]
//! quantity = "axis_distance_m"
//! anticipate_lead_us = 0                # opt-in: wake this long before the next sample is due,
//!                                       # run the network once to warm it, poll for the sample
//! anticipate_tail_us = 300              # ... and poll until this long after it was due
//! ```
//!
//! Anticipation (docs/pipeline.md): asleep for a millisecond between samples, the network's
//! weights (650 kB) leave the caches of a VM's core and one estimate takes about 85 us instead of
//! 24 us, plus the wake-up of a halted vCPU. With `anticipate_lead_us` the stage runs warm for the
//! sample that matters, at the price of one more network evaluation per sample and the polling.

use clearance_messages::geometry::VALID;
use clearance_messages::{
    fixed_str, reason, services, ArmState, NeuralClearance, Stage as StageId,
};
use clearance_neural::{Model, Signature};
use clearance_runtime::{Anticipation, Stage};
use std::path::Path;

/// `[infer]`: its schema is in clearance-config (the supervisor checks it at load too).
pub use clearance_config::stages::InferConfig;

/// The card's signature against the one fixed in `[infer]`.
pub fn check_signature(cfg: &InferConfig, model: &Path, sig: &Signature) -> Result<(), String> {
    let mismatch = |field: &str, want: String, found: String| {
        Err(format!(
            "model {} does not have the signature [infer] expects: {field} is {found}, config says {want}",
            model.display()
        ))
    };
    if let Some(e) = &cfg.encoding {
        if e != sig.encoding.name() {
            return mismatch(
                "encoding",
                format!("{e:?}"),
                format!("{:?}", sig.encoding.name()),
            );
        }
    }
    if let Some(s) = cfg.input_shape {
        if s != sig.input_shape {
            return mismatch(
                "input_shape",
                format!("{s:?}"),
                format!("{:?}", sig.input_shape),
            );
        }
    }
    if let Some(s) = cfg.output_shape {
        if s != sig.output_shape {
            return mismatch(
                "output_shape",
                format!("{s:?}"),
                format!("{:?}", sig.output_shape),
            );
        }
    }
    if let Some(q) = &cfg.quantity {
        if q != &sig.quantity {
            return mismatch("quantity", format!("{q:?}"), format!("{:?}", sig.quantity));
        }
    }
    Ok(())
}

/// FNV-1a 64 of the model file: the model id carried in every NeuralClearance.
pub fn model_id(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

pub struct InferStage {
    model: Model,
    model_id: u64,
    model_name: [u8; clearance_messages::MODEL_NAME_LEN],
    failures: u64,
    anticipation: Option<Anticipation>,
    /// The latest valid input, for the warm-up.
    last_valid: Option<ArmState>,
}

impl InferStage {
    /// Load `cfg.model` (resolved by the caller), check its signature against the config.
    pub fn load(cfg: &InferConfig, model_path: &Path) -> Result<Self, String> {
        let model = Model::load(model_path).map_err(|e| e.to_string())?;
        check_signature(cfg, model_path, model.signature())?;
        let bytes = std::fs::read(model_path)
            .map_err(|e| format!("cannot read {}: {e}", model_path.display()))?;
        let stem = model_path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        Ok(InferStage {
            model,
            model_id: model_id(&bytes),
            model_name: fixed_str(&stem),
            failures: 0,
            anticipation: (cfg.anticipate_lead_us > 0).then(|| Anticipation {
                lead: std::time::Duration::from_micros(cfg.anticipate_lead_us),
                tail: std::time::Duration::from_micros(cfg.anticipate_tail_us),
                poll: std::time::Duration::from_micros(cfg.anticipate_poll_us),
            }),
            last_valid: None,
        })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    pub fn model_id(&self) -> u64 {
        self.model_id
    }
}

impl Stage for InferStage {
    type In = ArmState;
    type Out = NeuralClearance;
    const STAGE: StageId = StageId::Infer;
    const INPUT: &'static str = services::ARM_STATE;
    const OUTPUT: &'static str = services::NEURAL_CLEARANCE;

    fn process(&mut self, s: &ArmState) -> NeuralClearance {
        // Do not trust the publisher's flags: recheck the data.
        let s = &s.revalidated();
        let mut n = NeuralClearance::invalid(s.seq, s.t_acquired_ns, s.stamps, s.reason);
        n.model_id = self.model_id;
        n.model_name = self.model_name;
        if !s.is_valid() {
            return n;
        }
        self.last_valid = Some(*s);
        match self
            .model
            .predict(&s.q1(), &s.q2(), &s.base2.to_base_pose())
        {
            Ok(d) if d.is_finite() => {
                n.predicted_m = d;
                n.flags = VALID;
            }
            Ok(_) => n.reason |= reason::MODEL_FAILED,
            Err(e) => {
                n.reason |= reason::MODEL_FAILED;
                self.failures += 1;
                // Rate-limited: the first failure and then every 1000th.
                if self.failures % 1000 == 1 {
                    tracing::warn!(seq = s.seq, failures = self.failures, "model failed: {e}");
                }
            }
        }
        n
    }

    fn anticipation(&self) -> Option<Anticipation> {
        self.anticipation
    }

    /// One evaluation on the latest input, result dropped: the weights and the code are in the
    /// caches when the next sample comes.
    fn warm_up(&mut self) {
        if let Some(s) = &self.last_valid {
            let d = self
                .model
                .predict(&s.q1(), &s.q2(), &s.base2.to_base_pose());
            std::hint::black_box(d.ok());
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_config_default_model_is_the_shipped_one() {
        assert_eq!(
            clearance_config::stages::infer::DEFAULT_MODEL,
            clearance_neural::DEFAULT_MODEL
        );
    }
}
