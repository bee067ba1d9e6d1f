//! The shipped model against its card and against PyTorch (the fixture written by
//! scripts/train.py next to the model: raw inputs, their features, PyTorch's outputs).

use clearance_neural::encoding::{split_row, RAW_COLUMNS};
use clearance_neural::{Model, NeuralError, Signature, DEFAULT_MODEL};
use std::path::PathBuf;

fn shipped() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(DEFAULT_MODEL)
}

struct Fixture {
    encoding: String,
    inputs: Vec<[f64; RAW_COLUMNS]>,
    features: Vec<Vec<f32>>,
    pytorch_m: Vec<f64>,
}

fn fixture() -> Fixture {
    let path = shipped().with_extension("parity.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let rows = |key: &str| -> Vec<Vec<f64>> {
        v[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                r.as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect()
            })
            .collect()
    };
    Fixture {
        encoding: v["encoding"].as_str().unwrap().to_string(),
        inputs: rows("inputs")
            .into_iter()
            .map(|r| r.try_into().unwrap())
            .collect(),
        features: rows("features")
            .into_iter()
            .map(|r| r.into_iter().map(|x| x as f32).collect())
            .collect(),
        pytorch_m: v["pytorch_m"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect(),
    }
}

#[test]
fn rust_encoding_matches_the_training_features() {
    let model = Model::load(shipped()).unwrap();
    let fx = fixture();
    let encoding = model.signature().encoding;
    assert_eq!(encoding.name(), fx.encoding);
    let mut out = vec![0f32; encoding.features()];
    for (raw, expected) in fx.inputs.iter().zip(&fx.features) {
        encoding.encode_row(raw, &mut out).unwrap();
        for (a, b) in out.iter().zip(expected) {
            assert!((a - b).abs() <= 1e-6 * b.abs().max(1.0), "{a} vs {b}");
        }
    }
}

#[test]
fn tract_matches_pytorch_single_and_batch() {
    let model = Model::load(shipped()).unwrap();
    let fx = fixture();
    let n = model.signature().encoding.features();
    let mut features = Vec::new();
    for (raw, &expected) in fx.inputs.iter().zip(&fx.pytorch_m) {
        let (base, q1, q2) = split_row(raw);
        let got = model.predict(&q1, &q2, &base).unwrap();
        assert!(
            (got - expected).abs() < 1e-4,
            "tract {got} m vs PyTorch {expected} m"
        );
        let mut f = vec![0f32; n];
        model.signature().encoding.encode_row(raw, &mut f).unwrap();
        features.extend(f);
    }
    // More rows than one batch, so that padding of the last chunk is exercised too.
    let repeat = 5;
    let features: Vec<f32> = (0..repeat).flat_map(|_| features.iter().copied()).collect();
    let mut out = vec![0.0; fx.inputs.len() * repeat];
    model.predict_features(&features, &mut out).unwrap();
    for (got, expected) in out.iter().zip(fx.pytorch_m.iter().cycle()) {
        assert!((got - expected).abs() < 1e-4, "batch {got} vs {expected}");
    }
}

/// The two-row plan (the infer stage's sample and its extrapolation in one call) gives each row
/// what PyTorch gives it, whichever row it is in.
#[test]
fn tract_pair_matches_pytorch_in_either_row() {
    let model = Model::load(shipped()).unwrap();
    let fx = fixture();
    for (i, (raw, &expected)) in fx.inputs.iter().zip(&fx.pytorch_m).enumerate() {
        let j = (i + 1) % fx.inputs.len();
        let (base_a, q1a, q2a) = split_row(raw);
        let (base_b, q1b, q2b) = split_row(&fx.inputs[j]);
        let a = clearance_neural::RawInput {
            q1: &q1a,
            q2: &q2a,
            base: &base_a,
        };
        let b = clearance_neural::RawInput {
            q1: &q1b,
            q2: &q2b,
            base: &base_b,
        };
        let [got_a, got_b] = model.predict_pair([a, b]).unwrap();
        assert!(
            (got_a - expected).abs() < 1e-4,
            "row 0: {got_a} vs {expected}"
        );
        assert!(
            (got_b - fx.pytorch_m[j]).abs() < 1e-4,
            "row 1: {got_b} vs {}",
            fx.pytorch_m[j]
        );
        let [swapped_b, swapped_a] = model.predict_pair([b, a]).unwrap();
        assert!((swapped_a - got_a).abs() < 1e-5 && (swapped_b - got_b).abs() < 1e-5);
    }
    let (base, mut q1, q2) = split_row(&fx.inputs[0]);
    let good = split_row(&fx.inputs[1]);
    q1[0] = f64::NAN;
    let bad = clearance_neural::RawInput {
        q1: &q1,
        q2: &q2,
        base: &base,
    };
    let ok = clearance_neural::RawInput {
        q1: &good.1,
        q2: &good.2,
        base: &good.0,
    };
    assert!(matches!(
        model.predict_pair([ok, bad]),
        Err(NeuralError::InvalidInput { .. })
    ));
}

#[test]
fn card_thresholds_are_sane() {
    let sig = Signature::load(&Signature::card_path(&shipped())).unwrap();
    assert_eq!(sig.quantity, "axis_distance_m");
    assert_eq!(sig.paper_threshold_m, 0.2);
    // Recall 99.9% needs a threshold at or above the paper's 0.2 m for an unbiased model.
    assert!(sig.safety_threshold_m >= 0.2 && sig.safety_threshold_m < 0.5);
}

#[test]
fn nan_input_is_rejected_not_predicted() {
    let model = Model::load(shipped()).unwrap();
    let (base, mut q1, q2) = split_row(&fixture().inputs[0]);
    q1[2] = f64::NAN;
    let err = model.predict(&q1, &q2, &base).unwrap_err();
    assert!(matches!(err, NeuralError::InvalidInput { .. }), "{err}");
    assert!(err.to_string().contains("r1_q3"), "{err}");
}

#[test]
fn card_that_disagrees_with_the_network_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let onnx = dir.path().join("m.onnx");
    std::fs::copy(shipped(), &onnx).unwrap();
    let card = std::fs::read_to_string(Signature::card_path(&shipped())).unwrap();
    let sig = Signature::parse(&card).unwrap();
    // Claim another encoding with another feature count than the network's.
    let other = if sig.encoding.features() == 48 {
        ("fkpoints48", "sincos14+base", 33)
    } else {
        (sig.encoding.name(), "fkpoints48", 48)
    };
    let lie = card
        .replace(
            &format!("encoding = \"{}\"", other.0),
            &format!("encoding = \"{}\"", other.1),
        )
        .replace(
            &format!("shape = [1, {}]", sig.encoding.features()),
            &format!("shape = [1, {}]", other.2),
        );
    std::fs::write(dir.path().join("m.toml"), lie).unwrap();
    let err = Model::load(&onnx).unwrap_err();
    assert!(
        matches!(err, NeuralError::SignatureMismatch { .. }),
        "{err}"
    );
    assert!(err.to_string().contains("declared as [batch,"), "{err}");
}

#[test]
fn missing_card_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let onnx = dir.path().join("lonely.onnx");
    std::fs::copy(shipped(), &onnx).unwrap();
    let err = Model::load(&onnx).unwrap_err();
    assert!(err.to_string().contains("lonely.toml"), "{err}");
}
