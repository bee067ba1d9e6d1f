//! Every rule of the alert policy, driven through its public API with explicit times.

use clearance_alert::{
    replay, AlertConfig, AlertState, AnalyticalInput, DecisionSource, HealthInput, NeuralInput,
    OfflineSample, Policy, Reasons,
};
use AlertState::{Fault, Safe, Warning};

mod common;
use common::{config, sample, MS};

fn neural(seq: u64, d: f64) -> NeuralInput {
    NeuralInput {
        seq,
        t_acquired_ns: seq * MS,
        distance_m: d,
        valid: true,
        extrapolated: None,
        pairs: clearance_alert::NeuralPairs::NONE,
    }
}

/// Feed analytical samples seq = first.. at 1 ms spacing, arriving 100 µs after acquisition.
fn states(policy: &mut Policy, first: u64, axes: &[f64]) -> Vec<AlertState> {
    axes.iter()
        .enumerate()
        .map(|(i, &a)| {
            let seq = first + i as u64;
            policy
                .on_analytical(sample(seq, a), seq * MS + 100_000)
                .state
        })
        .collect()
}

/// A policy that has reached SAFE on far samples 1..=fault_hold.
fn safe_policy(config: AlertConfig) -> Policy {
    let n = config.fault_hold_samples as u64;
    let mut p = Policy::new(config, 0);
    for seq in 1..=n {
        p.on_analytical(sample(seq, 1.0), seq * MS);
    }
    assert_eq!(p.state(), Safe);
    p.take_transitions();
    p
}

#[test]
fn starts_in_fault_and_needs_fresh_valid_data_to_be_safe() {
    let mut p = Policy::new(config(), 0);
    assert_eq!(p.state(), Fault);
    assert!(p.last_decision().reasons.contains(Reasons::STALE_INPUT));
    assert_eq!(states(&mut p, 1, &[1.0, 1.0, 1.0]), [Fault, Safe, Safe]);
    let t = p.take_transitions();
    assert_eq!(t.len(), 1);
    assert_eq!((t[0].seq, t[0].from, t[0].to), (2, Fault, Safe));
}

#[test]
fn warning_below_threshold_with_hysteresis_and_hold() {
    let mut p = safe_policy(config());
    // 0.19 < 0.20 warns; 0.21 stays (below the 0.22 clearing level); above 0.22 it takes
    // hold_samples (3) clean samples to leave.
    let got = states(
        &mut p,
        3,
        &[0.25, 0.19, 0.21, 0.215, 0.23, 0.23, 0.23, 0.23],
    );
    assert_eq!(
        got,
        [Safe, Warning, Warning, Warning, Warning, Warning, Safe, Safe]
    );
    // Approaching from above: 0.21 does not warn.
    assert_eq!(states(&mut p, 11, &[0.21, 0.205, 0.2]), [Safe, Safe, Safe]);
    assert_eq!(states(&mut p, 14, &[0.1999]), [Warning]);
    assert!(p.last_decision().reasons.contains(Reasons::AXIS_BELOW));
}

#[test]
fn a_held_state_says_how_many_clean_samples_it_still_needs() {
    let mut p = safe_policy(config());
    // hold_samples = 3: WARNING at 0.19; 0.21 is within the hysteresis (the reason still
    // holds: not held); above 0.22 the reasons are gone and the hold counts down.
    let mut left = Vec::new();
    for (i, axis) in [0.19, 0.21, 0.23, 0.23, 0.23].into_iter().enumerate() {
        let seq = 3 + i as u64;
        let d = p.on_analytical(sample(seq, axis), seq * MS + 100_000);
        left.push((d.state, d.hold_left, d.state > d.active.state()));
    }
    assert_eq!(
        left,
        [
            (Warning, 0, false),
            (Warning, 0, false),
            (Warning, 2, true),
            (Warning, 1, true),
            (Safe, 0, false)
        ]
    );
    // The start-up FAULT is not held: its reason (no data yet) still holds.
    let start = Policy::new(config(), 0);
    assert_eq!(start.last_decision().hold_left, 0);
}

#[test]
fn a_warning_within_the_hysteresis_is_marked_clearing() {
    let mut p = safe_policy(config());
    // 0.19 is below the warning level; 0.21 and 0.215 only within the hysteresis (0.20-0.22);
    // 0.195 below again; 0.23 clear (held, no reason active).
    let mut clearing = Vec::new();
    for (i, axis) in [0.19, 0.21, 0.215, 0.195, 0.23].into_iter().enumerate() {
        let seq = 3 + i as u64;
        let d = p.on_analytical(sample(seq, axis), seq * MS + 100_000);
        clearing.push(d.clearing.contains(Reasons::AXIS_BELOW));
    }
    assert_eq!(clearing, [false, true, true, false, false]);
}

