//! The predictive warning: `predicted_below` from the distance rates over the stopping horizon,
//! property-tested like the rest of the policy (it only raises, same hysteresis and hold, the
//! same final states whichever estimate came first) plus its exact timing on a linear approach.

use clearance_alert::{
    replay, AlertConfig, AlertState, NeuralInput, OfflineSample, Policy, RateInput, Reasons,
};
use proptest::prelude::*;
use std::collections::BTreeMap;

mod common;
use common::{sample as input, MS};

fn rate(axis_m_s: f64) -> Option<RateInput> {
    Some(RateInput {
        axis_m_s,
        surface_m_s: axis_m_s,
    })
}

fn config(horizon_ms: u64) -> AlertConfig {
    AlertConfig {
        use_neural: false,
        horizon_ms,
        ..AlertConfig::default()
    }
}

/// A linear approach at `speed` m/s from 0.6003 m sampled at 1 kHz: (seq, axis, rate). (The
/// 0.3 mm keep the crossings off exact sample instants.)
fn approach(speed: f64) -> Vec<(u64, f64, f64)> {
    (1..=1000)
        .map(|seq| (seq, 0.6003 - speed * seq as f64 / 1000.0, -speed))
        .collect()
}

/// The first seq decided WARNING or above.
fn first_warning(cfg: &AlertConfig, samples: &[(u64, f64, f64)]) -> Option<u64> {
    let mut p = Policy::new(cfg.clone(), 0);
    for &(seq, axis, r) in samples {
        let d = p.on_analytical_with_rate(input(seq, axis), rate(r), seq * MS);
        if d.state >= AlertState::Warning && seq > 1 {
            // seq 1 is still the start-up FAULT's first sample: the warning counts once the
            // start-up hold is over (the hold is 200 samples; the approach starts far away).
            if d.reasons.intersects(Reasons::WARNING_MASK) {
                return Some(seq);
            }
        }
    }
    None
}

#[test]
fn the_prediction_warns_one_horizon_earlier_on_a_linear_approach() {
    let cfg = AlertConfig {
        fault_hold_samples: 1,
        ..config(160)
    };
    // 0.5 m/s: the plain warning at 0.2 m is reached after 0.8 s; the predictive one when
    // axis - 0.5 x 0.16 < 0.2, i.e. 0.16 s (one horizon) earlier.
    let plain = first_warning(&config(0), &approach(0.5)).unwrap();
    let predictive = first_warning(&cfg, &approach(0.5)).unwrap();
    assert_eq!(plain, 801);
    assert_eq!(predictive, 641);
    // The decision says why, with the prediction and the time to the threshold.
    let mut p = Policy::new(cfg.clone(), 0);
    let mut d = None;
    for &(seq, axis, r) in &approach(0.5)[..641] {
        d = Some(p.on_analytical_with_rate(input(seq, axis), rate(r), seq * MS));
    }
    let d = d.unwrap();
    assert_eq!(d.state, AlertState::Warning);
    assert_eq!(d.active, Reasons::PREDICTED_BELOW);
    let pred = d.prediction.unwrap();
    assert!((pred.predicted_axis_m - (d.axis_m - 0.08)).abs() < 1e-12);
    assert!((pred.time_to_threshold_s - (d.axis_m - 0.2) / 0.5).abs() < 1e-12);
    assert!(pred.time_to_threshold_s < 0.16 && pred.time_to_threshold_s > 0.15);
    let log = p.take_transitions();
    let last = log.last().unwrap();
    assert_eq!(last.reasons, vec!["predicted_below"]);
    assert_eq!(last.time_to_threshold_s, Some(pred.time_to_threshold_s));
    assert_eq!(last.predicted_axis_m, Some(pred.predicted_axis_m));
}

