//! The alert policy: a deterministic state machine over samples and caller-supplied times.
//!
//! - The decision for a sample is made when its analytical estimate arrives ([`Policy::on_analytical`]).
//!   If the neural estimate of the same seq has not arrived yet, that decision is *provisional*;
//!   when the neural estimate arrives within its budget ([`Policy::on_neural`]) the sample is
//!   decided again from the state before it, with both estimates. The neural estimate only adds
//!   reasons, so the fused state is never lower than the provisional one, and the final state of
//!   every seq is the same whichever of the two estimates arrived first.
//! - Faults (blindness: no fresh valid decision within the staleness limit; seq gaps, invalid
//!   data, dead stages, persistent disagreement) raise FAULT at once; it is left only after
//!   `fault_hold_samples` consecutive fresh samples without any fault reason.
//! - Notices (a missed latency budget that left the decision fresh, an absent neural path) are
//!   counted and carried in the reasons, but raise nothing: an alarm must mean something.
//! - WARNING (either estimate below its threshold, with hysteresis) is left only after
//!   `hold_samples` consecutive samples without any warning reason.
//! - Before any data has arrived the state is FAULT (stale input): silence is never SAFE.
//! - Prediction: with the rates of the analytical distances, the distance `horizon_ms` ahead
//!   (distance + rate x horizon) below the warning threshold is a warning reason
//!   (`predicted_below`, same hysteresis and hold): it can only add a reason, so it raises the
//!   state, never lowers it. A sample without valid rates has no prediction: a notice, or a
//!   FAULT (`prediction_missing`) where `prediction_required`.
//! - Neural prediction: the network's own estimate at the extrapolated configuration
//!   `q + q_dot x horizon` (from the infer stage, for the same `horizon_ms`) below the warning
//!   threshold is `predicted_below` too, with its own hysteresis latch; fused like the neural
//!   distance (it arrives with it), so it only raises the state, never lowers it, and is never a
//!   FAULT by itself.
//! - Mesh rule: a sample that carries the mesh surface clearance (the Gen3 link meshes' convex
//!   hulls; [`Policy::on_analytical_with_mesh`]) below `warn_mesh_m` is a warning reason
//!   (`mesh_below`, hysteresis to its clearing level, same hold): one more reason, it raises the
//!   state and never lowers it. A sample without one leaves the mesh rule silent (the distance
//!   stage computes it exactly when `[distance] mesh = true`, and then on every valid sample).
//! - Three and four arms ([`Policy::set_pairs`], docs/alert.md): every distance rule is judged
//!   per pair of arms with its own latch (axis, surface, mesh, the analytical prediction from the
//!   pair's own distance and rate, and with per-pair neural estimates ([`NeuralPairs`]) the
//!   neural distance, the network's prediction and the disagreement of each pair's two
//!   estimates); the decision names the closest pair whose latches warn. One pair (two arms)
//!   is exactly the rules above.

use crate::config::AlertConfig;
use crate::reasons::{AlertState, Reasons};
use serde::Serialize;
use std::collections::VecDeque;

/// The analytical clearance of one sample (from the distance stage).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnalyticalInput {
    pub seq: u64,
    /// CLOCK_MONOTONIC at acquisition (ns); 0 = missing, which is invalid.
    pub t_acquired_ns: u64,
    /// Axis-to-axis minimum distance (m).
    pub axis_m: f64,
    /// Capsule surface distance (m; negative when the capsules overlap).
    pub surface_m: f64,
    /// The upstream validity flag (false if any stage flagged the sample).
    pub valid: bool,
    /// The closest link pair (1-based, 8 = tool; 0 = unknown).
    pub link_r1: u8,
    pub link_r2: u8,
}

/// One pair of arms' analytical clearance (the distance stage's per-pair values): the policy
/// judges every pair with its own hysteresis ([`Policy::set_pairs`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairInput {
    /// The pair's arms, 1-based, the lower first.
    pub arms: [u8; 2],
    pub axis_m: f64,
    pub surface_m: f64,
    /// The pair's closest links (1-based, 8 = tool), `arms[0]`'s first.
    pub links: [u8; 2],
    /// The rates of the pair's axis and surface distances (m/s, negative = closing; NaN when
    /// the sample has none): the pair's own prediction.
    pub axis_rate_m_s: f64,
    pub surface_rate_m_s: f64,
    /// The pair's mesh surface clearance (m; NaN when it has none: a sample with a mesh
    /// clearance then judges the pair at the sample's minimum, never above it).
    pub mesh_m: f64,
}

impl PairInput {
    pub const NONE: PairInput = PairInput {
        arms: [0; 2],
        axis_m: f64::NAN,
        surface_m: f64::NAN,
        links: [0; 2],
        axis_rate_m_s: f64::NAN,
        surface_rate_m_s: f64::NAN,
        mesh_m: f64::NAN,
    };
}

/// Most pairs a sample carries (four arms).
pub const MAX_PAIRS: usize = 6;

/// A pair and its links in words: "arm 1 and arm 3, links 6 and 7" ("" for no pair).
pub fn pair_words(arms: [u8; 2], links: [u8; 2]) -> String {
    if arms[0] == 0 {
        return String::new();
    }
    let link = |l: u8| {
        if l == 8 {
            "tool".to_string()
        } else {
            l.to_string()
        }
    };
    let mut out = format!("arm {} and arm {}", arms[0], arms[1]);
    if links[0] != 0 {
        out.push_str(&format!(
            ", links {} and {}",
            link(links[0]),
            link(links[1])
        ));
    }
    out
}

/// The arms of a `bad_arms` mask in words: "arm 3 invalid", "arms 2 and 4 invalid" ("" for 0).
pub fn bad_arms_words(bits: u8) -> String {
    let arms: Vec<String> = (0..8)
        .filter(|k| bits & (1 << k) != 0)
        .map(|k| (k + 1).to_string())
        .collect();
    match arms.len() {
        0 => String::new(),
        1 => format!("arm {} invalid", arms[0]),
        _ => format!(
            "arms {} and {} invalid",
            arms[..arms.len() - 1].join(", "),
            arms[arms.len() - 1]
        ),
    }
}

/// The rates of change of one sample's analytical distances (from the distance stage), m/s,
/// negative = closing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RateInput {
    pub axis_m_s: f64,
    pub surface_m_s: f64,
}

