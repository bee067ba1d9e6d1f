//! Three and four arms: every pair judged with its own hysteresis, the decision naming the pair
//! (and its links) that raised it, an invalid arm named in a FAULT; one pair is today's policy.
//! Every rule is per pair: the axis and surface thresholds, the analytical prediction (each
//! pair from its own distance and rate), the mesh rule, the neural distance, the network's own
//! prediction and the disagreement between the two estimates.

mod common;

use clearance_alert::{
    bad_arms_words, pair_words, AlertConfig, AlertState, Decision, NeuralInput, NeuralPairs,
    PairInput, Policy, RateInput, Reasons,
};
use common::{config, sample, MS};

fn pair(arms: [u8; 2], axis: f64, links: [u8; 2]) -> PairInput {
    PairInput {
        arms,
        axis_m: axis,
        surface_m: axis - 0.15,
        links,
        ..PairInput::NONE
    }
}

/// Three pairs of three arms: `(1,2)`, `(1,3)`, `(2,3)` at these axis distances.
fn step(p: &mut Policy, seq: u64, d: [f64; 3]) -> clearance_alert::Decision {
    let pairs = [
        pair([1, 2], d[0], [7, 7]),
        pair([1, 3], d[1], [6, 7]),
        pair([2, 3], d[2], [5, 8]),
    ];
    p.set_pairs(&pairs, 0, 0);
    let min = d.iter().copied().fold(f64::INFINITY, f64::min);
    p.on_analytical(sample(seq, min), seq * MS + MS / 2)
}

#[test]
fn each_pair_has_its_own_hysteresis_and_the_decision_names_it() {
    let cfg = config();
    let (warn, clear) = (cfg.warn_axis_m, cfg.clear_axis_m);
    let mid = (warn + clear) / 2.0;
    let mut p = Policy::new(cfg.clone(), 0);
    let far = 1.0;
    // The start-up FAULT clears after the fault hold.
    let mut d = step(&mut p, 1, [far; 3]);
    for seq in 2..=5 {
        d = step(&mut p, seq, [far; 3]);
    }
    assert_eq!(d.state, AlertState::Safe);
    // Arms 1 and 3 below the threshold: WARNING about that pair and its links.
    let d = step(&mut p, 6, [far, warn - 0.01, far]);
    assert_eq!(d.state, AlertState::Warning);
    assert_eq!((d.arms, d.link_r1, d.link_r2), ([1, 3], 6, 7));
    assert_eq!(
        pair_words(d.arms, [d.link_r1, d.link_r2]),
        "arm 1 and arm 3, links 6 and 7"
    );
    // Pair (1,3) back inside its hysteresis band, pair (2,3) only there too: (2,3) never
    // latched, so only (1,3) keeps the warning, and the decision still names it although
    // (2,3) is now the closest.
    let d = step(&mut p, 7, [far, mid, mid - 0.001]);
    assert_eq!(d.state, AlertState::Warning);
    assert_eq!(d.arms, [1, 3]);
    // (1,3) clears; (2,3) in the band never warned: the hold runs out, SAFE, about the closest.
    let mut last = None;
    for seq in 8..=12 {
        last = Some(step(&mut p, seq, [far, far, mid - 0.001]));
    }
    let d = last.unwrap();
    assert_eq!(d.state, AlertState::Safe, "{d:?}");
    assert_eq!(d.arms, [2, 3], "SAFE names the closest pair");
    // The minimum alone would have latched: a two-arm policy on the minimum stays in WARNING
    // at seq 7..; the per-pair one does not confuse the pairs.
    let mut t = p.take_transitions();
    t.retain(|t| t.to == AlertState::Warning);
    assert_eq!(t.len(), 1);
    assert_eq!(t[0].arms, [1, 3]);
    assert_eq!(t[0].pair, "arm 1 and arm 3, links 6 and 7");
}

