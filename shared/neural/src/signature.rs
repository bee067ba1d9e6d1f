//! The model signature, read from the model card: a TOML file next to the `.onnx` with the same
//! stem. The card may carry any further tables (protocol, training, metrics) for people; the
//! tables below are what the software relies on.

use crate::encoding::Encoding;
use crate::error::NeuralError;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, PartialEq)]
pub struct Signature {
    pub id: String,
    /// The distance the model estimates, e.g. "axis_distance_m".
    pub quantity: String,
    pub encoding: Encoding,
    /// ONNX input shape, [batch, features].
    pub input_shape: [usize; 2],
    /// ONNX output shape, [batch, 1].
    pub output_shape: [usize; 2],
    /// prediction (m) = offset_m + scale_m * raw network output.
    pub output_scale_m: f64,
    pub output_offset_m: f64,
    /// The paper's warning threshold on the prediction (m).
    pub paper_threshold_m: f64,
    /// Warning threshold chosen on a validation set for the recall recorded in the card (m).
    pub safety_threshold_m: f64,
}

#[derive(Deserialize)]
struct CardFile {
    model: ModelTable,
    input: InputTable,
    output: OutputTable,
    threshold: ThresholdTable,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelTable {
    id: String,
    quantity: String,
    #[serde(default)]
    #[allow(dead_code)]
    description: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct InputTable {
    encoding: String,
    shape: [usize; 2],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct OutputTable {
    shape: [usize; 2],
    scale_m: f64,
    offset_m: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ThresholdTable {
    paper_m: f64,
    safety_operating_m: f64,
    #[serde(default)]
    #[allow(dead_code)]
    safety_recall_target: Option<f64>,
    #[serde(default)]
    #[allow(dead_code)]
    chosen_on: Option<String>,
}

impl Signature {
    /// The card of a model: `models/x.onnx` -> `models/x.toml`.
    pub fn card_path(model: &Path) -> PathBuf {
        model.with_extension("toml")
    }

    pub fn load(card: &Path) -> Result<Signature, NeuralError> {
        let text = std::fs::read_to_string(card).map_err(|source| NeuralError::Io {
            path: card.to_path_buf(),
            source,
        })?;
        Self::parse(&text).map_err(|message| NeuralError::Card {
            path: card.to_path_buf(),
            message,
        })
    }

    pub fn parse(text: &str) -> Result<Signature, String> {
        let file: CardFile = toml::from_str(text).map_err(|e| e.to_string())?;
        let encoding = Encoding::parse(&file.input.encoding).map_err(|e| e.to_string())?;
        let sig = Signature {
            id: file.model.id,
            quantity: file.model.quantity,
            encoding,
            input_shape: file.input.shape,
            output_shape: file.output.shape,
            output_scale_m: file.output.scale_m,
            output_offset_m: file.output.offset_m,
            paper_threshold_m: file.threshold.paper_m,
            safety_threshold_m: file.threshold.safety_operating_m,
        };
        sig.validate()?;
        Ok(sig)
    }

    fn validate(&self) -> Result<(), String> {
        if self.input_shape[1] != self.encoding.features() {
            return Err(format!(
                "input.shape {:?} has {} features but encoding {} has {}",
                self.input_shape,
                self.input_shape[1],
                self.encoding,
                self.encoding.features()
            ));
        }
        if self.input_shape[0] != 1 || self.output_shape != [1, 1] {
            return Err(format!(
                "expected input.shape [1, n] and output.shape [1, 1] (batch 1), got {:?} and {:?}",
                self.input_shape, self.output_shape
            ));
        }
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!(
                    "{name} must be a positive number of metres, got {v}"
                ))
            }
        };
        positive("output.scale_m", self.output_scale_m)?;
        positive("threshold.paper_m", self.paper_threshold_m)?;
        positive("threshold.safety_operating_m", self.safety_threshold_m)?;
        if !self.output_offset_m.is_finite() {
            return Err(format!("output.offset_m is {}", self.output_offset_m));
        }
        Ok(())
    }

    /// Distance in metres from the raw network output.
    #[inline]
    pub fn scale_output(&self, raw: f32) -> f64 {
        self.output_offset_m + self.output_scale_m * raw as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) const CARD: &str = r#"
[model]
id = "test"
quantity = "axis_distance_m"
[input]
encoding = "fkpoints48"
shape = [1, 48]
[output]
shape = [1, 1]
scale_m = 2.0
offset_m = 0.0
[threshold]
paper_m = 0.2
safety_operating_m = 0.25
[metrics]
r2 = 0.99
"#;

    #[test]
    fn parses_a_card_with_extra_tables() {
        let sig = Signature::parse(CARD).unwrap();
        assert_eq!(sig.encoding, Encoding::FkPoints48);
        assert_eq!(sig.input_shape, [1, 48]);
        assert_eq!(sig.scale_output(0.5), 1.0);
        assert_eq!(sig.safety_threshold_m, 0.25);
    }

    #[test]
    fn rejects_inconsistent_cards() {
        let bad = CARD.replace("shape = [1, 48]", "shape = [1, 33]");
        assert!(Signature::parse(&bad).unwrap_err().contains("33 features"));
        let bad = CARD.replace("fkpoints48\"", "fk\"");
        assert!(Signature::parse(&bad)
            .unwrap_err()
            .contains("unknown feature encoding"));
        let bad = CARD.replace("safety_operating_m = 0.25", "safety_operating_m = -1.0");
        assert!(Signature::parse(&bad)
            .unwrap_err()
            .contains("safety_operating_m"));
        let bad = CARD.replace("[threshold]", "[thresholds]");
        assert!(Signature::parse(&bad).unwrap_err().contains("threshold"));
    }
}