/// What the rates say about the next `horizon_ms`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Prediction {
    /// d/dt of the axis distance (m/s).
    pub axis_rate_m_s: f64,
    /// The axis distance predicted at the horizon, `axis + rate x horizon`, at least 0 (m).
    pub predicted_axis_m: f64,
    /// The surface distance predicted at the horizon (m).
    pub predicted_surface_m: f64,
    /// Time until the axis distance reaches `warn_axis_m` at the current rate (s): 0 at or
    /// below it, infinite when it is not closing.
    pub time_to_threshold_s: f64,
}

/// The neural estimate of one sample (from the infer stage).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeuralInput {
    pub seq: u64,
    pub t_acquired_ns: u64,
    /// Estimated axis-to-axis minimum distance (m).
    pub distance_m: f64,
    pub valid: bool,
    /// The network's estimate at the extrapolated configuration `q + q_dot x horizon` (m): its
    /// own prediction, for the policy's `horizon_ms` (infer reads it from `[alert]` too).
    pub extrapolated: Option<f64>,
    /// Every pair's estimate (three and four arms); [`NeuralPairs::NONE`] for two arms, whose
    /// one pair is `distance_m` itself.
    pub pairs: NeuralPairs,
}

/// The neural estimate of every pair of arms of one sample (the infer stage's per-pair batch),
/// in the order of the analytical pairs ([`Policy::set_pairs`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeuralPairs {
    /// Pairs carried; 0 or 1: the estimate is judged by its minimum alone (two arms).
    pub count: usize,
    /// Each pair's estimated axis distance (m).
    pub distance_m: [f64; MAX_PAIRS],
    /// Each pair's estimate at the extrapolated configuration (m; NaN: none).
    pub extrapolated_m: [f64; MAX_PAIRS],
}

impl NeuralPairs {
    pub const NONE: NeuralPairs = NeuralPairs {
        count: 0,
        distance_m: [f64::NAN; MAX_PAIRS],
        extrapolated_m: [f64::NAN; MAX_PAIRS],
    };

    /// Every pair carried is a distance (finite, not negative): a pair without one makes the
    /// whole estimate unusable (missing), never a pair silently left out.
    fn usable(&self) -> bool {
        self.count <= 1
            || (self.count <= MAX_PAIRS
                && self.distance_m[..self.count]
                    .iter()
                    .all(|d| d.is_finite() && *d >= 0.0))
    }
}

/// What Health says about the pipeline.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HealthInput {
    /// Bit i set: stage i is dead, restarting or has lost its input.
    pub stages_down: u32,
    /// The supervisor saw a budget violation since its last Health.
    pub budget_violated: bool,
}

/// What produced a decision.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DecisionSource {
    /// An analytical sample (the fast path).
    Analytical,
    /// A neural estimate fused into an already decided sample.
    Neural,
    /// A deadline: the analytical input or Health fell silent.
    Deadline,
    /// A Health report (dead stage, missed budget).
    Health,
}

/// The alert state after one input, with what it was decided on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    /// The seq decided (the last analytical seq for deadline and health decisions; 0 before any).
    pub seq: u64,
    pub t_acquired_ns: u64,
    /// The time of the decision (the caller's clock).
    pub t_ns: u64,
    pub state: AlertState,
    /// The reasons active now plus those that raised the current state (kept while it is held).
    pub reasons: Reasons,
    /// The reasons active now only: `state > active.state()` means the state is held.
    pub active: Reasons,
    pub axis_m: f64,
    pub surface_m: f64,
    /// The fused neural estimate, if any.
    pub neural_m: Option<f64>,
    /// The sample's mesh surface clearance, when it carried one.
    pub mesh_m: Option<f64>,
    pub link_r1: u8,
    pub link_r2: u8,
    /// The pair of arms the decision is about (1-based): the closest of the pairs that raised
    /// a warning, else the closest pair; `link_r1` / `link_r2` are its links. `[0, 0]` before
    /// any data.
    pub arms: [u8; 2],
    /// Bit k: arm k + 1 was invalid or lost in the decided sample (a FAULT names it).
    pub bad_arms: u8,
    pub source: DecisionSource,
    /// The neural estimate of this seq is still awaited (it may raise the state).
    pub provisional: bool,
    /// The prediction of this sample, when it had valid rates and the prediction is on.
    pub prediction: Option<Prediction>,
    /// The fused neural estimate at the extrapolated configuration (the network's own
    /// prediction over `horizon_ms`), if any.
    pub neural_predicted_m: Option<f64>,
    /// While the state is held (`state > active.state()`: what raised it no longer holds), the
    /// fresh samples without such a reason still needed before it may drop; 0 otherwise.
    pub hold_left: u32,
    /// The warning reasons active only through their hysteresis: the estimate is back at or
    /// above its warning level but not yet at its clearing level.
    pub clearing: Reasons,
}

/// One change of the final state: a line of the event log.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Transition {
    pub seq: u64,
    pub t_ns: u64,
    pub t_acquired_ns: u64,
    pub from: AlertState,
    pub to: AlertState,
    /// The alarm priority of the new state (IEC 60601-1-8; [`crate::priority`]).
    pub priority: crate::priority::AlarmPriority,
    pub reasons: Vec<&'static str>,
    pub reason_bits: u32,
    pub axis_m: Option<f64>,
    pub surface_m: Option<f64>,
    pub neural_m: Option<f64>,
    /// The mesh surface clearance (m), when the decided sample carried one.
    pub mesh_m: Option<f64>,
    pub link_r1: u8,
    pub link_r2: u8,
    /// The pair of arms the decision is about (1-based; 0 = none).
    pub arms: [u8; 2],
    /// That pair and its links in words ("arm 1 and arm 3, links 6 and 7"; "" = none).
    pub pair: String,
    /// Bit k: arm k + 1 invalid or lost; in words in `arms_invalid` ("arm 3 invalid").
    pub bad_arms: u8,
    pub arms_invalid: String,
    pub source: DecisionSource,
    /// The axis distance rate (m/s), when the decision had a prediction.
    pub axis_rate_m_s: Option<f64>,
    /// The axis distance predicted at the horizon (m), when the decision had a prediction.
    pub predicted_axis_m: Option<f64>,
    /// Time to the warning threshold at the current rate (s); null when not closing or
    /// without a prediction.
    pub time_to_threshold_s: Option<f64>,
    /// The network's own prediction over the horizon (m), when the decision fused one.
    pub neural_predicted_m: Option<f64>,
}

