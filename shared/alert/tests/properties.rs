//! Property tests of the fail-safe rules over random streams of samples, estimates, Health
//! reports and deadlines.

use clearance_alert::{
    replay, AlertConfig, AlertState, AnalyticalInput, DecisionSource, HealthInput, NeuralInput,
    OfflineSample, Policy, Reasons,
};
use proptest::prelude::*;
use std::collections::BTreeMap;

const MS: u64 = 1_000_000;

#[derive(Clone, Debug)]
enum Event {
    /// An analytical sample: seq step (1 = next), distance, valid flag, NaN, latency (µs).
    Analytical {
        step: u64,
        axis: f64,
        valid: bool,
        nan: bool,
        latency_us: u64,
    },
    /// A neural estimate for the latest seq (offset back), distance, valid, latency (µs).
    Neural {
        back: u64,
        distance: f64,
        valid: bool,
        latency_us: u64,
    },
    Health {
        down: bool,
        budget: bool,
    },
    /// Time passes without samples (ms).
    Silence(u64),
}

fn event() -> impl Strategy<Value = Event> {
    prop_oneof![
        8 => (
            prop_oneof![20 => Just(1u64), 1 => 0u64..5],
            0.0f64..0.6,
            prop::bool::weighted(0.95),
            prop::bool::weighted(0.03),
            prop_oneof![20 => 0u64..1000, 1 => 0u64..10_000],
        )
            .prop_map(|(step, axis, valid, nan, latency_us)| Event::Analytical {
                step,
                axis,
                valid,
                nan,
                latency_us
            }),
        5 => (0u64..3, 0.0f64..0.6, prop::bool::weighted(0.95), 0u64..4000).prop_map(
            |(back, distance, valid, latency_us)| Event::Neural {
                back,
                distance,
                valid,
                latency_us
            }
        ),
        1 => (prop::bool::weighted(0.2), prop::bool::weighted(0.1))
            .prop_map(|(down, budget)| Event::Health { down, budget }),
        1 => (0u64..40).prop_map(Event::Silence),
    ]
}

fn config(use_neural: bool, hold: u32, fault_hold: u32) -> AlertConfig {
    AlertConfig {
        hold_samples: hold,
        fault_hold_samples: fault_hold,
        use_neural,
        neural_miss_limit: 5,
        disagreement_samples: 4,
        ..AlertConfig::default()
    }
}

/// What one event did, for the checks.
#[derive(Clone, Debug, PartialEq)]
struct Step {
    /// The sample was invalid, NaN or out of sequence.
    bad_sample: bool,
    /// A stage was down when the decision was made.
    down: bool,
    source: Option<DecisionSource>,
    state_after: AlertState,
    provisional_before: Option<AlertState>,
    raised_to: Option<AlertState>,
}

