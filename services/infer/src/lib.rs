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
//! extrapolate = true                    # also the network's own prediction at [alert] horizon_ms
//! ```
//!
//! The neural prediction (docs/prediction.md, "The neural prediction"): with valid joint
//! velocities the network is evaluated on the sample and on the extrapolated configuration
//! `q + q_dot x horizon` ([`extrapolate`]; limited joints held at their limits) in one call of a
//! two-row plan, and NeuralClearance carries both (`predicted_m`, `extrapolated_m` with its
//! `horizon_ms`). The horizon is the alert's `[alert] horizon_ms` (0: no extrapolation), read
//! from the same file, so the two stages cannot disagree on it.
//!
//! Anticipation (docs/pipeline.md): asleep for a millisecond between samples, the network's
//! weights (650 kB) leave the caches of a VM's core and one estimate takes about 85 us instead of
//! 24 us, plus the wake-up of a halted vCPU. With `anticipate_lead_us` the stage runs warm for the
//! sample that matters, at the price of one more network evaluation per sample and the polling.

use clearance_kinematics::{wrap_angle, ArmsConfig, BasePose, JOINTS, JOINT_LIMITS};
use clearance_messages::arm_state::flags as arm_flags;
use clearance_messages::geometry::VALID;
use clearance_messages::neural::EXTRAPOLATED_VALID;
use clearance_messages::{
    fixed_str, pair_count, reason, ArmState, NeuralClearance, Stage as StageId, MAX_ARMS, PAIRS,
};
use clearance_neural::{Model, RawInput, Signature};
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

/// The configuration `horizon_s` ahead at the sample's joint velocities: `q + q_dot x
/// horizon_s`, each limited joint (wrapped into [-pi, pi)) held at its limit, where the arm
/// stops; continuous joints are not wrapped (the encodings are periodic).
pub fn extrapolate<const N: usize>(q: &[f64; N], dq: &[f64; N], horizon_s: f64) -> [f64; N] {
    std::array::from_fn(|j| match JOINT_LIMITS[j % JOINTS] {
        Some(limit) => (wrap_angle(q[j]) + dq[j] * horizon_s).clamp(-limit, limit),
        None => q[j] + dq[j] * horizon_s,
    })
}

/// How the two configurations of a sample are evaluated (docs/prediction.md measures both).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PairEvaluation {
    /// One call of a two-row plan.
    Batched,
    /// Two calls of the single-row plan.
    Separate,
}

/// The cheaper of the two, as measured with tract on the shipped model (docs/prediction.md).
pub const PAIR_EVALUATION: PairEvaluation = PairEvaluation::Batched;

pub struct InferStage {
    model: Model,
    /// The horizon of the extrapolated estimate (ms); 0 = none computed.
    horizon_ms: u32,
    pair: PairEvaluation,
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
            horizon_ms: if cfg.extrapolate {
                clearance_alert::DEFAULT_HORIZON_MS as u32
            } else {
                0
            },
            pair: PAIR_EVALUATION,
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

    /// Extrapolate to this horizon (`[alert] horizon_ms`; 0 = no extrapolated estimate). Ignored
    /// (0) when `[infer] extrapolate = false`, which [`InferStage::load`] already applied.
    pub fn with_horizon_ms(mut self, horizon_ms: u64) -> Self {
        if self.horizon_ms != 0 {
            self.horizon_ms = horizon_ms.min(u64::from(u32::MAX)) as u32;
        }
        self
    }

    /// Evaluate the sample and its extrapolation this way (the cost benchmark compares both).
    pub fn with_pair_evaluation(mut self, pair: PairEvaluation) -> Self {
        self.pair = pair;
        self
    }

    pub fn horizon_ms(&self) -> u32 {
        self.horizon_ms
    }