/// Running counts, for the status line and the final summary.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    pub analytical: u64,
    /// Samples missing from the sequence (sum of gap sizes) and steps back.
    pub seq_gaps: u64,
    pub invalid: u64,
    pub budget_misses: u64,
    pub neural_fused: u64,
    /// Neural estimates that arrived after their budget (or after their seq was finalized).
    pub neural_late: u64,
    /// Samples finalized without a timely valid neural estimate.
    pub neural_missing: u64,
    /// Times the analytical input or Health fell silent beyond its deadline.
    pub stale: u64,
    pub warnings: u64,
    pub faults: u64,
    /// Samples decided without a prediction (rates missing or invalid) while it was on.
    pub prediction_unavailable: u64,
    /// Fused neural estimates that carried the network's own prediction over the horizon.
    pub neural_predictions: u64,
}

/// The part of the state that a sample changes; copied to decide a sample again.
#[derive(Clone, Copy, Debug)]
struct Core {
    state: AlertState,
    /// The reasons that raised the current state, accumulated while it lasts.
    cause: Reasons,
    /// Hysteresis latches: AXIS_BELOW, SURFACE_BELOW, NEURAL_BELOW, MESH_BELOW, PREDICTED_BELOW.
    below: Reasons,
    /// Per pair of arms, its own latches (AXIS_BELOW, SURFACE_BELOW, MESH_BELOW,
    /// PREDICTED_BELOW, and with per-pair neural estimates NEURAL_BELOW and the neural
    /// prediction's): `below` holds their OR.
    pair_below: [Reasons; MAX_PAIRS],
    /// Consecutive samples without a warning reason.
    clean_warning: u32,
    /// Consecutive samples without a fault reason.
    clean_fault: u32,
    disagree_run: u32,
    neural_miss_run: u32,
}

#[derive(Clone, Copy, Debug)]
enum NeuralStatus {
    /// Still awaited: no neural information for this decision.
    Pending,
    /// The neural distance and, when usable, the network's own prediction over the horizon.
    Fused(Fused),
    /// The pipeline runs without the neural path.
    Disabled,
}

/// A fused neural estimate: its minimum, the network's own prediction over the horizon (when
/// usable), and every pair's (their extrapolations NaN where not usable).
#[derive(Clone, Copy, Debug)]
struct Fused {
    distance: f64,
    extrapolated: Option<f64>,
    pairs: NeuralPairs,
}

/// A provisional decision waiting for its neural estimate.
#[derive(Clone, Copy, Debug)]
struct Pending {
    before: Core,
    sample: Analytical,
    decision: Decision,
}

/// What one analytical sample brings to a decision: the estimate, the reasons from outside the
/// policy, the prediction and the mesh clearance.
#[derive(Clone, Copy, Debug)]
struct Analytical {
    input: AnalyticalInput,
    external: Reasons,
    prediction: Option<Prediction>,
    /// Every pair's own prediction (one pair: `prediction` itself).
    pair_predictions: [Option<Prediction>; MAX_PAIRS],
    mesh: Option<f64>,
    pairs: [PairInput; MAX_PAIRS],
    pair_count: usize,
    bad_arms: u8,
}

/// What [`Policy::set_pairs`] gave for the next analytical sample.
#[derive(Clone, Copy)]
struct NextPairs {
    pairs: [PairInput; MAX_PAIRS],
    count: usize,
    bad_arms: u8,
    lagging_arms: u8,
}

/// Neural estimates that arrived before their analytical sample.
const EARLY_NEURAL_CAP: usize = 64;

/// The hysteresis latch of the network's own prediction in `Core::below`: a bit of no reason,
/// never shown (the reason it raises is PREDICTED_BELOW).
const NEURAL_PREDICTED_LATCH: Reasons = Reasons(1 << 31);

/// A pair's latches that make it a warning pair (the one a decision names).
const PAIR_WARNING: Reasons = Reasons(
    Reasons::AXIS_BELOW.0
        | Reasons::SURFACE_BELOW.0
        | Reasons::MESH_BELOW.0
        | Reasons::PREDICTED_BELOW.0
        | Reasons::NEURAL_BELOW.0
        | NEURAL_PREDICTED_LATCH.0,
);

pub struct Policy {
    config: AlertConfig,
    surface_clear_m: Option<f64>,
    /// The mesh rule's warning and clearing levels (None: off).
    mesh_levels: Option<(f64, f64)>,
    core: Core,
    last_seq: Option<u64>,
    /// Acquisition time of the latest fresh, valid analytical sample (the start time before
    /// any): the age of the decision is measured from it.
    last_fresh_ns: u64,
    stale: bool,
    stages_down: u32,
    /// The supervisor reported a missed budget: shown as a notice on the next decision.
    health_budget_notice: bool,
    last_health_ns: u64,
    health_silent: bool,
    early_neural: VecDeque<NeuralInput>,
    /// The latest fused neural estimate and its sample's acquisition time.
    last_neural: Option<(f64, u64)>,
    pending: Option<Pending>,
    /// The pairs of the next analytical sample ([`Policy::set_pairs`]); none: its one pair.
    next_pairs: Option<NextPairs>,
    /// The last analytical sample's lagging arms: a blindness the deadline declares (no sample
    /// to judge) names them, the arm whose data stopped.
    last_lagging: u8,
    last: Decision,
    final_state: AlertState,
    transitions: Vec<Transition>,
    counters: Counters,
}

