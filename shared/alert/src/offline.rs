//! The alert sequence of a list of samples, computed offline with the live policy: the e2e tests
//! compare it with the live pipeline sample by sample, and replays use it to check a log.

use crate::config::AlertConfig;
use crate::policy::{AnalyticalInput, Decision, NeuralInput, Policy, RateInput, Transition};
use crate::reasons::AlertState;
use std::collections::BTreeMap;

/// One sample as the alert stage saw it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OfflineSample {
    pub analytical: AnalyticalInput,
    /// The neural estimate of the same seq, if it arrived.
    pub neural: Option<NeuralInput>,
    /// When the alert stage received the analytical sample (ns, same clock as `t_acquired_ns`;
    /// use `t_acquired_ns` itself when the arrival time is unknown: age 0).
    pub t_ns: u64,
    /// The rates of the analytical distances, when the sample had them.
    pub rate: Option<RateInput>,
    /// The mesh surface clearance (m), when the sample carried one.
    pub mesh: Option<f64>,
}

impl OfflineSample {
    /// A sample that arrived the moment it was acquired (no latency), without neural estimate.
    pub fn analytical(analytical: AnalyticalInput) -> Self {
        OfflineSample {
            analytical,
            neural: None,
            t_ns: analytical.t_acquired_ns,
            rate: None,
            mesh: None,
        }
    }

    /// The same sample with the rates of its distances.
    pub fn with_rate(self, rate: Option<RateInput>) -> Self {
        OfflineSample { rate, ..self }
    }

    /// The same sample with its mesh surface clearance.
    pub fn with_mesh(self, mesh: Option<f64>) -> Self {
        OfflineSample { mesh, ..self }
    }
}

/// The final decision of every sample, in order, and the transitions (the event log's lines).
/// No deadline fires between samples: use [`Policy`] with `on_tick` to replay silences.
pub fn replay(config: &AlertConfig, samples: &[OfflineSample]) -> (Vec<Decision>, Vec<Transition>) {
    let start = samples.first().map_or(0, |s| s.t_ns);
    let mut policy = Policy::new(config.clone(), start);
    let mut decisions = Vec::with_capacity(samples.len());
    for s in samples {
        // The neural estimate is handed in first, so that each decision is already final; the
        // live order (neural after analytical) gives the same final states by construction.
        if let Some(n) = s.neural {
            policy.on_neural(n, s.t_ns);
        }
        let mut d = policy.on_analytical_with_mesh(s.analytical, s.rate, s.mesh, s.t_ns);
        d.provisional = false;
        decisions.push(d);
    }
    policy.finish();
    (decisions, policy.take_transitions())
}

/// The last state decided for each seq, e.g. from a live stream of Alerts where a neural
/// estimate re-decided a seq after its provisional decision.
pub fn final_states(
    decided: impl IntoIterator<Item = (u64, AlertState)>,
) -> BTreeMap<u64, AlertState> {
    decided.into_iter().collect()
}
