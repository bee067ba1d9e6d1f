//! The network's own prediction (infer's estimate at the extrapolated configuration
//! `q + q_dot x horizon`): `predicted_below` from the neural opinion, fused like the neural
//! distance. Property-tested like the analytical prediction: it only raises, it is never a FAULT
//! by itself, the reason follows it with its own hysteresis, and the final state of every seq
//! is the same whichever estimate arrived first.

use clearance_alert::{
    replay, AlertConfig, AlertState, NeuralInput, OfflineSample, Policy, RateInput, Reasons,
};
use proptest::prelude::*;
use std::collections::BTreeMap;

mod common;
use common::{sample as input, MS};

fn neural(seq: u64, d: f64, ext: Option<f64>) -> NeuralInput {
    NeuralInput {
        seq,
        t_acquired_ns: seq * MS,
        distance_m: d,
        valid: true,
        extrapolated: ext,
        pairs: clearance_alert::NeuralPairs::NONE,
    }
}

fn config(hold: u32, horizon_ms: u64) -> AlertConfig {
    AlertConfig {
        use_neural: true,
        hold_samples: hold,
        fault_hold_samples: 1,
        neural_miss_limit: 10,
        disagreement_samples: 5,
        horizon_ms,
        ..AlertConfig::default()
    }
}

/// One sample decided after its neural estimate came (the offline order).
fn decide(p: &mut Policy, seq: u64, axis: f64, n: NeuralInput) -> clearance_alert::Decision {
    p.on_neural(n, seq * MS);
    p.on_analytical_with_rate(
        input(seq, axis),
        Some(RateInput {
            axis_m_s: 0.0,
            surface_m_s: 0.0,
        }),
        seq * MS,
    )
}

#[test]
fn the_networks_prediction_warns_with_hysteresis_and_hold_and_never_lowers() {
    let mut p = Policy::new(config(3, 160), 0);
    // Far apart, not closing by the rates; the network's extrapolation says 0.25 m: SAFE.
    let d = decide(&mut p, 1, 0.5, neural(1, 0.5, Some(0.25)));
    assert_eq!(d.state, AlertState::Safe);
    assert_eq!(d.neural_predicted_m, Some(0.25));
    // The network predicts 0.19 m at the horizon: WARNING, predicted_below, nothing else.
    let d = decide(&mut p, 2, 0.5, neural(2, 0.5, Some(0.19)));
    assert_eq!(
        (d.state, d.active),
        (AlertState::Warning, Reasons::PREDICTED_BELOW)
    );
    let log = p.take_transitions();
    let t = log.last().unwrap();
    assert_eq!(t.reasons, vec!["predicted_below"]);
    assert_eq!(t.neural_predicted_m, Some(0.19));
    assert_eq!(
        t.predicted_axis_m,
        Some(0.5),
        "the analytical prediction is logged beside it"
    );
    // 0.21 m: inside the hysteresis band, still below.
    let d = decide(&mut p, 3, 0.5, neural(3, 0.5, Some(0.21)));
    assert_eq!(d.active, Reasons::PREDICTED_BELOW);
    // 0.23 m: clear; the state is held for hold_samples (3).
    let states: Vec<AlertState> = (4..=7)
        .map(|seq| decide(&mut p, seq, 0.5, neural(seq, 0.5, Some(0.23))).state)
        .collect();
    assert_eq!(
        states,
        [
            AlertState::Warning,
            AlertState::Warning,
            AlertState::Safe,
            AlertState::Safe
        ]
    );
    // 0.21 m after it cleared: above the warning level, so no warning (hysteresis).
    let d = decide(&mut p, 8, 0.5, neural(8, 0.5, Some(0.21)));
    assert_eq!(d.state, AlertState::Safe);
    // The arms below the threshold while the network predicts them apart: still WARNING.
    let d = decide(&mut p, 9, 0.15, neural(9, 0.15, Some(0.5)));
    assert_eq!(d.state, AlertState::Warning);
    assert!(d
        .active
        .contains(Reasons::AXIS_BELOW | Reasons::NEURAL_BELOW));
    assert_eq!(p.counters().neural_predictions, 9);
}

/// The network's prediction is for the alert's own horizon (both read `[alert] horizon_ms`):
/// nothing on the wire to compare. What is not a distance is not fused.
#[test]
fn a_prediction_that_is_not_a_distance_is_not_fused() {
    let mut p = Policy::new(config(0, 160), 0);
    for (seq, e) in [(1, f64::NAN), (2, -0.01), (3, f64::NEG_INFINITY)] {
        let d = decide(&mut p, seq, 0.5, neural(seq, 0.5, Some(e)));
        assert_eq!(
            (d.state, d.neural_predicted_m),
            (AlertState::Safe, None),
            "{e}"
        );
    }
    assert_eq!(p.counters().neural_predictions, 0);
    // Horizon 0: the prediction is off, the network's too.
    let mut p = Policy::new(config(0, 0), 0);
    let d = decide(&mut p, 1, 0.5, neural(1, 0.5, Some(0.05)));
    assert_eq!((d.state, d.neural_predicted_m), (AlertState::Safe, None));
    assert_eq!(p.counters().neural_predictions, 0);
}