#[test]
fn receding_arms_are_not_predicted_below_and_clear_with_hysteresis_and_hold() {
    let cfg = AlertConfig {
        fault_hold_samples: 1,
        hold_samples: 50,
        ..config(160)
    };
    let mut p = Policy::new(cfg, 0);
    // At 0.25 m closing at 0.5 m/s: predicted 0.17 m: WARNING.
    let d = p.on_analytical_with_rate(input(1, 0.25), rate(-0.5), MS);
    assert!(d.active.contains(Reasons::PREDICTED_BELOW), "{d:?}");
    // Still closing but slower: predicted 0.21 m, inside the hysteresis band (< 0.22): held.
    let d = p.on_analytical_with_rate(input(2, 0.25), rate(-0.25), 2 * MS);
    assert!(d.active.contains(Reasons::PREDICTED_BELOW));
    // Receding: predicted 0.33 m: the reason clears, the state is held for hold_samples.
    let mut seq = 3;
    let d = p.on_analytical_with_rate(input(seq, 0.25), rate(0.5), seq * MS);
    assert!(!d.active.contains(Reasons::PREDICTED_BELOW));
    assert_eq!(d.state, AlertState::Warning, "held");
    for _ in 0..48 {
        seq += 1;
        let d = p.on_analytical_with_rate(input(seq, 0.25), rate(0.5), seq * MS);
        assert_eq!(d.state, AlertState::Warning, "seq {seq}");
    }
    seq += 1;
    let d = p.on_analytical_with_rate(input(seq, 0.25), rate(0.5), seq * MS);
    assert_eq!(d.state, AlertState::Safe);
    // Below the threshold and receding: still WARNING (axis_below): the prediction never lowers.
    seq += 1;
    let d = p.on_analytical_with_rate(input(seq, 0.15), rate(2.0), seq * MS);
    assert_eq!(d.state, AlertState::Warning);
    assert_eq!(d.active, Reasons::AXIS_BELOW);
}

#[test]
fn missing_rates_are_a_notice_or_a_fault_where_required() {
    for required in [false, true] {
        let cfg = AlertConfig {
            fault_hold_samples: 3,
            prediction_required: required,
            ..config(160)
        };
        let mut p = Policy::new(cfg, 0);
        for seq in 1..=5 {
            p.on_analytical_with_rate(input(seq, 0.5), rate(0.0), seq * MS);
        }
        assert_eq!(p.state(), AlertState::Safe);
        let d = p.on_analytical_with_rate(input(6, 0.5), None, 6 * MS);
        let nan = p.on_analytical_with_rate(input(7, 0.5), rate(f64::NAN), 7 * MS);
        for d in [d, nan] {
            assert_eq!(d.prediction, None);
            if required {
                assert_eq!(d.state, AlertState::Fault);
                assert!(d.active.contains(Reasons::PREDICTION_MISSING));
            } else {
                assert_eq!(d.state, AlertState::Safe);
                assert_eq!(d.active, Reasons::PREDICTION_UNAVAILABLE);
            }
        }
        assert_eq!(p.counters().prediction_unavailable, 2);
        // Rates again: a required prediction's FAULT needs fault_hold fresh samples to clear.
        let states: Vec<AlertState> = (8..=10)
            .map(|seq| {
                p.on_analytical_with_rate(input(seq, 0.5), rate(0.0), seq * MS)
                    .state
            })
            .collect();
        if required {
            assert_eq!(
                states,
                [AlertState::Fault, AlertState::Fault, AlertState::Safe]
            );
        } else {
            assert!(states.iter().all(|s| *s == AlertState::Safe));
        }
    }
    // Horizon 0: no prediction, nothing said about it.
    let mut p = Policy::new(
        AlertConfig {
            fault_hold_samples: 1,
            ..config(0)
        },
        0,
    );
    let d = p.on_analytical_with_rate(input(1, 0.5), None, MS);
    assert_eq!(
        (d.state, d.active, d.prediction),
        (AlertState::Safe, Reasons::NONE, None)
    );
    // Invalid data is already a FAULT for its own reason: not also counted as no prediction.
    let mut p = Policy::new(config(160), 0);
    let mut bad = input(1, 0.5);
    bad.valid = false;
    let d = p.on_analytical_with_rate(bad, rate(-1.0), MS);
    assert!(d.active.contains(Reasons::INVALID_DATA));
    assert!(!d
        .active
        .intersects(Reasons::PREDICTION_UNAVAILABLE | Reasons::PREDICTED_BELOW));
}

#[test]
fn the_surface_prediction_counts_where_the_surface_has_a_threshold() {
    let cfg = AlertConfig {
        fault_hold_samples: 1,
        warn_surface_m: Some(0.05),
        ..config(100)
    };
    let mut p = Policy::new(cfg, 0);
    // Axis 0.40 m closing at 1 m/s: predicted 0.30 (clear); surface 0.12 closing at 1 m/s:
    // predicted 0.02 < 0.05.
    let mut a = input(1, 0.4);
    a.surface_m = 0.12;
    let d = p.on_analytical_with_rate(
        a,
        Some(RateInput {
            axis_m_s: -1.0,
            surface_m_s: -1.0,
        }),
        MS,
    );
    assert_eq!(d.active, Reasons::PREDICTED_BELOW);
}