impl Policy {
    /// A policy started at `start_ns` (deadlines count from there). It starts in FAULT.
    pub fn new(config: AlertConfig, start_ns: u64) -> Self {
        let core = Core {
            state: AlertState::Fault,
            cause: Reasons::STALE_INPUT,
            below: Reasons::NONE,
            pair_below: [Reasons::NONE; MAX_PAIRS],
            // No warning has been seen: none is held once the start-up FAULT clears.
            clean_warning: u32::MAX,
            clean_fault: 0,
            disagree_run: 0,
            neural_miss_run: 0,
        };
        let last = Decision {
            seq: 0,
            t_acquired_ns: 0,
            t_ns: start_ns,
            state: AlertState::Fault,
            reasons: Reasons::STALE_INPUT,
            active: Reasons::STALE_INPUT,
            axis_m: f64::NAN,
            surface_m: f64::NAN,
            neural_m: None,
            mesh_m: None,
            link_r1: 0,
            link_r2: 0,
            arms: [0; 2],
            bad_arms: 0,
            source: DecisionSource::Deadline,
            provisional: false,
            prediction: None,
            neural_predicted_m: None,
            hold_left: 0,
            clearing: Reasons::NONE,
        };
        Policy {
            surface_clear_m: config.surface_clear_m(),
            mesh_levels: config.mesh_levels(),
            config,
            core,
            last_seq: None,
            last_fresh_ns: start_ns,
            stale: false,
            stages_down: 0,
            health_budget_notice: false,
            last_health_ns: start_ns,
            health_silent: false,
            early_neural: VecDeque::with_capacity(EARLY_NEURAL_CAP),
            last_neural: None,
            pending: None,
            next_pairs: None,
            last_lagging: 0,
            last,
            final_state: AlertState::Fault,
            transitions: Vec::new(),
            counters: Counters::default(),
        }
    }

    pub fn config(&self) -> &AlertConfig {
        &self.config
    }

    pub fn state(&self) -> AlertState {
        self.core.state
    }

    /// Blind (no fresh valid decision within the staleness limit), or a required Health is
    /// silent beyond its deadline.
    pub fn silent(&self) -> bool {
        self.stale || self.health_silent
    }

    /// The latest decision (provisional or final).
    pub fn last_decision(&self) -> &Decision {
        &self.last
    }

    /// The latest fused neural estimate (m) and the acquisition time of its sample (ns).
    pub fn last_neural(&self) -> Option<(f64, u64)> {
        self.last_neural
    }

    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The transitions of the final state since the last call, in order.
    pub fn take_transitions(&mut self) -> Vec<Transition> {
        std::mem::take(&mut self.transitions)
    }

    /// The pairs of arms of the next analytical sample (three or four arms: 3 or 6 pairs, each
    /// judged with its own hysteresis; the input's values are their minimum), its invalid or
    /// lost arms (`bad_arms`, bit k = arm k + 1) and its lagging ones (`lagging_arms`: served,
    /// but far behind the others; a decision stale by its age names them among the bad arms,
    /// the arm that made it stale). Without a call, the sample is one pair, arms 1 and 2 (the
    /// two-arm pipeline: its behaviour unchanged).
    pub fn set_pairs(&mut self, pairs: &[PairInput], bad_arms: u8, lagging_arms: u8) {
        let mut all = [PairInput::NONE; MAX_PAIRS];
        let n = pairs.len().min(MAX_PAIRS);
        all[..n].copy_from_slice(&pairs[..n]);
        self.next_pairs = Some(NextPairs {
            pairs: all,
            count: n,
            bad_arms,
            lagging_arms,
        });
    }

    /// An analytical sample arrived at `t_ns`: decide it (the fast path). Without rates: with
    /// the prediction on, the sample has none (see [`Policy::on_analytical_with_rate`]).
    pub fn on_analytical(&mut self, input: AnalyticalInput, t_ns: u64) -> Decision {
        self.on_analytical_with_rate(input, None, t_ns)
    }

    /// An analytical sample with the rates of its distances arrived at `t_ns`: decide it.
    pub fn on_analytical_with_rate(
        &mut self,
        input: AnalyticalInput,
        rate: Option<RateInput>,
        t_ns: u64,
    ) -> Decision {
        self.on_analytical_with_mesh(input, rate, None, t_ns)
    }

    /// An analytical sample with the rates of its distances and its mesh surface clearance
    /// (m; None when the sample carries none) arrived at `t_ns`: decide it.
    pub fn on_analytical_with_mesh(
        &mut self,
        input: AnalyticalInput,
        rate: Option<RateInput>,
        mesh: Option<f64>,
        t_ns: u64,
    ) -> Decision {
        if let Some(p) = self.pending.take() {
            self.finalize_missing(p);
        }
        self.counters.analytical += 1;
        let mut external = self.sample_faults(&input, t_ns);
        let next = self.next_pairs.take();
        let (pairs, pair_count, mut bad_arms) = match next {
            Some(NextPairs {
                pairs,
                count,
                bad_arms,
                ..
            }) if count > 0 => (pairs, count, bad_arms),
            other => {
                let mut p = [PairInput::NONE; MAX_PAIRS];
                p[0] = PairInput {
                    arms: [1, 2],
                    axis_m: input.axis_m,
                    surface_m: input.surface_m,
                    links: [input.link_r1, input.link_r2],
                    axis_rate_m_s: rate.map_or(f64::NAN, |r| r.axis_m_s),
                    surface_rate_m_s: rate.map_or(f64::NAN, |r| r.surface_m_s),
                    mesh_m: mesh.unwrap_or(f64::NAN),
                };
                (p, 1, other.map_or(0, |o| o.bad_arms))
            }
        };
        self.last_lagging = next.map_or(0, |o| o.lagging_arms);
        if external.intersects(Reasons::STALE_INPUT) {
            // Stale because an arm's reading lags: the FAULT names that arm from its first
            // decision, before the source stops serving the reading (and names it lost).
            bad_arms |= self.last_lagging;
        }
        let prediction = self.predict(&input, rate);
        // Every pair predicted from its own distances and rates (one pair: the sample's own).
        // A pair that cannot be predicted makes the sample's prediction missing (a notice, or a
        // FAULT where required); the pairs that can still judge.
        let mut pair_predictions = [None; MAX_PAIRS];
        let mut prediction_missing = prediction.is_none();
        if pair_count == 1 {
            pair_predictions[0] = prediction;
        } else {
            for (out, pi) in pair_predictions.iter_mut().zip(&pairs[..pair_count]) {
                *out = self.predict_distances(
                    input.valid,
                    (pi.axis_m, pi.surface_m),
                    (pi.axis_rate_m_s, pi.surface_rate_m_s),
                );
                prediction_missing |= out.is_none();
            }
        }
        let predicting = self.config.horizon_ms > 0;
        if predicting && prediction_missing && !external.intersects(Reasons::INVALID_DATA) {
            external |= if self.config.prediction_required {
                Reasons::PREDICTION_MISSING
            } else {
                Reasons::PREDICTION_UNAVAILABLE
            };
            self.counters.prediction_unavailable += 1;
        }

        // A neural estimate that came first is fused now; older early ones will never match.
        let mut neural = if !self.config.use_neural {
            NeuralStatus::Disabled
        } else {
            NeuralStatus::Pending
        };
        while let Some(n) = self.early_neural.front().copied() {
            if n.seq > input.seq {
                break;
            }
            self.early_neural.pop_front();
            if n.seq == input.seq {
                neural = NeuralStatus::Fused(self.fused(&n));
                self.last_neural = Some((n.distance_m, n.t_acquired_ns));
            }
        }

        let before = self.core;
        let sample = Analytical {
            input,
            external,
            prediction,
            pair_predictions,
            mesh,
            pairs,
            pair_count,
            bad_arms,
        };
        let decision = self.decide(&sample, neural, t_ns, DecisionSource::Analytical);
        if matches!(neural, NeuralStatus::Pending) {
            self.pending = Some(Pending {
                before,
                sample,
                decision,
            });
        } else {
            if let NeuralStatus::Fused(f) = neural {
                self.counters.neural_fused += 1;
                self.counters.neural_predictions += u64::from(f.extrapolated.is_some());
            }
            self.record_final(&decision);
        }
        self.last = decision;
        decision
    }