#[test]
fn a_dip_during_the_hold_restarts_it() {
    let mut p = safe_policy(config());
    let got = states(&mut p, 3, &[0.1, 0.3, 0.3, 0.19, 0.3, 0.3, 0.3]);
    assert_eq!(
        got,
        [Warning, Warning, Warning, Warning, Warning, Warning, Safe]
    );
}

#[test]
fn noisy_slow_crossing_does_not_chatter() {
    let mut cfg = config();
    cfg.hold_samples = 50;
    let mut p = safe_policy(cfg);
    // Down from 0.30 m to 0.10 m and back over 4000 samples, with ±15 mm deterministic noise.
    let axes: Vec<f64> = (0..4000)
        .map(|i| {
            let x = i as f64 / 3999.0;
            let base = 0.10 + 0.20 * (2.0 * x - 1.0).abs();
            let noise = 0.015 * ((i as f64 * 12.9898).sin() * 43758.5453).fract();
            base + noise
        })
        .collect();
    states(&mut p, 3, &axes);
    let t = p.take_transitions();
    let kinds: Vec<(AlertState, AlertState)> = t.iter().map(|t| (t.from, t.to)).collect();
    assert_eq!(kinds, [(Safe, Warning), (Warning, Safe)], "{t:?}");
}

#[test]
fn optional_surface_threshold() {
    let mut cfg = config();
    cfg.warn_surface_m = Some(0.06);
    let mut p = safe_policy(cfg);
    let mut s = sample(3, 0.30);
    s.surface_m = 0.05; // axis far enough, capsules close
    let d = p.on_analytical(s, 3 * MS);
    assert_eq!(d.state, Warning);
    assert_eq!(d.reasons, Reasons::SURFACE_BELOW);
    // Without the surface threshold the same sample is SAFE.
    let mut q = safe_policy(config());
    assert_eq!(q.on_analytical(s, 3 * MS).state, Safe);
}

#[test]
fn seq_gap_is_a_fault_until_fresh_samples() {
    let mut p = safe_policy(config());
    assert_eq!(states(&mut p, 3, &[1.0]), [Safe]);
    // 4 is lost.
    assert_eq!(states(&mut p, 5, &[1.0, 1.0, 1.0]), [Fault, Fault, Safe]);
    assert!(p.counters().seq_gaps >= 1);
    // A step back (a restarted source) is a fault too.
    assert_eq!(states(&mut p, 1, &[1.0]), [Fault]);
    let d = p.last_decision();
    assert!(d.reasons.contains(Reasons::SEQ_GAP));
}

#[test]
fn invalid_nan_negative_or_unstamped_data_is_a_fault() {
    for bad in [
        AnalyticalInput {
            valid: false,
            ..sample(3, 1.0)
        },
        sample(3, f64::NAN),
        sample(3, -0.01),
        sample(3, f64::INFINITY),
        AnalyticalInput {
            surface_m: f64::NAN,
            ..sample(3, 1.0)
        },
        AnalyticalInput {
            t_acquired_ns: 0,
            ..sample(3, 1.0)
        },
    ] {
        let mut p = safe_policy(config());
        let d = p.on_analytical(bad, 3 * MS);
        assert_eq!(d.state, Fault, "{bad:?}");
        assert!(d.reasons.contains(Reasons::INVALID_DATA), "{bad:?}");
        assert_eq!(states(&mut p, 4, &[1.0, 1.0]), [Fault, Safe]);
    }
}

#[test]
fn a_sample_over_its_budget_but_within_the_staleness_limit_is_a_notice_not_a_fault() {
    let mut p = safe_policy(config());
    // Budget 2 ms, staleness limit 10 ms (defaults).
    let d = p.on_analytical(sample(3, 1.0), 3 * MS + 5 * MS);
    assert_eq!(d.state, Safe);
    assert!(d.reasons.contains(Reasons::MISSED_BUDGET));
    assert_eq!(p.counters().budget_misses, 1);
    let d = p.on_analytical(sample(4, 1.0), 4 * MS + 100_000);
    assert_eq!(d.state, Safe);
    assert!(
        !d.reasons.contains(Reasons::MISSED_BUDGET),
        "a notice is shown while active, never held"
    );
    assert_eq!(p.counters().faults, 0);
}

#[test]
fn a_sample_older_than_the_staleness_limit_is_a_fault() {
    let mut p = safe_policy(config());
    let d = p.on_analytical(sample(3, 1.0), 3 * MS + 10 * MS + 1);
    assert_eq!(d.state, Fault);
    assert!(d.reasons.contains(Reasons::STALE_INPUT));
    assert!(!d.reasons.contains(Reasons::MISSED_BUDGET));
    // Fresh samples clear it after the fault hold.
    assert_eq!(states(&mut p, 4, &[1.0, 1.0]), [Fault, Safe]);
}