    /// Both estimates of a valid sample: the current configuration and, when `ext` is given,
    /// the extrapolated one. A failure of the extrapolated row never costs the current
    /// estimate: it is then computed alone.
    fn evaluate(
        &self,
        s: &ArmState,
        ext: Option<&[f64; MAX_ARMS * JOINTS]>,
    ) -> (Result<f64, clearance_neural::NeuralError>, Option<f64>) {
        let (q1, q2, base) = (s.q1(), s.q2(), BasePose::from(s.base2()));
        let current = RawInput {
            q1: &q1,
            q2: &q2,
            base: &base,
        };
        let Some(ext) = ext else {
            return (self.model.predict(&q1, &q2, &base), None);
        };
        let e1: [f64; JOINTS] = ext[..JOINTS].try_into().expect("7 joints");
        let e2: [f64; JOINTS] = ext[JOINTS..2 * JOINTS].try_into().expect("7 joints");
        let ahead = RawInput {
            q1: &e1,
            q2: &e2,
            base: &base,
        };
        match self.pair {
            PairEvaluation::Batched => match self.model.predict_pair([current, ahead]) {
                Ok([d, e]) => (Ok(d), Some(e)),
                Err(_) => (self.model.predict(&q1, &q2, &base), None),
            },
            PairEvaluation::Separate => (
                self.model.predict(&q1, &q2, &base),
                self.model.predict(&e1, &e2, &base).ok(),
            ),
        }
    }

    pub fn model_id(&self) -> u64 {
        self.model_id
    }

    /// Every pair of three or four arms, each in its lower arm's frame (the model is two-arm:
    /// it sees arm j's base relative to arm i's), now and, with `ext`, at the horizon: all rows
    /// in one call of the N-arm plan. Per pair (PAIRS order): the estimate and the extrapolated.
    fn evaluate_pairs(
        &self,
        s: &ArmState,
        ext: Option<&[f64; MAX_ARMS * JOINTS]>,
    ) -> Result<[(f64, f64); clearance_messages::MAX_PAIRS], clearance_neural::NeuralError> {
        let n = s.arms();
        let pairs = pair_count(n);
        let config = |q: &[f64; MAX_ARMS * JOINTS]| {
            let mut c = ArmsConfig::new(n).expect("2 to 4 arms");
            for k in 0..n {
                c.set_joints(k, q[k * JOINTS..(k + 1) * JOINTS].try_into().expect("7"));
                if k > 0 {
                    c.set_base(k, &BasePose::from(s.bases[k]));
                }
            }
            c
        };
        let now = config(&s.q);
        let ahead = ext.map(config);
        let bases: [BasePose; clearance_messages::MAX_PAIRS] = std::array::from_fn(|p| {
            let (i, j) = PAIRS[p];
            if p < pairs {
                now.relative_base(i, j)
            } else {
                BasePose::IDENTITY
            }
        });
        let mut inputs = [clearance_neural::RawInput {
            q1: now.joints(0),
            q2: now.joints(1),
            base: &bases[0],
        }; clearance_neural::PAIR_ROWS];
        let mut used = 0;
        for (p, &(i, j)) in PAIRS[..pairs].iter().enumerate() {
            inputs[used] = clearance_neural::RawInput {
                q1: now.joints(i),
                q2: now.joints(j),
                base: &bases[p],
            };
            used += 1;
        }
        if let Some(a) = &ahead {
            for (p, &(i, j)) in PAIRS[..pairs].iter().enumerate() {
                inputs[used] = clearance_neural::RawInput {
                    q1: a.joints(i),
                    q2: a.joints(j),
                    base: &bases[p],
                };
                used += 1;
            }
        }
        let mut out = [f64::NAN; clearance_neural::PAIR_ROWS];
        self.model.predict_rows(&inputs[..used], &mut out[..used])?;
        Ok(std::array::from_fn(|p| {
            if p < pairs {
                let e = if ahead.is_some() {
                    out[pairs + p]
                } else {
                    f64::NAN
                };
                (out[p], e)
            } else {
                (f64::NAN, f64::NAN)
            }
        }))
    }

    /// The model refused a valid sample: MODEL_FAILED, counted, logged rate-limited (the
    /// first failure and then every 1000th).
    fn model_failed(
        &mut self,
        seq: u64,
        e: &clearance_neural::NeuralError,
        n: &mut NeuralClearance,
    ) {
        n.reason |= reason::MODEL_FAILED;
        self.failures += 1;
        if self.failures % 1000 == 1 {
            tracing::warn!(seq, failures = self.failures, "model failed: {e}");
        }
    }