#[test]
fn a_stale_fault_names_the_lagging_arm_from_its_first_decision() {
    let limit = config().staleness_limit_ms * MS;
    let pairs = [
        pair([1, 2], 1.0, [7, 7]),
        pair([1, 3], 1.0, [6, 7]),
        pair([2, 3], 1.0, [5, 8]),
    ];
    // A policy past its start-up FAULT, and its next sample, fresh, with these lagging arms.
    let fresh_with = |lagging: u8| {
        let mut p = Policy::new(config(), 0);
        for seq in 1..=5 {
            step(&mut p, seq, [1.0; 3]);
        }
        p.set_pairs(&pairs, 0, lagging);
        let d = p.on_analytical(sample(6, 1.0), 6 * MS + MS / 2);
        (p, d)
    };
    // Arm 3 lags, but the sample is fresh: nothing to name, no FAULT.
    let (mut p, d) = fresh_with(0b100);
    assert_eq!((d.state, d.bad_arms), (AlertState::Safe, 0));
    // Dated by arm 3's old reading, the sample is stale: the FAULT names arm 3 at once.
    p.set_pairs(&pairs, 0, 0b100);
    let d = p.on_analytical(sample(7, 1.0), 7 * MS + limit + MS);
    assert_eq!((d.state, d.bad_arms), (AlertState::Fault, 0b100));
    assert!(d.reasons.contains(Reasons::STALE_INPUT), "{d:?}");
    let t = p.take_transitions();
    assert_eq!(t.last().unwrap().arms_invalid, "arm 3 invalid");
    // Blind by the deadline (no sample decided it): the last sample's lagging arm is named.
    let (mut p, _) = fresh_with(0b100);
    let d = p.on_tick(6 * MS + limit + MS).expect("blind: FAULT");
    assert_eq!((d.state, d.bad_arms), (AlertState::Fault, 0b100));
    assert_eq!(
        p.take_transitions().last().unwrap().arms_invalid,
        "arm 3 invalid"
    );
    // Stale with no arm lagging (a stall of the whole machine): no arm is named, neither on
    // a stale sample nor by the deadline.
    let (mut p, _) = fresh_with(0);
    p.set_pairs(&pairs, 0, 0);
    let d = p.on_analytical(sample(7, 1.0), 7 * MS + limit + MS);
    assert_eq!((d.state, d.bad_arms), (AlertState::Fault, 0));
    let (mut p, _) = fresh_with(0);
    let d = p.on_tick(6 * MS + limit + MS).expect("blind: FAULT");
    assert_eq!(
        (d.state, d.bad_arms),
        (AlertState::Fault, 0),
        "blind with no arm lagging names none"
    );
}

#[test]
fn a_bad_arm_is_a_fault_that_names_it() {
    let mut p = Policy::new(config(), 0);
    for seq in 1..=3 {
        step(&mut p, seq, [1.0; 3]);
    }
    p.set_pairs(&[], 0b100, 0);
    let mut bad = sample(4, f64::NAN);
    bad.valid = false;
    let d = p.on_analytical(bad, 4 * MS);
    assert_eq!((d.state, d.bad_arms), (AlertState::Fault, 0b100));
    let t = p.take_transitions();
    assert_eq!(t.last().unwrap().arms_invalid, "arm 3 invalid");
    assert_eq!(bad_arms_words(0b1010), "arms 2 and 4 invalid");
    assert_eq!(
        pair_words([3, 4], [2, 8]),
        "arm 3 and arm 4, links 2 and tool"
    );
}

#[test]
fn without_pairs_the_sample_is_arms_1_and_2() {
    let mut p = Policy::new(config(), 0);
    // Past the start-up FAULT's hold, far; then close with no pairs set: arms 1 and 2.
    for seq in 1..=5 {
        p.on_analytical(sample(seq, 1.0), seq * MS + MS / 2);
    }
    let d = p.on_analytical(sample(6, 0.1), 6 * MS + MS / 2);
    assert_eq!(
        (d.state, d.arms, d.link_r1),
        (AlertState::Warning, [1, 2], 7)
    );
}

