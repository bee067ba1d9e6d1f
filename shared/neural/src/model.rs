//! A trained model loaded with tract-onnx and checked against its model card.

use crate::encoding::{RawInput, MAX_FEATURES, RAW_COLUMNS};
use crate::error::NeuralError;
use crate::signature::Signature;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use tract_onnx::prelude::*;

/// Rows per call of the batch plan; the last chunk is padded.
pub const BATCH_ROWS: usize = 256;

type Plan = Arc<TypedSimplePlan>;

pub struct Model {
    path: PathBuf,
    signature: Signature,
    /// Single-sample state kept between calls so that the infer stage reuses its buffers.
    single: Mutex<TypedSimpleState>,
    /// Two-row state: the infer stage's current and extrapolated configurations in one call.
    pair: Mutex<TypedSimpleState>,
    /// [`PAIR_ROWS`]-row state: every pair of four arms with its extrapolation, in one call.
    pairs: Mutex<TypedSimpleState>,
    batch: Plan,
}

/// Rows of the N-arm plan: six pairs of arms, each now and at the horizon.
pub const PAIR_ROWS: usize = 12;

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model")
            .field("path", &self.path)
            .field("signature", &self.signature)
            .finish()
    }
}

impl Model {
    /// Loads `path` (an .onnx file) and its card (same stem, .toml), and checks that the
    /// network's declared input and output shapes are the card's.
    pub fn load(path: impl AsRef<Path>) -> Result<Model, NeuralError> {
        let path = path.as_ref().to_path_buf();
        let signature = Signature::load(&Signature::card_path(&path))?;
        let bytes = std::fs::read(&path).map_err(|source| NeuralError::Io {
            path: path.clone(),
            source,
        })?;
        let tract_err = |e: TractError| NeuralError::Tract {
            path: path.clone(),
            message: format!("{e:#}"),
        };
        // The exporter may declare a symbolic batch axis; value infos would pin it, so they
        // are ignored and the shapes are checked here instead.
        let onnx = tract_onnx::onnx().with_ignore_value_info(true);
        let proto = onnx
            .proto_model_for_read(&mut bytes.as_slice())
            .map_err(tract_err)?;
        check_declared_shapes(&path, &proto, &signature)?;
        let inference = onnx.model_for_proto_model(&proto).map_err(tract_err)?;
        let features = signature.encoding.features();
        let plan = |rows: usize| -> Result<Plan, NeuralError> {
            inference
                .clone()
                .with_input_fact(0, f32::fact([rows, features]).into())
                .and_then(|m| m.into_optimized())
                .and_then(|m| m.into_runnable())
                .map_err(tract_err)
        };
        let single = Mutex::new(plan(1)?.spawn().map_err(tract_err)?);
        let pair = Mutex::new(plan(2)?.spawn().map_err(tract_err)?);
        let pairs = Mutex::new(plan(PAIR_ROWS)?.spawn().map_err(tract_err)?);
        let batch = plan(BATCH_ROWS)?;
        Ok(Model {
            path,
            signature,
            single,
            pair,
            pairs,
            batch,
        })
    }