#[test]
fn a_dead_stage_is_a_fault_until_it_is_back_and_data_flows() {
    let mut p = safe_policy(config());
    let d = p
        .on_health(
            HealthInput {
                stages_down: 1 << 2,
                budget_violated: false,
            },
            3 * MS,
        )
        .expect("a dead stage raises FAULT at once");
    assert_eq!((d.state, d.source), (Fault, DecisionSource::Health));
    assert!(d.reasons.contains(Reasons::STAGE_DOWN));
    // Samples still flowing (e.g. from a restarted stage) do not clear it while it is down.
    assert_eq!(states(&mut p, 3, &[1.0, 1.0, 1.0]), [Fault, Fault, Fault]);
    assert_eq!(p.on_health(HealthInput::default(), 6 * MS), None);
    assert_eq!(states(&mut p, 6, &[1.0, 1.0]), [Fault, Safe]);
}

#[test]
fn a_budget_violation_from_health_is_counted_and_shown_not_a_fault() {
    let mut p = safe_policy(config());
    let d = p.on_health(
        HealthInput {
            stages_down: 0,
            budget_violated: true,
        },
        3 * MS,
    );
    assert_eq!(d, None, "no decision of its own");
    assert_eq!(p.counters().budget_misses, 1);
    let d = p.on_analytical(sample(3, 1.0), 3 * MS + 100_000);
    assert_eq!(d.state, Safe);
    assert!(d.reasons.contains(Reasons::MISSED_BUDGET), "shown once");
    assert_eq!(states(&mut p, 4, &[1.0]), [Safe]);
    assert_eq!(p.counters().faults, 0);
}

#[test]
fn silent_health_is_a_fault_when_required() {
    let mut cfg = config();
    cfg.health_deadline_ms = 50;
    cfg.staleness_limit_ms = 1000; // only Health falls silent here
    let mut p = Policy::new(cfg, 0);
    p.on_health(HealthInput::default(), 0);
    assert_eq!(states(&mut p, 1, &[1.0, 1.0]), [Fault, Safe]);
    assert_eq!(p.on_tick(50 * MS), None);
    let d = p.on_tick(50 * MS + 1).expect("health silent");
    assert_eq!(d.state, Fault);
    assert!(d.reasons.contains(Reasons::STALE_INPUT));
    p.on_health(HealthInput::default(), 51 * MS);
    assert_eq!(states(&mut p, 3, &[1.0, 1.0]), [Fault, Safe]);
}

fn neural_config() -> AlertConfig {
    AlertConfig {
        use_neural: true,
        ..config()
    }
}

#[test]
fn neural_below_raises_warning_whether_it_comes_first_or_second() {
    // Neural second: the provisional decision is SAFE, the fused one WARNING.
    let mut p = safe_policy(neural_config());
    let d = p.on_analytical(sample(3, 0.5), 3 * MS);
    assert_eq!((d.state, d.provisional), (Safe, true));
    let fused = p
        .on_neural(neural(3, 0.15), 3 * MS + 500_000)
        .expect("raised");
    assert_eq!(
        (fused.state, fused.source),
        (Warning, DecisionSource::Neural)
    );
    assert_eq!(fused.neural_m, Some(0.15));
    assert!(fused.reasons.contains(Reasons::NEURAL_BELOW));
    // Neural first: decided at once, final.
    let mut q = safe_policy(neural_config());
    assert_eq!(q.on_neural(neural(3, 0.15), 3 * MS), None);
    let d = q.on_analytical(sample(3, 0.5), 3 * MS + 100);
    assert_eq!((d.state, d.provisional), (Warning, false));
    assert_eq!(p.counters().neural_fused, 1);
    assert_eq!(q.counters().neural_fused, 1);
}

#[test]
fn neural_never_lowers_the_state() {
    let mut p = safe_policy(neural_config());
    let d = p.on_analytical(sample(3, 0.1), 3 * MS);
    assert_eq!(d.state, Warning);
    // A far neural estimate: no new decision, still WARNING.
    assert_eq!(p.on_neural(neural(3, 0.19), 3 * MS + 1000), None);
    assert_eq!(p.state(), Warning);
}

#[test]
fn a_late_neural_estimate_is_counted_and_not_fused() {
    let mut p = safe_policy(neural_config());
    p.on_analytical(sample(3, 0.5), 3 * MS);
    let missing = p.counters().neural_missing;
    // Budget 2 ms from acquisition.
    assert_eq!(p.on_neural(neural(3, 0.1), 3 * MS + 2_000_001), None);
    assert_eq!(p.state(), Safe);
    assert_eq!(p.counters().neural_late, 1);
    assert_eq!(p.counters().neural_missing, missing + 1);
    // One for a seq already finalized is late too.
    assert_eq!(p.on_neural(neural(2, 0.1), 3 * MS + 2_000_002), None);
    assert_eq!(p.counters().neural_late, 2);
}