/// A pair at `axis` closing at `rate` (m/s; surface 0.15 m below, closing alike), its mesh
/// clearance `mesh` (NaN: none).
fn moving(arms: [u8; 2], axis: f64, rate: f64, mesh: f64) -> PairInput {
    PairInput {
        arms,
        axis_m: axis,
        surface_m: axis - 0.15,
        links: [arms[0] + 3, arms[1] + 3],
        axis_rate_m_s: rate,
        surface_rate_m_s: rate,
        mesh_m: mesh,
    }
}

/// One three-arm sample from its pairs as the alert stage hands them in: the minimum on top
/// with the closest pair's rate and the smallest mesh clearance (when any), the pairs set;
/// with `neural` (per pair: estimate, extrapolated) fused first.
fn step3(
    p: &mut Policy,
    seq: u64,
    pairs: [PairInput; 3],
    neural: Option<[(f64, f64); 3]>,
) -> Decision {
    let closest = (0..3)
        .min_by(|&a, &b| pairs[a].axis_m.total_cmp(&pairs[b].axis_m))
        .unwrap();
    let top = pairs[closest];
    let t = seq * MS + MS / 2;
    if let Some(n) = neural {
        let mut np = NeuralPairs {
            count: 3,
            ..NeuralPairs::NONE
        };
        for (k, &(d, e)) in n.iter().enumerate().take(3) {
            (np.distance_m[k], np.extrapolated_m[k]) = (d, e);
        }
        let min = |f: fn(&(f64, f64)) -> f64| n.iter().map(f).fold(f64::INFINITY, f64::min);
        let ext = min(|x| x.1);
        p.on_neural(
            NeuralInput {
                seq,
                t_acquired_ns: seq * MS,
                distance_m: min(|x| x.0),
                valid: true,
                extrapolated: ext.is_finite().then_some(ext),
                pairs: np,
            },
            t,
        );
    }
    let rate = top.axis_rate_m_s.is_finite().then_some(RateInput {
        axis_m_s: top.axis_rate_m_s,
        surface_m_s: top.surface_rate_m_s,
    });
    let mesh = pairs
        .iter()
        .map(|x| x.mesh_m)
        .filter(|m| m.is_finite())
        .reduce(f64::min);
    p.set_pairs(&pairs, 0, 0);
    let mut a = sample(seq, top.axis_m);
    a.surface_m = pairs
        .iter()
        .map(|x| x.surface_m)
        .fold(f64::INFINITY, f64::min);
    (a.link_r1, a.link_r2) = (top.links[0], top.links[1]);
    p.on_analytical_with_mesh(a, rate, mesh, t)
}

/// Prediction on (160 ms), no neural path, no mesh rule.
fn predicting() -> AlertConfig {
    AlertConfig {
        horizon_ms: 160,
        warn_mesh_m: 0.0,
        ..config()
    }
}

/// Past the start-up FAULT with every pair far and still.
fn settle(p: &mut Policy, neural: bool) -> u64 {
    let far = [
        moving([1, 2], 1.0, 0.0, f64::NAN),
        moving([1, 3], 1.1, 0.0, f64::NAN),
        moving([2, 3], 1.2, 0.0, f64::NAN),
    ];
    let n = neural.then_some([(1.0, 1.0), (1.1, 1.1), (1.2, 1.2)]);
    let mut d = step3(p, 1, far, n);
    for seq in 2..=6 {
        d = step3(p, seq, far, n);
    }
    assert_eq!(d.state, AlertState::Safe, "{d:?}");
    6
}