type Sample = (f64, f64, Option<f64>, bool, bool);

/// Random streams: axis distance, its rate, an optional neural estimate, whether the rates are
/// there, and whether the neural estimate comes first.
fn samples() -> impl Strategy<Value = Vec<Sample>> {
    prop::collection::vec(
        (
            0.0f64..0.6,
            -2.0f64..2.0,
            prop::option::weighted(0.9, 0.0f64..0.6),
            prop::bool::weighted(0.95),
            any::<bool>(),
        ),
        1..300,
    )
}

fn offline(samples: &[Sample]) -> Vec<OfflineSample> {
    samples
        .iter()
        .enumerate()
        .map(|(i, &(axis, r, nn, has_rate, _))| {
            let seq = i as u64 + 1;
            OfflineSample {
                analytical: input(seq, axis),
                neural: nn.map(|d| NeuralInput {
                    seq,
                    t_acquired_ns: seq * MS,
                    distance_m: d,
                    valid: true,
                    extrapolated: None,
                    pairs: clearance_alert::NeuralPairs::NONE,
                }),
                t_ns: seq * MS + 100_000,
                rate: if has_rate { rate(r) } else { None },
                mesh: None,
            }
        })
        .collect()
}

fn fused(hold: u32, horizon_ms: u64) -> AlertConfig {
    AlertConfig {
        use_neural: true,
        hold_samples: hold,
        fault_hold_samples: 3,
        neural_miss_limit: 10,
        disagreement_samples: 5,
        horizon_ms,
        ..AlertConfig::default()
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// The prediction only ever raises: every decision with it is at least the decision of the
    /// same stream without it (horizon 0), and WARNING is the most it adds on its own.
    #[test]
    fn prediction_only_raises(s in samples(), hold in 0u32..30, horizon in 1u64..500) {
        let stream = offline(&s);
        let (with, _) = replay(&fused(hold, horizon), &stream);
        let (without, _) = replay(&fused(hold, 0), &stream);
        for (w, wo) in with.iter().zip(&without) {
            prop_assert!(w.state >= wo.state, "seq {}: {:?} < {:?}", w.seq, w.state, wo.state);
            if w.state == AlertState::Fault {
                prop_assert_eq!(wo.state, AlertState::Fault, "the prediction alone never faults");
            }
        }
    }

    /// predicted_below is set exactly when the predicted distance is below the threshold, or
    /// within the hysteresis band after it was.
    #[test]
    fn predicted_below_follows_the_prediction_with_hysteresis(s in samples(), horizon in 1u64..500) {
        let cfg = fused(0, horizon);
        let (decisions, _) = replay(&cfg, &offline(&s));
        let mut was = false;
        for d in &decisions {
            let now = d.active.contains(Reasons::PREDICTED_BELOW);
            match d.prediction {
                Some(p) if !d.active.contains(Reasons::INVALID_DATA) => {
                    let expected = p.predicted_axis_m < cfg.warn_axis_m
                        || (was && p.predicted_axis_m < cfg.clear_axis_m);
                    prop_assert_eq!(now, expected, "{:?}", d);
                    let h = horizon as f64 / 1000.0;
                    prop_assert!((p.predicted_axis_m - (d.axis_m + p.axis_rate_m_s * h).max(0.0)).abs() < 1e-12);
                }
                _ => prop_assert!(!now),
            }
            was = now;
        }
    }

    /// Whatever order the two estimates of a seq arrive in, the final states per seq with the
    /// prediction equal the offline replay's.
    #[test]
    fn live_order_does_not_change_the_final_states_with_prediction(s in samples(), hold in 0u32..20) {
        let cfg = fused(hold, 160);
        let stream = offline(&s);
        let (offline_decisions, offline_log) = replay(&cfg, &stream);
        let (last, transitions) = common::live(&cfg, &stream, s.iter().map(|x| x.4));
        let offline_states: BTreeMap<u64, AlertState> =
            offline_decisions.iter().map(|d| (d.seq, d.state)).collect();
        prop_assert_eq!(last, offline_states);
        let key = |t: &clearance_alert::Transition| (t.seq, t.from, t.to, t.reason_bits);
        prop_assert_eq!(
            transitions.iter().map(key).collect::<Vec<_>>(),
            offline_log.iter().map(key).collect::<Vec<_>>()
        );
    }
}