#[test]
fn a_late_neural_prediction_raises_the_provisional_decision() {
    let mut p = Policy::new(config(0, 160), 0);
    let rate = Some(RateInput {
        axis_m_s: 0.0,
        surface_m_s: 0.0,
    });
    let d = p.on_analytical_with_rate(input(1, 0.5), rate, MS);
    assert!(d.provisional);
    assert_eq!(d.state, AlertState::Safe);
    let raised = p
        .on_neural(neural(1, 0.5, Some(0.1)), MS + 300_000)
        .unwrap();
    assert_eq!(raised.state, AlertState::Warning);
    assert_eq!(raised.active, Reasons::PREDICTED_BELOW);
    // A neural estimate beyond its budget is not fused: its prediction neither.
    let d = p.on_analytical_with_rate(input(2, 0.5), rate, 2 * MS);
    assert!(d.provisional);
    let late = 2 * MS + p.config().neural_budget_us * 1000 + 1;
    assert!(p.on_neural(neural(2, 0.5, Some(0.1)), late).is_none());
    assert_eq!(p.counters().neural_late, 1);
}

/// (axis, axis rate, the neural estimate and its extrapolation, rates present, neural first).
type Sample = (f64, f64, Option<(f64, Option<f64>)>, bool, bool);

fn samples() -> impl Strategy<Value = Vec<Sample>> {
    prop::collection::vec(
        (
            0.0f64..0.6,
            -2.0f64..2.0,
            prop::option::weighted(
                0.9,
                (0.0f64..0.6, prop::option::weighted(0.85, -0.05f64..0.6)),
            ),
            prop::bool::weighted(0.8),
            any::<bool>(),
        ),
        1..300,
    )
}

/// The stream, with the network's predictions (`with`) or without them.
fn offline(samples: &[Sample], with: bool) -> Vec<OfflineSample> {
    samples
        .iter()
        .enumerate()
        .map(|(i, &(axis, r, nn, has_rate, _))| {
            let seq = i as u64 + 1;
            OfflineSample {
                neural: nn.map(|(d, e)| neural(seq, d, e.filter(|_| with))),
                t_ns: seq * MS + 100_000,
                rate: has_rate.then_some(RateInput {
                    axis_m_s: r,
                    surface_m_s: r,
                }),
                ..OfflineSample::analytical(input(seq, axis))
            }
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// The network's prediction only ever raises: every decision with it is at least the
    /// decision of the same stream without it, and it never makes a FAULT by itself.
    #[test]
    fn the_networks_prediction_only_raises_and_never_faults(s in samples(), hold in 0u32..30) {
        let cfg = config(hold, 160);
        let (with, _) = replay(&cfg, &offline(&s, true));
        let (without, _) = replay(&cfg, &offline(&s, false));
        for (w, wo) in with.iter().zip(&without) {
            prop_assert!(w.state >= wo.state, "seq {}: {:?} < {:?}", w.seq, w.state, wo.state);
            prop_assert_eq!(
                w.state == AlertState::Fault,
                wo.state == AlertState::Fault,
                "seq {}: the network's prediction alone never makes or clears a FAULT", w.seq
            );
            prop_assert!(
                (w.active.0 & !Reasons::PREDICTED_BELOW.0) == (wo.active.0 & !Reasons::PREDICTED_BELOW.0),
                "seq {}: it adds predicted_below and nothing else ({:?} vs {:?})", w.seq, w.active, wo.active
            );
        }
    }

    /// Without the analytical prediction (no rates), predicted_below is exactly the network's:
    /// below the threshold, or within the hysteresis band after it was; a sample without a
    /// fused neural estimate leaves its latch alone.
    #[test]
    fn predicted_below_follows_the_networks_prediction_with_hysteresis(s in samples()) {
        let cfg = config(0, 160);
        let no_rates: Vec<Sample> = s.iter().map(|&(a, r, n, _, f)| (a, r, n, false, f)).collect();
        let (decisions, _) = replay(&cfg, &offline(&no_rates, true));
        let mut latch = false;
        for d in &decisions {
            prop_assert!(d.prediction.is_none());
            let now = d.active.contains(Reasons::PREDICTED_BELOW);
            if d.neural_m.is_some() {
                let expected = d.neural_predicted_m.is_some_and(|e| {
                    e < cfg.warn_axis_m || (latch && e < cfg.clear_axis_m)
                });
                prop_assert_eq!(now, expected, "{:?}", d);
                latch = expected;
            } else {
                prop_assert!(!now, "{:?}", d);
            }
        }
    }

    /// Whatever order the two estimates of a seq arrive in, the final states per seq with both
    /// predictions equal the offline replay's, and so do the transitions.
    #[test]
    fn live_order_does_not_change_the_final_states_with_the_networks_prediction(
        s in samples(),
        hold in 0u32..20,
    ) {
        let cfg = AlertConfig { fault_hold_samples: 3, ..config(hold, 160) };
        let stream = offline(&s, true);
        let (offline_decisions, offline_log) = replay(&cfg, &stream);
        let (last, transitions) = common::live(&cfg, &stream, s.iter().map(|x| x.4));
        let offline_states: BTreeMap<u64, AlertState> =
            offline_decisions.iter().map(|d| (d.seq, d.state)).collect();
        prop_assert_eq!(last, offline_states);
        let key = |t: &clearance_alert::Transition| (t.seq, t.from, t.to, t.reason_bits, t.neural_predicted_m.map(f64::to_bits));
        prop_assert_eq!(
            transitions.iter().map(key).collect::<Vec<_>>(),
            offline_log.iter().map(key).collect::<Vec<_>>()
        );
    }
}