#[test]
fn a_pair_that_is_not_the_closest_but_closes_fast_is_predicted_and_named() {
    let cfg = predicting();
    let (warn, clear) = (cfg.warn_axis_m, cfg.clear_axis_m);
    let mut p = Policy::new(cfg, 0);
    let mut seq = settle(&mut p, false);
    // (1,2) the closest at 0.25 m and still; (2,3) at 0.40 m closing at 1.5 m/s: 0.16 m at the
    // horizon. The minimum's rate (0) predicts nothing; (2,3)'s own does.
    seq += 1;
    let d = step3(
        &mut p,
        seq,
        [
            moving([1, 2], 0.25, 0.0, f64::NAN),
            moving([1, 3], 0.9, 0.0, f64::NAN),
            moving([2, 3], 0.40, -1.5, f64::NAN),
        ],
        None,
    );
    assert_eq!(d.state, AlertState::Warning, "{d:?}");
    assert_eq!(d.active, Reasons::PREDICTED_BELOW, "{d:?}");
    assert_eq!((d.arms, d.link_r1, d.link_r2), ([2, 3], 5, 6));
    let pr = d.prediction.expect("the named pair's prediction");
    assert!(
        (pr.predicted_axis_m - (0.40 - 1.5 * 0.16)).abs() < 1e-12,
        "{pr:?}"
    );
    assert_eq!(pr.axis_rate_m_s, -1.5);
    let t = p.take_transitions();
    let w = t.iter().find(|t| t.to == AlertState::Warning).unwrap();
    assert_eq!(w.pair, "arm 2 and arm 3, links 5 and 6");
    // (2,3) predicted inside its hysteresis band (between warn and clear): still latched.
    let band = (warn + clear) / 2.0;
    seq += 1;
    let d = step3(
        &mut p,
        seq,
        [
            moving([1, 2], 0.25, 0.0, f64::NAN),
            moving([1, 3], 0.9, 0.0, f64::NAN),
            moving([2, 3], band + 0.16, -1.0, f64::NAN),
        ],
        None,
    );
    assert!(d.active.contains(Reasons::PREDICTED_BELOW), "{d:?}");
    assert!(d.clearing.contains(Reasons::PREDICTED_BELOW), "{d:?}");
    assert_eq!(d.arms, [2, 3]);
    // Meanwhile (1,3) enters the band by its prediction without ever crossing the warning
    // level: it never latched, so when (2,3) predicts past its clearing level nothing holds.
    let clear_pairs = [
        moving([1, 2], 0.25, 0.0, f64::NAN),
        moving([1, 3], band + 0.16, -1.0, f64::NAN),
        moving([2, 3], clear + 0.17, -1.0, f64::NAN),
    ];
    seq += 1;
    let d = step3(&mut p, seq, clear_pairs, None);
    assert!(!d.active.contains(Reasons::PREDICTED_BELOW), "{d:?}");
    assert_eq!(d.state, AlertState::Warning, "held: {d:?}");
    let mut last = d;
    for _ in 0..3 {
        seq += 1;
        last = step3(&mut p, seq, clear_pairs, None);
    }
    assert_eq!(last.state, AlertState::Safe, "{last:?}");
    assert_eq!(last.arms, [1, 2], "SAFE names the closest pair");
}

#[test]
fn a_pair_without_a_rate_makes_the_prediction_missing_and_the_others_still_judge() {
    let pairs = [
        moving([1, 2], 0.5, 0.0, f64::NAN),
        moving([1, 3], 0.9, f64::NAN, f64::NAN),
        moving([2, 3], 0.30, -1.5, f64::NAN),
    ];
    let mut p = Policy::new(predicting(), 0);
    let seq = settle(&mut p, false);
    let d = step3(&mut p, seq + 1, pairs, None);
    assert!(d.active.contains(Reasons::PREDICTION_UNAVAILABLE), "{d:?}");
    assert!(
        d.active.contains(Reasons::PREDICTED_BELOW),
        "(2,3) still: {d:?}"
    );
    assert_eq!((d.state, d.arms), (AlertState::Warning, [2, 3]));
    let mut cfg = predicting();
    cfg.prediction_required = true;
    let mut p = Policy::new(cfg, 0);
    let seq = settle(&mut p, false);
    let d = step3(&mut p, seq + 1, pairs, None);
    assert_eq!(
        d.state,
        AlertState::Fault,
        "never SAFE without a prediction: {d:?}"
    );
    assert!(d.active.contains(Reasons::PREDICTION_MISSING), "{d:?}");
}

fn fused() -> AlertConfig {
    AlertConfig {
        use_neural: true,
        horizon_ms: 160,
        warn_mesh_m: 0.0,
        ..config()
    }
}