    /// A neural estimate arrived at `t_ns`. Returns a new decision when it raised the state of
    /// its (already decided) sample.
    pub fn on_neural(&mut self, input: NeuralInput, t_ns: u64) -> Option<Decision> {
        if !self.config.use_neural {
            return None;
        }
        let age_ns = t_ns.saturating_sub(input.t_acquired_ns);
        let usable = input.valid
            && input.t_acquired_ns != 0
            && input.distance_m.is_finite()
            && input.distance_m >= 0.0
            && input.pairs.usable()
            && age_ns <= self.config.neural_budget_us * 1_000;
        let late = age_ns > self.config.neural_budget_us * 1_000;

        if let Some(p) = self.pending {
            if p.sample.input.seq == input.seq {
                self.pending = None;
                if !usable {
                    if late {
                        self.counters.neural_late += 1;
                    }
                    self.finalize_missing(p);
                    return None;
                }
                // Decide the sample again from the state before it, now with both estimates.
                self.core = p.before;
                let f = self.fused(&input);
                let mut fused = self.decide(
                    &p.sample,
                    NeuralStatus::Fused(f),
                    t_ns,
                    DecisionSource::Neural,
                );
                debug_assert!(fused.state >= p.decision.state);
                if fused.state < p.decision.state {
                    // Cannot happen (neural reasons only add); never let neural lower a state.
                    fused.state = p.decision.state;
                    self.core.state = p.decision.state;
                }
                self.counters.neural_fused += 1;
                self.counters.neural_predictions += u64::from(f.extrapolated.is_some());
                self.last_neural = Some((input.distance_m, input.t_acquired_ns));
                self.record_final(&fused);
                let raised = fused.state != p.decision.state;
                self.last = fused;
                return raised.then_some(fused);
            }
        }
        let ahead = self.last_seq.is_none_or(|s| input.seq > s);
        if ahead && usable {
            if self.early_neural.len() == EARLY_NEURAL_CAP {
                self.early_neural.pop_front();
            }
            self.early_neural.push_back(input);
        } else if late || !ahead {
            self.counters.neural_late += 1;
        }
        None
    }

    /// No more input will come (end of a replay or of a run): the pending decision, if any,
    /// becomes final without its neural estimate.
    pub fn finish(&mut self) {
        if let Some(p) = self.pending.take() {
            self.finalize_missing(p);
        }
    }

    /// A Health report arrived at `t_ns`. Returns a decision when it changed the state.
    pub fn on_health(&mut self, health: HealthInput, t_ns: u64) -> Option<Decision> {
        self.last_health_ns = t_ns;
        self.health_silent = false;
        self.stages_down = health.stages_down;
        if health.budget_violated {
            // Counted and shown with the next decision; blindness is judged by the age alone.
            self.counters.budget_misses += 1;
            self.health_budget_notice = true;
        }
        if self.stages_down == 0 {
            return None;
        }
        self.external_step(Reasons::NONE, t_ns, DecisionSource::Health)
    }

    /// Time passed (a deadline or a periodic tick at `t_ns`): checks the analytical and Health
    /// deadlines and the neural budget of the pending sample. Returns a decision when the state
    /// changed.
    pub fn on_tick(&mut self, t_ns: u64) -> Option<Decision> {
        if let Some(p) = self.pending {
            let budget_ns = self.config.neural_budget_us * 1_000;
            if t_ns.saturating_sub(p.sample.input.t_acquired_ns) > budget_ns {
                self.pending = None;
                self.finalize_missing(p);
            }
        }
        let blind =
            t_ns.saturating_sub(self.last_fresh_ns) > self.config.staleness_limit_ms * 1_000_000;
        if blind && !self.stale {
            self.stale = true;
            self.counters.stale += 1;
        }
        let health_silent = self.config.health_deadline_ms > 0
            && t_ns.saturating_sub(self.last_health_ns)
                > self.config.health_deadline_ms * 1_000_000;
        if health_silent && !self.health_silent {
            self.health_silent = true;
            self.counters.stale += 1;
        }
        if !(self.stale || self.health_silent || self.stages_down != 0) {
            return None;
        }
        self.external_step(Reasons::NONE, t_ns, DecisionSource::Deadline)
    }

    /// A network's prediction, when the prediction is on and it is a distance (finite, not
    /// negative).
    fn neural_ahead(&self, e: f64) -> Option<f64> {
        (self.config.horizon_ms > 0 && e.is_finite() && e >= 0.0).then_some(e)
    }

    /// A usable neural estimate as fused: its own predictions kept only where usable.
    fn fused(&self, n: &NeuralInput) -> Fused {
        let mut pairs = n.pairs;
        for e in &mut pairs.extrapolated_m {
            *e = self.neural_ahead(*e).unwrap_or(f64::NAN);
        }
        Fused {
            distance: n.distance_m,
            extrapolated: n.extrapolated.and_then(|e| self.neural_ahead(e)),
            pairs,
        }
    }