    pub fn signature(&self) -> &Signature {
        &self.signature
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Predicted distance (m) of one configuration: the infer stage's call.
    pub fn predict(
        &self,
        q1: &[f64; 7],
        q2: &[f64; 7],
        base: &clearance_kinematics::BasePose,
    ) -> Result<f64, NeuralError> {
        let mut features = [0f32; MAX_FEATURES];
        let n = self.signature.encoding.features();
        self.signature
            .encoding
            .encode(RawInput { q1, q2, base }, &mut features)?;
        self.predict_encoded(&features[..n])
    }

    /// Predicted distances (m) of two configurations in one evaluation of a two-row plan (the
    /// infer stage's sample and its extrapolation to the prediction horizon).
    pub fn predict_pair(&self, rows: [RawInput<'_>; 2]) -> Result<[f64; 2], NeuralError> {
        let mut features = [0f32; 2 * MAX_FEATURES];
        let n = self.signature.encoding.features();
        let (a, b) = features.split_at_mut(n);
        self.signature.encoding.encode(rows[0], a)?;
        self.signature.encoding.encode(rows[1], &mut b[..n])?;
        self.predict_encoded_pair(&features[..2 * n])
    }

    /// Predicted distances (m) of up to [`PAIR_ROWS`] configurations in one evaluation of the
    /// N-arm plan (the rows beyond `rows.len()` are zeros, their outputs dropped), into `out`.
    pub fn predict_rows(&self, rows: &[RawInput<'_>], out: &mut [f64]) -> Result<(), NeuralError> {
        let n = self.signature.encoding.features();
        if rows.len() > PAIR_ROWS || out.len() != rows.len() {
            return Err(NeuralError::FeatureCount {
                expected: PAIR_ROWS.min(out.len()),
                got: rows.len(),
            });
        }
        let mut features = [0f32; PAIR_ROWS * MAX_FEATURES];
        for (row, f) in rows.iter().zip(features.chunks_exact_mut(n)) {
            self.signature.encoding.encode(*row, f)?;
        }
        let input = Tensor::from_shape(&[PAIR_ROWS, n], &features[..PAIR_ROWS * n])
            .map_err(|e| self.tract_err(e))?;
        let mut state = self
            .pairs
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        let outputs = state
            .run(tvec!(input.into()))
            .map_err(|e| self.tract_err(e))?;
        let raw = first_output(&outputs).map_err(|e| self.tract_err(e))?;
        for (o, &r) in out.iter_mut().zip(raw.iter()) {
            *o = self.finish(r)?;
        }
        Ok(())
    }

    /// Predicted distances (m) of two rows of already encoded features (two-row plan).
    pub fn predict_encoded_pair(&self, features: &[f32]) -> Result<[f64; 2], NeuralError> {
        let n = self.signature.encoding.features();
        if features.len() != 2 * n {
            return Err(NeuralError::FeatureCount {
                expected: 2 * n,
                got: features.len(),
            });
        }
        let input = Tensor::from_shape(&[2, n], features).map_err(|e| self.tract_err(e))?;
        let mut state = self
            .pair
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        let outputs = state
            .run(tvec!(input.into()))
            .map_err(|e| self.tract_err(e))?;
        let out = first_output(&outputs).map_err(|e| self.tract_err(e))?;
        if out.len() < 2 {
            return Err(NeuralError::FeatureCount {
                expected: 2,
                got: out.len(),
            });
        }
        Ok([self.finish(out[0])?, self.finish(out[1])?])
    }

    /// Predicted distance (m) of one row of already encoded features (single-sample plan).
    pub fn predict_encoded(&self, features: &[f32]) -> Result<f64, NeuralError> {
        let n = self.signature.encoding.features();
        if features.len() != n {
            return Err(NeuralError::FeatureCount {
                expected: n,
                got: features.len(),
            });
        }
        let input = Tensor::from_shape(&[1, n], features).map_err(|e| self.tract_err(e))?;
        let mut state = self
            .single
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        let outputs = state
            .run(tvec!(input.into()))
            .map_err(|e| self.tract_err(e))?;
        self.finish(first_output(&outputs).map_err(|e| self.tract_err(e))?[0])
    }

    /// Predicted distances of many rows of encoded features (`rows * features` numbers),
    /// written to `out` (one per row).
    pub fn predict_features(&self, features: &[f32], out: &mut [f64]) -> Result<(), NeuralError> {
        let n = self.signature.encoding.features();
        assert_eq!(
            features.len(),
            out.len() * n,
            "one output per row of features"
        );
        let mut padded = vec![0f32; BATCH_ROWS * n];
        for (chunk, out) in features
            .chunks(BATCH_ROWS * n)
            .zip(out.chunks_mut(BATCH_ROWS))
        {
            let raw = if chunk.len() == padded.len() {
                self.run(&self.batch, BATCH_ROWS, chunk)?
            } else {
                padded[..chunk.len()].copy_from_slice(chunk);
                padded[chunk.len()..].fill(0.0);
                self.run(&self.batch, BATCH_ROWS, &padded)?
            };
            for (o, &r) in out.iter_mut().zip(&raw) {
                *o = self.finish(r)?;
            }
        }
        Ok(())
    }

    /// Predicted distances of raw rows in the CSV order (`RAW_COLUMNS` numbers each), on
    /// `threads` threads. Fails on the first row that cannot be encoded, naming it.
    pub fn predict_raw_rows(
        &self,
        raw: &[f64],
        out: &mut [f64],
        threads: usize,
    ) -> Result<(), NeuralError> {
        assert_eq!(raw.len(), out.len() * RAW_COLUMNS, "one output per raw row");
        let encoding = self.signature.encoding;
        let n = encoding.features();
        let per = out.len().div_ceil(threads.max(1)).max(BATCH_ROWS);
        std::thread::scope(|s| {
            let jobs: Vec<_> = raw
                .chunks(per * RAW_COLUMNS)
                .zip(out.chunks_mut(per))
                .enumerate()
                .map(|(t, (raw, out))| {
                    s.spawn(move || -> Result<(), NeuralError> {
                        let mut features = vec![0f32; BATCH_ROWS * n];
                        for (c, (raw, out)) in raw
                            .chunks(BATCH_ROWS * RAW_COLUMNS)
                            .zip(out.chunks_mut(BATCH_ROWS))
                            .enumerate()
                        {
                            for (i, (row, f)) in raw
                                .chunks_exact(RAW_COLUMNS)
                                .zip(features.chunks_exact_mut(n))
                                .enumerate()
                            {
                                encoding
                                    .encode_row(row.try_into().unwrap(), f)
                                    .map_err(|e| NeuralError::Row {
                                        row: t * per + c * BATCH_ROWS + i,
                                        source: Box::new(e),
                                    })?;
                            }
                            self.predict_features(&features[..out.len() * n], out)?;
                        }
                        Ok(())
                    })
                })
                .collect();
            jobs.into_iter()
                .try_for_each(|j| j.join().expect("prediction thread panicked"))
        })
    }

    fn run(&self, plan: &Plan, rows: usize, features: &[f32]) -> Result<Vec<f32>, NeuralError> {
        let n = self.signature.encoding.features();
        let input = Tensor::from_shape(&[rows, n], features).map_err(|e| self.tract_err(e))?;
        let outputs = plan
            .run(tvec!(input.into()))
            .map_err(|e| self.tract_err(e))?;
        Ok(first_output(&outputs)
            .map_err(|e| self.tract_err(e))?
            .to_vec())
    }

    fn tract_err(&self, e: TractError) -> NeuralError {
        NeuralError::Tract {
            path: self.path.clone(),
            message: format!("{e:#}"),
        }
    }

    fn finish(&self, raw: f32) -> Result<f64, NeuralError> {
        if raw.is_finite() {
            Ok(self.signature.scale_output(raw))
        } else {
            Err(NeuralError::InvalidOutput(raw))
        }
    }
}

fn first_output(outputs: &[TValue]) -> TractResult<&[f32]> {
    outputs[0].try_as_plain_ram()?.as_slice::<f32>()
}

/// Compares the graph's declared input/output (rank, feature count, output width; the batch
/// axis may be 1 or symbolic) with the card.
fn check_declared_shapes(
    path: &Path,
    proto: &tract_onnx::pb::ModelProto,
    sig: &Signature,
) -> Result<(), NeuralError> {
    let mismatch = |message: String| NeuralError::SignatureMismatch {
        path: path.to_path_buf(),
        message,
    };
    let graph = proto
        .graph
        .as_ref()
        .ok_or_else(|| mismatch("the file holds no graph".into()))?;
    let initializers: Vec<&str> = graph.initializer.iter().map(|i| i.name.as_str()).collect();
    let inputs: Vec<_> = graph
        .input
        .iter()
        .filter(|i| !initializers.contains(&i.name.as_str()))
        .collect();
    if inputs.len() != 1 || graph.output.len() != 1 {
        return Err(mismatch(format!(
            "expected one input and one output, found {} and {}",
            inputs.len(),
            graph.output.len()
        )));
    }
    let check = |what: &str, value: &tract_onnx::pb::ValueInfoProto, expected: [usize; 2]| {
        let dims = declared_dims(value);
        let ok = dims.len() == 2
            && matches!(dims[0], None | Some(1))
            && dims[1] == Some(expected[1] as i64);
        if ok {
            Ok(())
        } else {
            Err(mismatch(format!(
                "{what} {:?} is declared as {}, the card says {:?} (encoding {})",
                value.name,
                show_dims(&dims),
                expected,
                sig.encoding
            )))
        }
    };
    check("input", inputs[0], sig.input_shape)?;
    check("output", &graph.output[0], sig.output_shape)
}

/// Declared dimensions of a tensor value: `None` for a symbolic or unknown axis.
fn declared_dims(value: &tract_onnx::pb::ValueInfoProto) -> Vec<Option<i64>> {
    use tract_onnx::pb::tensor_shape_proto::dimension::Value;
    use tract_onnx::pb::type_proto::Value as TypeValue;
    let Some(TypeValue::TensorType(t)) = value.r#type.as_ref().and_then(|t| t.value.as_ref())
    else {
        return vec![];
    };
    let Some(shape) = &t.shape else {
        return vec![];
    };
    shape
        .dim
        .iter()
        .map(|d| match &d.value {
            Some(Value::DimValue(v)) => Some(*v),
            _ => None,
        })
        .collect()
}

fn show_dims(dims: &[Option<i64>]) -> String {
    let parts: Vec<String> = dims
        .iter()
        .map(|d| d.map_or("batch".to_string(), |v| v.to_string()))
        .collect();
    format!("[{}]", parts.join(", "))
}