fn run(cfg: &AlertConfig, events: &[Event]) -> Vec<Step> {
    let mut policy = Policy::new(cfg.clone(), 0);
    let mut now = MS;
    let mut seq = 0u64;
    let mut last_seq: Option<u64> = None;
    let mut down = false;
    let mut steps = Vec::new();
    for e in events {
        now += MS;
        let before = *policy.last_decision();
        let mut step = Step {
            bad_sample: false,
            down,
            source: None,
            state_after: AlertState::Safe,
            provisional_before: None,
            raised_to: None,
        };
        match *e {
            Event::Analytical {
                step: s,
                axis,
                valid,
                nan,
                latency_us,
            } => {
                seq += s;
                let gap = last_seq.is_some_and(|l| seq != l + 1);
                last_seq = Some(seq);
                let input = AnalyticalInput {
                    seq,
                    t_acquired_ns: now,
                    axis_m: if nan { f64::NAN } else { axis },
                    surface_m: axis - 0.15,
                    valid,
                    link_r1: 1,
                    link_r2: 1,
                };
                step.bad_sample = gap || !valid || nan;
                let d = policy.on_analytical(input, now + latency_us * 1000);
                step.source = Some(d.source);
            }
            Event::Neural {
                back,
                distance,
                valid,
                latency_us,
            } => {
                let n = NeuralInput {
                    seq: seq.saturating_sub(back),
                    t_acquired_ns: now - MS * back,
                    distance_m: distance,
                    valid,
                    extrapolated: None,
                    pairs: clearance_alert::NeuralPairs::NONE,
                };
                if before.provisional && before.seq == n.seq {
                    step.provisional_before = Some(before.state);
                }
                if let Some(d) = policy.on_neural(n, now + latency_us * 1000) {
                    step.raised_to = Some(d.state);
                    step.source = Some(d.source);
                }
            }
            Event::Health { down: d, budget } => {
                down = d;
                step.down = d;
                policy.on_health(
                    HealthInput {
                        stages_down: d as u32,
                        budget_violated: budget,
                    },
                    now,
                );
            }
            Event::Silence(ms) => {
                now += ms * MS;
                policy.on_tick(now);
            }
        }
        step.state_after = policy.state();
        steps.push(step);
    }
    steps
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Never SAFE on an invalid, NaN or out-of-sequence sample, nor while a stage is down.
    #[test]
    fn never_safe_on_bad_input_or_a_dead_stage(
        events in prop::collection::vec(event(), 1..200),
        neural in any::<bool>(),
        hold in 0u32..5,
        fault_hold in 1u32..5,
    ) {
        for (i, s) in run(&config(neural, hold, fault_hold), &events).iter().enumerate() {
            if s.bad_sample {
                prop_assert_eq!(s.state_after, AlertState::Fault, "event {}: {:?}", i, events[i]);
            }
            if s.down {
                prop_assert_eq!(s.state_after, AlertState::Fault, "event {}: {:?}", i, events[i]);
            }
        }
    }

    /// After a bad sample, the next fault_hold - 1 samples are not SAFE either (it takes
    /// fault_hold fresh valid samples).
    #[test]
    fn fault_is_held(
        events in prop::collection::vec(event(), 1..200),
        fault_hold in 1u32..6,
    ) {
        let steps = run(&config(true, 0, fault_hold), &events);
        let analytical: Vec<(bool, AlertState)> = steps
            .iter()
            .filter(|s| s.source == Some(DecisionSource::Analytical))
            .map(|s| (s.bad_sample, s.state_after))
            .collect();
        for (i, w) in analytical.windows(fault_hold as usize).enumerate() {
            if w[0].0 {
                prop_assert!(w.iter().all(|&(_, s)| s != AlertState::Safe), "at {}: {:?}", i, w);
            }
        }
    }

    /// A neural estimate only ever raises the state of its sample.
    #[test]
    fn neural_only_raises(events in prop::collection::vec(event(), 1..200)) {
        for s in run(&config(true, 3, 2), &events) {
            if let (Some(p), Some(r)) = (s.provisional_before, s.raised_to) {
                prop_assert!(r > p);
            }
            if s.provisional_before.is_some() {
                prop_assert!(s.state_after >= s.provisional_before.unwrap());
            }
        }
    }

    /// Same inputs, same decisions.
    #[test]
    fn deterministic(events in prop::collection::vec(event(), 1..100)) {
        let cfg = config(true, 2, 2);
        prop_assert_eq!(run(&cfg, &events), run(&cfg, &events));
    }

    /// Whatever order the two estimates of a seq arrive in, the final states per seq equal the
    /// offline replay's.
    #[test]
    fn live_order_does_not_change_the_final_states(
        samples in prop::collection::vec((0.0f64..0.5, prop::option::weighted(0.9, 0.0f64..0.5), any::<bool>()), 1..300),
        hold in 0u32..20,
    ) {
        let cfg = AlertConfig { neural_miss_limit: 10, disagreement_samples: 5, ..config(true, hold, 3) };
        let offline_samples: Vec<OfflineSample> = samples
            .iter()
            .enumerate()
            .map(|(i, &(axis, nn, _))| {
                let seq = i as u64 + 1;
                OfflineSample {
                    analytical: AnalyticalInput {
                        seq,
                        t_acquired_ns: seq * MS,
                        axis_m: axis,
                        surface_m: axis - 0.15,
                        valid: true,
                        link_r1: 2,
                        link_r2: 2,
                    },
                    neural: nn.map(|d| NeuralInput { seq, t_acquired_ns: seq * MS, distance_m: d, valid: true, extrapolated: None, pairs: clearance_alert::NeuralPairs::NONE }),
                    t_ns: seq * MS + 100_000,
                    rate: None,
                    mesh: None,
                }
            })
            .collect();
        let (offline, offline_log) = replay(&cfg, &offline_samples);
        let mut live = Policy::new(cfg.clone(), offline_samples[0].t_ns);
        let mut last = BTreeMap::new();
        for (s, &(_, _, neural_first)) in offline_samples.iter().zip(&samples) {
            if neural_first {
                if let Some(n) = s.neural { live.on_neural(n, s.t_ns); }
            }
            let d = live.on_analytical(s.analytical, s.t_ns);
            last.insert(d.seq, d.state);
            if !neural_first {
                if let Some(n) = s.neural {
                    if let Some(d) = live.on_neural(n, s.t_ns + 500_000) { last.insert(d.seq, d.state); }
                }
            }
        }
        live.on_tick(offline_samples.last().unwrap().t_ns + cfg.neural_budget_us * 1000 + 1);
        let offline_states: BTreeMap<u64, AlertState> = offline.iter().map(|d| (d.seq, d.state)).collect();
        prop_assert_eq!(last, offline_states);
        let key = |t: &clearance_alert::Transition| (t.seq, t.from, t.to, t.reason_bits);
        prop_assert_eq!(
            live.take_transitions().iter().map(key).collect::<Vec<_>>(),
            offline_log.iter().map(key).collect::<Vec<_>>()
        );
        prop_assert!(offline.iter().all(|d| !d.provisional));
        let _ = Reasons::NONE;
    }
}
