//! What the policy's test files share: the sample and configuration they start from, and the
//! live replay of an offline stream in a given arrival order.
// Each test file uses a part of it.
#![allow(dead_code)]

use clearance_alert::{
    AlertConfig, AlertState, AnalyticalInput, OfflineSample, Policy, Transition,
};
use std::collections::BTreeMap;

pub const MS: u64 = 1_000_000;

/// A valid analytical sample `seq` acquired at seq ms, surface 0.15 m below the axis distance.
pub fn sample(seq: u64, axis: f64) -> AnalyticalInput {
    AnalyticalInput {
        seq,
        t_acquired_ns: seq * MS,
        axis_m: axis,
        surface_m: axis - 0.15,
        valid: true,
        link_r1: 7,
        link_r2: 7,
    }
}

/// Small holds so that the rules show in a few samples; no neural estimate and no prediction
/// (tests/prediction.rs covers it), so that samples without rates carry no prediction notice.
pub fn config() -> AlertConfig {
    AlertConfig {
        hold_samples: 3,
        fault_hold_samples: 2,
        neural_miss_limit: 3,
        disagreement_samples: 3,
        use_neural: false,
        horizon_ms: 0,
        ..AlertConfig::default()
    }
}

/// `stream` decided live: per seq its neural estimate before the analytical sample where
/// `neural_first` says so, else 0.5 ms after it; a tick past the neural budget at the end. The
/// final state of every seq and the transitions, to hold against the offline replay's.
pub fn live(
    cfg: &AlertConfig,
    stream: &[OfflineSample],
    neural_first: impl IntoIterator<Item = bool>,
) -> (BTreeMap<u64, AlertState>, Vec<Transition>) {
    let mut live = Policy::new(cfg.clone(), stream[0].t_ns);
    let mut last = BTreeMap::new();
    for (o, neural_first) in stream.iter().zip(neural_first) {
        if neural_first {
            if let Some(n) = o.neural {
                live.on_neural(n, o.t_ns);
            }
        }
        let d = live.on_analytical_with_rate(o.analytical, o.rate, o.t_ns);
        last.insert(d.seq, d.state);
        if !neural_first {
            if let Some(n) = o.neural {
                if let Some(d) = live.on_neural(n, o.t_ns + 500_000) {
                    last.insert(d.seq, d.state);
                }
            }
        }
    }
    live.on_tick(stream.last().unwrap().t_ns + cfg.neural_budget_us * 1000 + 1);
    (last, live.take_transitions())
}