    /// The prediction of a sample: none when the prediction is off, the sample's distances are
    /// not usable, or its rates are missing or not finite.
    fn predict(&self, a: &AnalyticalInput, rate: Option<RateInput>) -> Option<Prediction> {
        let rate = rate?;
        self.predict_distances(
            a.valid,
            (a.axis_m, a.surface_m),
            (rate.axis_m_s, rate.surface_m_s),
        )
    }

    /// The prediction of one pair's (or the minimum's) axis and surface distances from their
    /// rates: none when the prediction is off or any of them is not usable.
    fn predict_distances(
        &self,
        valid: bool,
        (axis_m, surface_m): (f64, f64),
        (axis_m_s, surface_m_s): (f64, f64),
    ) -> Option<Prediction> {
        let cfg = &self.config;
        let usable = cfg.horizon_ms > 0
            && valid
            && axis_m.is_finite()
            && surface_m.is_finite()
            && axis_m_s.is_finite()
            && surface_m_s.is_finite();
        if !usable {
            return None;
        }
        let horizon_s = cfg.horizon_ms as f64 / 1000.0;
        let time_to_threshold_s = if axis_m <= cfg.warn_axis_m {
            0.0
        } else if axis_m_s < 0.0 {
            (axis_m - cfg.warn_axis_m) / -axis_m_s
        } else {
            f64::INFINITY
        };
        Some(Prediction {
            axis_rate_m_s: axis_m_s,
            predicted_axis_m: (axis_m + axis_m_s * horizon_s).max(0.0),
            predicted_surface_m: surface_m + surface_m_s * horizon_s,
            time_to_threshold_s,
        })
    }

    /// Fault and notice reasons of a sample that do not depend on the policy state.
    fn sample_faults(&mut self, input: &AnalyticalInput, t_ns: u64) -> Reasons {
        let mut r = Reasons::NONE;
        if let Some(last) = self.last_seq {
            if input.seq != last.wrapping_add(1) {
                r |= Reasons::SEQ_GAP;
                self.counters.seq_gaps += input.seq.saturating_sub(last + 1).max(1);
            }
        }
        self.last_seq = Some(input.seq);
        let distances_ok =
            input.axis_m.is_finite() && input.axis_m >= 0.0 && input.surface_m.is_finite();
        if !input.valid || !distances_ok || input.t_acquired_ns == 0 {
            r |= Reasons::INVALID_DATA;
            self.counters.invalid += 1;
        }
        let age_ns = t_ns.saturating_sub(input.t_acquired_ns);
        if age_ns > self.config.staleness_limit_ms * 1_000_000 {
            // Decided on data older than the limit: the system was blind meanwhile.
            r |= Reasons::STALE_INPUT;
            self.counters.stale += 1;
        } else if age_ns > self.config.analytical_budget_us * 1_000 {
            r |= Reasons::MISSED_BUDGET;
            self.counters.budget_misses += 1;
        }
        if std::mem::take(&mut self.health_budget_notice) {
            r |= Reasons::MISSED_BUDGET;
        }
        if !r.intersects(Reasons::INVALID_DATA | Reasons::STALE_INPUT) {
            // A fresh valid decision: the system sees again.
            self.last_fresh_ns = self.last_fresh_ns.max(input.t_acquired_ns);
            self.stale = false;
        }
        r | self.condition_faults()
    }

    /// Faults from lasting conditions: dead stages, silent Health, silent analytical input.
    fn condition_faults(&self) -> Reasons {
        let mut r = Reasons::NONE;
        r.set(Reasons::STAGE_DOWN, self.stages_down != 0);
        r.set(Reasons::STALE_INPUT, self.stale || self.health_silent);
        r
    }