#[test]
fn the_neural_rules_are_per_pair() {
    let cfg = fused();
    let mut p = Policy::new(cfg.clone(), 0);
    let mut seq = settle(&mut p, true);
    // Analytically clear, (1,2) the closest.
    let clear = [
        moving([1, 2], 0.28, 0.0, f64::NAN),
        moving([1, 3], 0.30, 0.0, f64::NAN),
        moving([2, 3], 0.32, 0.0, f64::NAN),
    ];
    let mut go = |p: &mut Policy, n: [(f64, f64); 3]| {
        seq += 1;
        step3(p, seq, clear, Some(n))
    };
    let d = go(&mut p, [(0.28, 0.28), (0.30, 0.30), (0.32, 0.32)]);
    assert_eq!(d.state, AlertState::Safe, "{d:?}");
    // The network's own prediction for (2,3) below the threshold: PREDICTED_BELOW about it.
    let d = go(&mut p, [(0.28, 0.28), (0.30, 0.30), (0.32, 0.18)]);
    assert_eq!(d.active, Reasons::PREDICTED_BELOW, "{d:?}");
    assert_eq!((d.state, d.arms), (AlertState::Warning, [2, 3]));
    // Its estimate for (1,3) below: NEURAL_BELOW about (1,3), not the closest pair (1,2).
    let d = go(&mut p, [(0.28, 0.28), (0.18, 0.30), (0.32, 0.32)]);
    assert_eq!(d.active, Reasons::NEURAL_BELOW, "{d:?}");
    assert_eq!(d.arms, [1, 3], "{d:?}");
    // (1,3) back in its band, (2,3) enters it unlatched: (1,3) alone holds NEURAL_BELOW.
    let band = (cfg.warn_axis_m + cfg.clear_axis_m) / 2.0;
    let d = go(&mut p, [(0.28, 0.28), (band, 0.30), (band, 0.32)]);
    assert!(d.clearing.contains(Reasons::NEURAL_BELOW), "{d:?}");
    assert_eq!(d.arms, [1, 3], "{d:?}");
    // (1,3) clear, (2,3) still in the band: it never latched, so after the hold, SAFE.
    let mut d = d;
    for _ in 0..4 {
        d = go(&mut p, [(0.28, 0.28), (0.30, 0.30), (band, 0.32)]);
    }
    assert_eq!(d.state, AlertState::Safe, "{d:?}");
    // Disagreement on (2,3) alone (analytical 0.32, its estimate 0.50; the minima agree): a
    // FAULT after disagreement_samples, which the minimum against the minimum never sees.
    for k in 0..cfg.disagreement_samples {
        d = go(&mut p, [(0.28, 0.28), (0.30, 0.30), (0.50, 0.50)]);
        assert_eq!(
            d.active.contains(Reasons::DISAGREEMENT),
            k + 1 >= cfg.disagreement_samples,
            "{k}: {d:?}"
        );
    }
    assert_eq!(d.state, AlertState::Fault, "{d:?}");
}

#[test]
fn a_neural_estimate_with_a_pair_missing_is_no_estimate() {
    let cfg = fused();
    let mut p = Policy::new(cfg.clone(), 0);
    let mut seq = settle(&mut p, true);
    let near = [
        moving([1, 2], 0.5, 0.0, f64::NAN),
        moving([1, 3], 0.6, 0.0, f64::NAN),
        moving([2, 3], 0.7, 0.0, f64::NAN),
    ];
    let before = p.counters().neural_missing;
    seq += 1;
    let d = step3(
        &mut p,
        seq,
        near,
        Some([(0.5, 0.5), (f64::NAN, 0.6), (0.1, 0.7)]),
    );
    assert_eq!(d.neural_m, None, "{d:?}");
    p.on_tick(seq * MS + cfg.neural_budget_us * 1_000 + MS);
    assert_eq!(p.counters().neural_missing, before + 1);
}

