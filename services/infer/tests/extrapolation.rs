//! The neural prediction of the infer stage: the network on `q + q_dot x horizon` beside the
//! network on `q`, both from one two-row evaluation, only with valid velocities.

use clearance_infer::{extrapolate, InferConfig, InferStage, PairEvaluation};
use clearance_kinematics::BasePose;
use clearance_messages::{reason, ArmState};
use clearance_runtime::Stage;
use clearance_scenario::Scenario;
use std::path::PathBuf;

fn stage(cfg: &InferConfig) -> InferStage {
    InferStage::load(cfg, &clearance_neural::default_model_path()).unwrap()
}

fn fast_approach() -> Vec<ArmState> {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/scenarios/fast_approach.toml");
    Scenario::load(&path).unwrap().run(1).collect()
}

#[test]
fn the_extrapolated_estimate_is_the_network_on_the_extrapolated_configuration() {
    let mut infer = stage(&InferConfig::default());
    assert_eq!(infer.horizon_ms(), 160, "the alert's default horizon");
    let model = clearance_neural::Model::load(clearance_neural::default_model_path()).unwrap();
    let states = fast_approach();
    let mut moving = 0;
    for s in states.iter().step_by(97) {
        let n = infer.process(s);
        assert!(n.is_valid());
        let e = n
            .extrapolated()
            .expect("valid velocities: an extrapolated estimate");
        let q = extrapolate(&s.q, &s.dq, 0.16);
        let q1: [f64; 7] = q[..7].try_into().unwrap();
        let q2: [f64; 7] = q[7..14].try_into().unwrap();
        let single = model
            .predict(&q1, &q2, &BasePose::from(s.bases[1]))
            .unwrap();
        let now = model
            .predict(&s.q1(), &s.q2(), &BasePose::from(s.bases[1]))
            .unwrap();
        // One batched call of two rows gives what two single calls give (float rounding aside).
        assert!((e - single).abs() < 1e-5, "seq {}: {e} vs {single}", s.seq);
        assert!((n.predicted_m - now).abs() < 1e-5);
        if s.dq.iter().any(|v| v.abs() > 0.1) {
            moving += 1;
            assert_ne!(
                e, n.predicted_m,
                "seq {}: moving arms, another configuration",
                s.seq
            );
        }
    }
    assert!(moving > 5, "{moving}");

    // The two ways of evaluating the pair agree.
    let mut separate =
        stage(&InferConfig::default()).with_pair_evaluation(PairEvaluation::Separate);
    for s in states.iter().step_by(501) {
        let (a, b) = (infer.process(s), separate.process(s));
        assert!((a.extrapolated_m - b.extrapolated_m).abs() < 1e-5);
        assert!((a.predicted_m - b.predicted_m).abs() < 1e-5);
    }
}

#[test]
fn no_extrapolation_without_valid_velocities_or_horizon() {
    let mut infer = stage(&InferConfig::default());
    let mut s = fast_approach()[1500];
    s.dq[3] = f64::NAN;
    s.validate(true);
    assert_eq!(s.reason, reason::VELOCITIES_INVALID);
    let n = infer.process(&s);
    assert!(
        n.is_valid(),
        "the distance estimate does not need the velocities"
    );
    assert!(n.predicted_m.is_finite());
    assert_eq!(n.extrapolated(), None);
    assert!(n.extrapolated_m.is_nan() && n.extrapolated().is_none());

    // Implausible velocities (beyond the Gen3's limits x the plausibility factor): the same.
    s.dq[3] = 30.0;
    s.validate(true);
    assert_eq!(infer.process(&s).extrapolated(), None);

    // Off by config, or by the alert's horizon 0.
    let mut s = fast_approach()[1500];
    s.validate(true);
    let off = InferConfig {
        extrapolate: false,
        ..InferConfig::default()
    };
    assert_eq!(
        stage(&off).with_horizon_ms(160).process(&s).extrapolated(),
        None
    );
    assert_eq!(
        stage(&InferConfig::default())
            .with_horizon_ms(0)
            .process(&s)
            .extrapolated(),
        None
    );
    // Another horizon: the network on the configuration that far ahead.
    let mut at_250 = stage(&InferConfig::default()).with_horizon_ms(250);
    assert_eq!(at_250.horizon_ms(), 250);
    let e = at_250
        .process(&s)
        .extrapolated()
        .expect("an extrapolated estimate");
    let q = extrapolate(&s.q, &s.dq, 0.25);
    let model = clearance_neural::Model::load(clearance_neural::default_model_path()).unwrap();
    let want = model
        .predict(
            &q[..7].try_into().unwrap(),
            &q[7..14].try_into().unwrap(),
            &clearance_kinematics::BasePose::from(s.bases[1]),
        )
        .unwrap();
    assert!((e - want).abs() < 1e-5, "{e} vs {want}");
}