    /// Decide one sample: hysteresis on each estimate, runs of disagreement and missing neural
    /// estimates, then the state with its hold times.
    fn decide(
        &mut self,
        sample: &Analytical,
        neural: NeuralStatus,
        t_ns: u64,
        source: DecisionSource,
    ) -> Decision {
        let Analytical {
            input: ref a,
            external,
            prediction,
            ref pair_predictions,
            mesh,
            ref pairs,
            pair_count,
            bad_arms,
        } = *sample;
        let cfg = &self.config;
        let core = &mut self.core;
        let mut active = external;
        let mut clearing = Reasons::NONE;
        let analytical_ok = !external.intersects(Reasons::INVALID_DATA);

        // The pair the decision is about: the closest warning pair, else the closest pair.
        let closest = (0..pair_count)
            .min_by(|&x, &y| pairs[x].axis_m.total_cmp(&pairs[y].axis_m))
            .unwrap_or(0);
        if analytical_ok {
            // Every pair with its own hysteresis: a pair leaving its warning never hides
            // another entering one, and each clears at its own clearing level.
            let (mut axis_any, mut axis_warn) = (false, false);
            let (mut surface_any, mut surface_warn) = (false, false);
            for (p, pi) in pairs[..pair_count].iter().enumerate() {
                let latch = &mut core.pair_below[p];
                let axis = pi.axis_m < cfg.warn_axis_m
                    || (latch.contains(Reasons::AXIS_BELOW) && pi.axis_m < cfg.clear_axis_m);
                latch.set(Reasons::AXIS_BELOW, axis);
                axis_any |= axis;
                axis_warn |= pi.axis_m < cfg.warn_axis_m;
                if let (Some(warn), Some(clear)) = (cfg.warn_surface_m, self.surface_clear_m) {
                    let surface = pi.surface_m < warn
                        || (latch.contains(Reasons::SURFACE_BELOW) && pi.surface_m < clear);
                    latch.set(Reasons::SURFACE_BELOW, surface);
                    surface_any |= surface;
                    surface_warn |= pi.surface_m < warn;
                }
            }
            core.below.set(Reasons::AXIS_BELOW, axis_any);
            clearing.set(Reasons::AXIS_BELOW, axis_any && !axis_warn);
            if cfg.warn_surface_m.is_some() && self.surface_clear_m.is_some() {
                core.below.set(Reasons::SURFACE_BELOW, surface_any);
                clearing.set(Reasons::SURFACE_BELOW, surface_any && !surface_warn);
            }
            active |= core.below & (Reasons::AXIS_BELOW | Reasons::SURFACE_BELOW);
        }

        // The mesh rule judges the samples that carry a finite mesh clearance (a non-finite
        // one never reaches here: the distance stage flags the sample COMPUTE_FAILED), every
        // pair at its own mesh clearance with its own latch; a pair without one at the
        // sample's minimum.
        let mesh = mesh.filter(|m| m.is_finite());
        let (mut mesh_any, mut mesh_warn_any) = (false, false);
        for (p, pi) in pairs[..pair_count].iter().enumerate() {
            let latch = &mut core.pair_below[p];
            let m = match mesh {
                Some(_) if pair_count > 1 && pi.mesh_m.is_finite() => Some(pi.mesh_m),
                other => other,
            };
            let (below, warn_now) = match (self.mesh_levels, m) {
                (Some((warn, clear)), Some(m)) if analytical_ok => (
                    m < warn || (latch.contains(Reasons::MESH_BELOW) && m < clear),
                    m < warn,
                ),
                _ => (false, false),
            };
            latch.set(Reasons::MESH_BELOW, below);
            mesh_any |= below;
            mesh_warn_any |= warn_now;
        }
        core.below.set(Reasons::MESH_BELOW, mesh_any);
        active.set(Reasons::MESH_BELOW, mesh_any);
        clearing.set(Reasons::MESH_BELOW, mesh_any && !mesh_warn_any);

        // The predicted distances against the same thresholds and hysteresis: one more warning
        // reason, so the prediction can raise the state and never lower it. Every pair from
        // its own distances and rates, with its own latch: a pair that is not the closest but
        // closes fast warns too.
        // (warn: below the warning level itself rather than only within the hysteresis)
        let (mut predicted, mut predicted_warn) = (false, false);
        for (p, pp) in pair_predictions[..pair_count].iter().enumerate() {
            let latch = &mut core.pair_below[p];
            let (below, warn_now) = match pp {
                Some(pp) if analytical_ok => {
                    let held = latch.contains(Reasons::PREDICTED_BELOW);
                    let axis_warn = pp.predicted_axis_m < cfg.warn_axis_m;
                    let axis = axis_warn || (held && pp.predicted_axis_m < cfg.clear_axis_m);
                    let (surface_warn, surface) = match (cfg.warn_surface_m, self.surface_clear_m) {
                        (Some(warn), Some(clear)) => {
                            let w = pp.predicted_surface_m < warn;
                            (w, w || (held && pp.predicted_surface_m < clear))
                        }
                        _ => (false, false),
                    };
                    (axis || surface, axis_warn || surface_warn)
                }
                _ => (false, false),
            };
            latch.set(Reasons::PREDICTED_BELOW, below);
            predicted |= below;
            predicted_warn |= warn_now;
        }
        core.below.set(Reasons::PREDICTED_BELOW, predicted);
        active.set(Reasons::PREDICTED_BELOW, predicted);
        clearing.set(Reasons::PREDICTED_BELOW, predicted && !predicted_warn);

        // The runs as they stood before this sample count too, so that a fused estimate never
        // clears a reason the provisional decision had.
        let (disagree_before, miss_before) = (core.disagree_run, core.neural_miss_run);
        let mut neural_m = None;
        let mut neural_predicted_m = None;
        match neural {
            NeuralStatus::Fused(f) => {
                neural_m = Some(f.distance);
                neural_predicted_m = f.extrapolated;
                // Per pair when the estimate carries every analytical pair (each pair's neural
                // estimate against that pair's analytical distance, each with its own latches);
                // else (two arms) the minimum against the minimum.
                let per_pair = f.pairs.count > 1 && f.pairs.count == pair_count;
                let judged = if per_pair { pair_count } else { 1 };
                let (mut ahead_any, mut ahead_warn) = (false, false);
                let (mut below_any, mut below_warn) = (false, false);
                let mut disagree = false;
                // p indexes four parallel arrays (the estimates, the pairs, their latches).
                #[allow(clippy::needless_range_loop)]
                for p in 0..judged {
                    let (n, ext, axis, latch) = if per_pair {
                        let e = f.pairs.extrapolated_m[p];
                        (
                            f.pairs.distance_m[p],
                            e.is_finite().then_some(e),
                            pairs[p].axis_m,
                            &mut core.pair_below[p],
                        )
                    } else {
                        (f.distance, f.extrapolated, a.axis_m, &mut core.below)
                    };
                    // The network's own prediction: its own latch, the same thresholds and
                    // hysteresis as the analytical prediction, and the same reason.
                    let ahead = ext.is_some_and(|e| {
                        e < cfg.warn_axis_m
                            || (latch.contains(NEURAL_PREDICTED_LATCH) && e < cfg.clear_axis_m)
                    });
                    latch.set(NEURAL_PREDICTED_LATCH, ahead);
                    ahead_any |= ahead;
                    ahead_warn |= ext.is_some_and(|e| e < cfg.warn_axis_m);
                    let below = n < cfg.warn_axis_m
                        || (latch.contains(Reasons::NEURAL_BELOW) && n < cfg.clear_axis_m);
                    latch.set(Reasons::NEURAL_BELOW, below);
                    below_any |= below;
                    below_warn |= n < cfg.warn_axis_m;
                    disagree |= (axis - n).abs() > cfg.disagreement_m;
                }
                if per_pair {
                    core.below.set(NEURAL_PREDICTED_LATCH, ahead_any);
                    core.below.set(Reasons::NEURAL_BELOW, below_any);
                } else {
                    // Judged on the minimum: no pair holds a neural latch of its own.
                    for latch in &mut core.pair_below[..pair_count] {
                        latch.set(NEURAL_PREDICTED_LATCH, false);
                        latch.set(Reasons::NEURAL_BELOW, false);
                    }
                }
                if ahead_any {
                    active |= Reasons::PREDICTED_BELOW;
                    if ahead_warn {
                        clearing.set(Reasons::PREDICTED_BELOW, false);
                    } else if !predicted {
                        clearing |= Reasons::PREDICTED_BELOW;
                    }
                }
                active.set(Reasons::NEURAL_BELOW, below_any);
                clearing.set(Reasons::NEURAL_BELOW, below_any && !below_warn);
                if analytical_ok && disagree {
                    core.disagree_run = core.disagree_run.saturating_add(1);
                } else if analytical_ok {
                    core.disagree_run = 0;
                }
                core.neural_miss_run = 0;
            }
            NeuralStatus::Pending | NeuralStatus::Disabled => {}
        }
        if cfg.use_neural {
            active.set(
                Reasons::DISAGREEMENT,
                disagree_before.max(core.disagree_run) >= cfg.disagreement_samples,
            );
            active.set(
                Reasons::NEURAL_MISSING,
                miss_before >= cfg.neural_miss_limit,
            );
        }

        // Named: the closest of the pairs whose own latches warn (any rule), else the closest.
        let mut about = closest;
        if analytical_ok && pair_count > 1 {
            let warned = (0..pair_count)
                .filter(|&p| core.pair_below[p].intersects(PAIR_WARNING))
                .min_by(|&x, &y| pairs[x].axis_m.total_cmp(&pairs[y].axis_m));
            about = warned.unwrap_or(closest);
        }
        let pair = pairs[about];
        let prediction = if pair_count > 1 {
            pair_predictions[about]
        } else {
            prediction
        };
        let state = step(core, cfg, active, true);
        let hold_left = hold_left(core, cfg, active);
        Decision {
            seq: a.seq,
            t_acquired_ns: a.t_acquired_ns,
            t_ns,
            state,
            reasons: active | core.cause,
            active,
            axis_m: a.axis_m,
            surface_m: a.surface_m,
            neural_m,
            mesh_m: mesh,
            link_r1: pair.links[0],
            link_r2: pair.links[1],
            arms: pair.arms,
            bad_arms,
            source,
            provisional: matches!(neural, NeuralStatus::Pending),
            prediction,
            neural_predicted_m,
            hold_left,
            clearing,
        }
    }