    /// A valid sample of three or four arms: every pair's estimate, the minimum on top.
    fn process_arms(&mut self, s: &ArmState, n: &mut NeuralClearance) {
        let velocities_ok = s.flags & arm_flags::VELOCITIES_VALID != 0;
        let ext = (self.horizon_ms > 0 && velocities_ok)
            .then(|| extrapolate(&s.q, &s.dq, f64::from(self.horizon_ms) / 1000.0));
        let pairs = pair_count(s.arms());
        match self.evaluate_pairs(s, ext.as_ref()) {
            Ok(est) if est[..pairs].iter().all(|(d, _)| d.is_finite()) => {
                n.pair_count = pairs as u8;
                for (p, (d, e)) in est[..pairs].iter().enumerate() {
                    n.pair_predicted_m[p] = *d;
                    n.pair_extrapolated_m[p] = *e;
                }
                n.predicted_m = est[..pairs]
                    .iter()
                    .map(|x| x.0)
                    .fold(f64::INFINITY, f64::min);
                n.flags = VALID;
                if ext.is_some() && est[..pairs].iter().all(|(_, e)| e.is_finite()) {
                    n.extrapolated_m = est[..pairs]
                        .iter()
                        .map(|x| x.1)
                        .fold(f64::INFINITY, f64::min);
                    n.flags |= EXTRAPOLATED_VALID;
                }
            }
            Ok(_) => n.reason |= reason::MODEL_FAILED,
            Err(e) => self.model_failed(s.seq, &e, n),
        }
    }
}

impl Stage for InferStage {
    type In = ArmState;
    type Out = NeuralClearance;
    const STAGE: StageId = StageId::Infer;
    const INPUT: &'static str = clearance_messages::topics::INFER.input().name();
    const OUTPUT: &'static str = clearance_messages::topics::INFER.output().name();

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
        if s.arms() > 2 {
            self.process_arms(s, &mut n);
            return n;
        }
        // The velocities as validated (finite and plausible), or no extrapolation.
        let velocities_ok = s.flags & arm_flags::VELOCITIES_VALID != 0;
        let ext = (self.horizon_ms > 0 && velocities_ok)
            .then(|| extrapolate(&s.q, &s.dq, f64::from(self.horizon_ms) / 1000.0));
        let (current, ahead) = self.evaluate(s, ext.as_ref());
        match current {
            Ok(d) if d.is_finite() => {
                n.predicted_m = d;
                n.flags = VALID;
                n.pair_count = 1;
                n.pair_predicted_m[0] = d;
                if let Some(e) = ahead.filter(|e| e.is_finite()) {
                    n.extrapolated_m = e;
                    n.pair_extrapolated_m[0] = e;
                    n.flags |= EXTRAPOLATED_VALID;
                }
            }
            Ok(_) => n.reason |= reason::MODEL_FAILED,
            Err(e) => self.model_failed(s.seq, &e, &mut n),
        }
        n
    }

    fn anticipation(&self) -> Option<Anticipation> {
        self.anticipation
    }

    /// One evaluation on the latest input, result dropped: the weights and the code are in the
    /// caches when the next sample comes.
    fn warm_up(&mut self) {
        if let Some(s) = self.last_valid {
            let ext = (self.horizon_ms > 0).then_some(s.q);
            if s.arms() > 2 {
                std::hint::black_box(self.evaluate_pairs(&s, ext.as_ref()).ok());
                return;
            }
            let d = self.evaluate(&s, ext.as_ref());
            std::hint::black_box(d.0.ok());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extrapolation_is_q_plus_q_dot_times_the_horizon_held_at_the_limits() {
        let mut q = [0.0; 2 * JOINTS];
        let mut dq = [0.0; 2 * JOINTS];
        q[0] = 3.1; // continuous: not wrapped, not limited
        dq[0] = 1.0;
        q[1] = 2.2; // limited to 2.24: held there
        dq[1] = 1.0;
        q[8] = -1.0; // robot 2 joint 2, moving away from its limit
        dq[8] = 0.5;
        q[10] = 2.0 * std::f64::consts::PI + 0.1; // robot 2 joint 4, wrapped first
        dq[10] = -1.0;
        let e = extrapolate(&q, &dq, 0.16);
        assert!((e[0] - 3.26).abs() < 1e-12);
        assert_eq!(e[1], 2.24);
        assert!((e[8] - (-0.92)).abs() < 1e-12);
        assert!((e[10] - (0.1 - 0.16)).abs() < 1e-9);
        assert_eq!(extrapolate(&q, &[0.0; 14], 0.16)[3], q[3]);
    }

    #[test]
    fn the_config_default_model_is_the_shipped_one() {
        assert_eq!(
            clearance_config::stages::infer::DEFAULT_MODEL,
            clearance_neural::DEFAULT_MODEL
        );
    }
}