#[test]
fn persistently_missing_neural_estimates_are_a_notice_not_a_fault() {
    let mut p = safe_policy(neural_config());
    // Samples 1..2 already went without neural estimates (safe_policy): 2 misses counted when
    // sample 3 arrives; the third miss is counted at sample 4, and sample 5 sees >= 3.
    let got = states(&mut p, 3, &[1.0, 1.0, 1.0]);
    assert_eq!(got, [Safe, Safe, Safe], "the analytical path still decides");
    assert!(p.last_decision().reasons.contains(Reasons::NEURAL_MISSING));
    assert_eq!(p.counters().faults, 0);
    // Timely neural estimates again: the notice goes with the next sample (the run as it stood
    // before a sample counts for it).
    let mut out = vec![];
    for seq in 6..10 {
        p.on_neural(neural(seq, 1.0), seq * MS);
        let d = p.on_analytical(sample(seq, 1.0), seq * MS + 1000);
        out.push((d.state, d.reasons.contains(Reasons::NEURAL_MISSING)));
    }
    assert_eq!(
        out,
        [(Safe, true), (Safe, false), (Safe, false), (Safe, false)]
    );
}

#[test]
fn a_persistent_disagreement_is_a_fault_a_short_one_is_not() {
    let mut p = safe_policy(neural_config());
    let run = |p: &mut Policy, seqs: std::ops::Range<u64>, nn: f64| -> Vec<AlertState> {
        seqs.map(|seq| {
            p.on_neural(neural(seq, nn), seq * MS);
            p.on_analytical(sample(seq, 1.0), seq * MS + 1000).state
        })
        .collect()
    };
    // Off by 0.2 m (> 0.15 m) twice, then agreeing: no fault.
    assert_eq!(run(&mut p, 3..5, 0.8), vec![Safe, Safe]);
    assert_eq!(run(&mut p, 5..6, 0.95), [Safe]);
    // Three in a row: FAULT.
    assert_eq!(run(&mut p, 6..9, 0.8), [Safe, Safe, Fault]);
    assert!(p.last_decision().reasons.contains(Reasons::DISAGREEMENT));
    assert_eq!(run(&mut p, 9..13, 0.98), [Fault, Fault, Safe, Safe]);
}

#[test]
fn offline_replay_matches_the_live_order() {
    // The live stage may see each neural estimate before or after its analytical sample; the
    // offline replay (neural first) gives the same final state for every seq.
    let cfg = AlertConfig {
        neural_miss_limit: 100,
        ..neural_config()
    };
    let axes: Vec<f64> = (0..300)
        .map(|i| 0.5 - 0.4 * (i as f64 / 150.0 - 1.0).abs().min(1.0))
        .collect();
    let samples: Vec<OfflineSample> = axes
        .iter()
        .enumerate()
        .map(|(i, &a)| {
            let seq = i as u64 + 1;
            OfflineSample {
                analytical: sample(seq, a),
                neural: (!seq.is_multiple_of(7))
                    .then(|| neural(seq, a + 0.03 * ((seq % 5) as f64 - 2.0))),
                t_ns: seq * MS + 200_000,
                rate: None,
                mesh: None,
            }
        })
        .collect();
    let (offline, offline_log) = replay(&cfg, &samples);

    let mut live = Policy::new(cfg.clone(), samples[0].t_ns);
    let mut last = std::collections::BTreeMap::new();
    for s in &samples {
        let neural_first = s.analytical.seq.is_multiple_of(3);
        if neural_first {
            if let Some(n) = s.neural {
                live.on_neural(n, s.t_ns);
            }
        }
        let d = live.on_analytical(s.analytical, s.t_ns);
        last.insert(d.seq, d.state);
        if !neural_first {
            if let Some(n) = s.neural {
                if let Some(d) = live.on_neural(n, s.t_ns + 300_000) {
                    last.insert(d.seq, d.state);
                }
            }
        }
    }
    live.on_tick(samples.last().unwrap().t_ns + cfg.neural_budget_us * 1_000 + 1);
    let live_log = live.take_transitions();
    let offline_states: Vec<(u64, AlertState)> = offline.iter().map(|d| (d.seq, d.state)).collect();
    let live_states: Vec<(u64, AlertState)> = last.into_iter().collect();
    assert_eq!(live_states, offline_states);
    let key = |t: &clearance_alert::Transition| (t.seq, t.from, t.to);
    assert_eq!(
        live_log.iter().map(key).collect::<Vec<_>>(),
        offline_log.iter().map(key).collect::<Vec<_>>()
    );
    assert!(offline_log.iter().any(|t| t.to == Warning));
}