    /// A fault outside any sample (silence, Health): applied at once, no sample counted.
    fn external_step(
        &mut self,
        extra: Reasons,
        t_ns: u64,
        source: DecisionSource,
    ) -> Option<Decision> {
        if let Some(p) = self.pending.take() {
            self.finalize_missing(p);
        }
        let active = self.condition_faults() | extra;
        let before = self.core.state;
        let state = step(&mut self.core, &self.config, active, false);
        let mut bad_arms = self.last.bad_arms;
        if self.stale {
            // Blind while the last sample's data aged on one arm's reading: that arm.
            bad_arms |= self.last_lagging;
        }
        let decision = Decision {
            t_ns,
            state,
            hold_left: hold_left(&self.core, &self.config, active),
            clearing: Reasons::NONE,
            reasons: active | self.core.cause,
            active,
            source,
            provisional: false,
            bad_arms,
            ..self.last
        };
        self.record_final(&decision);
        self.last = decision;
        (state != before).then_some(decision)
    }

    /// The pending sample gets no neural estimate: its provisional decision is final.
    fn finalize_missing(&mut self, p: Pending) {
        self.counters.neural_missing += 1;
        self.core.neural_miss_run = self.core.neural_miss_run.saturating_add(1);
        let decision = Decision {
            provisional: false,
            ..p.decision
        };
        self.record_final(&decision);
    }

    fn record_final(&mut self, d: &Decision) {
        if d.state == self.final_state {
            return;
        }
        match d.state {
            AlertState::Warning => self.counters.warnings += 1,
            AlertState::Fault => self.counters.faults += 1,
            AlertState::Safe => {}
        }
        let finite = |v: f64| v.is_finite().then_some(v);
        self.transitions.push(Transition {
            seq: d.seq,
            t_ns: d.t_ns,
            t_acquired_ns: d.t_acquired_ns,
            from: self.final_state,
            to: d.state,
            priority: d.priority(),
            reasons: d.reasons.names(),
            reason_bits: d.reasons.bits(),
            axis_m: finite(d.axis_m),
            surface_m: finite(d.surface_m),
            neural_m: d.neural_m,
            mesh_m: d.mesh_m,
            link_r1: d.link_r1,
            link_r2: d.link_r2,
            arms: d.arms,
            pair: pair_words(d.arms, [d.link_r1, d.link_r2]),
            bad_arms: d.bad_arms,
            arms_invalid: bad_arms_words(d.bad_arms),
            source: d.source,
            axis_rate_m_s: d.prediction.map(|p| p.axis_rate_m_s),
            predicted_axis_m: d.prediction.map(|p| p.predicted_axis_m),
            time_to_threshold_s: d.prediction.and_then(|p| finite(p.time_to_threshold_s)),
            neural_predicted_m: d.neural_predicted_m,
        });
        self.final_state = d.state;
    }
}

/// The fresh samples a held state still needs before it may drop (0 when it is not held).
fn hold_left(core: &Core, cfg: &AlertConfig, active: Reasons) -> u32 {
    if core.state <= active.state() {
        return 0;
    }
    match core.state {
        AlertState::Fault => cfg.fault_hold_samples.saturating_sub(core.clean_fault),
        AlertState::Warning => cfg.hold_samples.saturating_sub(core.clean_warning),
        AlertState::Safe => 0,
    }
}

/// Move the state given the reasons active now. Raising is immediate; lowering waits for the
/// hold counts, which only fresh samples advance (`sample`), and any active reason resets.
fn step(core: &mut Core, cfg: &AlertConfig, active: Reasons, sample: bool) -> AlertState {
    let warning = active.intersects(Reasons::WARNING_MASK);
    let fault = active.intersects(Reasons::FAULT_MASK);
    core.clean_warning = match (warning, sample) {
        (true, _) => 0,
        (false, true) => core.clean_warning.saturating_add(1),
        (false, false) => core.clean_warning,
    };
    core.clean_fault = match (fault, sample) {
        (true, _) => 0,
        (false, true) => core.clean_fault.saturating_add(1),
        (false, false) => core.clean_fault,
    };
    let warning_held = warning || core.clean_warning < cfg.hold_samples;
    let next = match core.state {
        _ if fault => AlertState::Fault,
        AlertState::Fault if core.clean_fault < cfg.fault_hold_samples => AlertState::Fault,
        AlertState::Fault | AlertState::Warning if warning_held => AlertState::Warning,
        _ if warning => AlertState::Warning,
        _ => AlertState::Safe,
    };
    // Notices are shown while active, never held.
    let raising = Reasons(active.0 & !Reasons::NOTICE_MASK.0);
    if next == core.state {
        core.cause |= raising;
    } else {
        core.cause = raising;
    }
    core.state = next;
    next
}