#[test]
fn the_mesh_rule_is_per_pair_and_names_the_pair() {
    let cfg = AlertConfig {
        horizon_ms: 0,
        ..config()
    };
    let (warn, clear) = cfg.mesh_levels().unwrap();
    let band = (warn + clear) / 2.0;
    let mut p = Policy::new(cfg, 0);
    let mut seq = 6;
    let mesh = |m: [f64; 3]| {
        [
            moving([1, 2], 0.5, 0.0, m[0]),
            moving([1, 3], 0.6, 0.0, m[1]),
            moving([2, 3], 0.7, 0.0, m[2]),
        ]
    };
    let mut d = step3(&mut p, 1, mesh([0.3; 3]), None);
    for s in 2..=seq {
        d = step3(&mut p, s, mesh([0.3; 3]), None);
    }
    assert_eq!(d.state, AlertState::Safe);
    seq += 1;
    let d = step3(&mut p, seq, mesh([0.3, 0.3, warn - 0.01]), None);
    assert_eq!(
        (d.state, d.active),
        (AlertState::Warning, Reasons::MESH_BELOW)
    );
    assert_eq!(d.arms, [2, 3], "the mesh pair, not the axis minimum (1,2)");
    // (2,3) into its band, (1,3) into it unlatched: only (2,3) holds, then clears.
    seq += 1;
    let d = step3(&mut p, seq, mesh([0.3, band, band]), None);
    assert!(
        d.clearing.contains(Reasons::MESH_BELOW) && d.arms == [2, 3],
        "{d:?}"
    );
    let mut d = d;
    for _ in 0..4 {
        seq += 1;
        d = step3(&mut p, seq, mesh([0.3, band, 0.3]), None);
    }
    assert_eq!(d.state, AlertState::Safe, "{d:?}");
    // A pair without its own mesh clearance is judged at the sample's minimum.
    let pairs = mesh([0.3, f64::NAN, 0.3]);
    p.set_pairs(&pairs, 0, 0);
    seq += 1;
    let d = p.on_analytical_with_mesh(sample(seq, 0.5), None, Some(warn - 0.01), seq * MS);
    assert!(d.active.contains(Reasons::MESH_BELOW), "{d:?}");
    assert_eq!(d.arms, [1, 3], "{d:?}");
}

/// Three arms whose other pairs are far and still decide exactly as two arms on the first
/// pair: the per-pair rules reduce to today's.
#[test]
fn three_arms_with_the_others_far_decide_as_two() {
    let cfg = AlertConfig {
        use_neural: true,
        horizon_ms: 160,
        ..config()
    };
    let mut two = Policy::new(cfg.clone(), 0);
    let mut three = Policy::new(cfg, 0);
    // A walk in and out with rates, mesh, neural estimates and their extrapolations.
    for seq in 1..400u64 {
        let x = seq as f64 * 0.02;
        let axis = 0.35 + 0.25 * x.cos();
        let rate = -0.5 * x.sin();
        let m = axis - 0.18;
        let n = axis + 0.03 * (3.0 * x).sin();
        let e = n + rate * 0.16;
        let pairs = [
            moving([1, 2], axis, rate, m),
            moving([1, 3], 3.0, 0.0, 2.8),
            moving([2, 3], 3.1, 0.0, 2.9),
        ];
        let d3 = step3(
            &mut three,
            seq,
            pairs,
            Some([(n, e), (3.0, 3.0), (3.1, 3.1)]),
        );
        let t = seq * MS + MS / 2;
        two.on_neural(
            NeuralInput {
                seq,
                t_acquired_ns: seq * MS,
                distance_m: n,
                valid: true,
                extrapolated: Some(e),
                pairs: NeuralPairs::NONE,
            },
            t,
        );
        let mut a = sample(seq, axis);
        (a.link_r1, a.link_r2) = (4, 5);
        let d2 = two.on_analytical_with_mesh(
            a,
            Some(RateInput {
                axis_m_s: rate,
                surface_m_s: rate,
            }),
            Some(m),
            t,
        );
        assert_eq!(
            (
                d3.state,
                d3.reasons,
                d3.clearing,
                d3.hold_left,
                d3.prediction
            ),
            (
                d2.state,
                d2.reasons,
                d2.clearing,
                d2.hold_left,
                d2.prediction
            ),
            "seq {seq}"
        );
        assert_eq!(d3.arms, [1, 2]);
    }
    assert!(two.counters().warnings > 0, "the walk warns");
}
