//! Between the pipeline's payloads (clearance-messages) and the policy's inputs and decisions.

use clearance_alert::{
    AlertState, AnalyticalInput, Decision, HealthInput, NeuralInput, NeuralPairs, PairInput,
    RateInput, Reasons, MAX_PAIRS,
};
use clearance_messages::alert::{estimates, reason};
use clearance_messages::health::fault;
use clearance_messages::{
    Alert, AlertState as WireState, Clearance, Health, NeuralClearance, StageStatus, Stamps,
    MAX_STAGES,
};

pub fn analytical(c: &Clearance) -> AnalyticalInput {
    AnalyticalInput {
        seq: c.seq,
        t_acquired_ns: c.t_acquired_ns,
        axis_m: c.axis.distance_m,
        surface_m: c.surface.distance_m,
        valid: c.is_valid(),
        link_r1: c.axis.link[0],
        link_r2: c.axis.link[1],
    }
}

/// Every pair of arms a Clearance carries (none on an invalid one: the policy then judges its
/// one top-level pair), for [`clearance_alert::Policy::set_pairs`]; the count of them. A
/// pair's rates only with the sample's (RATES_VALID), its mesh clearance only with the
/// sample's (MESH_VALID); NaN otherwise.
pub fn pairs(c: &Clearance) -> ([PairInput; MAX_PAIRS], usize) {
    let mut out = [PairInput::NONE; MAX_PAIRS];
    let n = c.pairs().len().min(MAX_PAIRS);
    let rates = c.rates().is_some();
    let mesh = c.mesh().is_some();
    for (o, p) in out.iter_mut().zip(c.pairs()) {
        *o = PairInput {
            arms: p.axis.arms,
            axis_m: p.axis.distance_m,
            surface_m: p.surface.distance_m,
            links: p.axis.link,
            axis_rate_m_s: if rates { p.axis_rate_m_s } else { f64::NAN },
            surface_rate_m_s: if rates { p.surface_rate_m_s } else { f64::NAN },
            mesh_m: if mesh { p.mesh.distance_m } else { f64::NAN },
        };
    }
    (out, n)
}

/// The mesh surface clearance of a Clearance, when it carries one (`[distance] mesh = true`).
pub fn mesh(c: &Clearance) -> Option<f64> {
    c.mesh().map(|m| m.distance_m)
}

/// The rates of a Clearance's distances, when it carries valid ones.
pub fn rate(c: &Clearance) -> Option<RateInput> {
    c.rates().map(|(axis_m_s, surface_m_s)| RateInput {
        axis_m_s,
        surface_m_s,
    })
}

/// A NeuralClearance with its per-pair estimates (three and four arms: `pair_count` > 1), each
/// pair's extrapolation only with EXTRAPOLATED_VALID (NaN otherwise).
pub fn neural(n: &NeuralClearance) -> NeuralInput {
    let count = usize::from(n.pair_count).min(MAX_PAIRS);
    let mut pairs = NeuralPairs::NONE;
    if count > 1 {
        let extrapolated = n.extrapolated().is_some();
        pairs.count = count;
        pairs.distance_m[..count].copy_from_slice(&n.pair_predicted_m[..count]);
        if extrapolated {
            pairs.extrapolated_m[..count].copy_from_slice(&n.pair_extrapolated_m[..count]);
        }
    }
    NeuralInput {
        seq: n.seq,
        t_acquired_ns: n.t_acquired_ns,
        distance_m: n.predicted_m,
        valid: n.is_valid(),
        extrapolated: n.extrapolated(),
        pairs,
    }
}

/// Process faults that mean a stage is not doing its job.
const DOWN_FAULTS: u32 = fault::CRASHED
    | fault::RESTARTING
    | fault::DEAD
    | fault::OUTPUT_SILENT
    | fault::INPUT_CLOSED
    | fault::START_FAILED;
const BUDGET_FAULTS: u32 = fault::HOP_BUDGET | fault::END_TO_END_BUDGET;

/// Reads Health into the policy's terms, remembering the budget-violation counters so that a
/// violation between two Health reports is seen even when its fault bit has cleared again.
#[derive(Debug)]
pub struct HealthReader {
    own_name: String,
    violations: [u64; MAX_STAGES],
}

impl HealthReader {
    pub fn new(own_name: &str) -> Self {
        HealthReader {
            own_name: own_name.to_owned(),
            violations: [0; MAX_STAGES],
        }
    }

    pub fn read(&mut self, h: &Health) -> HealthInput {
        let mut out = HealthInput::default();
        for (i, s) in h.stages().iter().enumerate() {
            // An observer (view, recorder) is off the safety path: its faults are shown in
            // Health, never acted on here.
            if s.is_observer() {
                continue;
            }
            // This stage's own process state cannot be acted on from inside it.
            let own = s.name() == self.own_name;
            // The neural path's silence is judged by the policy itself (neural_missing).
            let down_faults = if s.is_neural() {
                DOWN_FAULTS & !(fault::OUTPUT_SILENT | fault::INPUT_CLOSED)
            } else {
                DOWN_FAULTS
            };
            let down = s.status() != Some(StageStatus::Alive) || s.faults & down_faults != 0;
            if down && !own {
                out.stages_down |= 1 << i;
            }
            if s.faults & BUDGET_FAULTS != 0 || s.budget_violations > self.violations[i] {
                out.budget_violated = true;
            }
            self.violations[i] = s.budget_violations;
        }
        out
    }
}

/// The permanent source errors Health reports, in words, for the status line:
/// "acquire: arm 1: login refused (check the credentials)"; None when there is none.
pub fn source_errors(h: &Health) -> Option<String> {
    let parts: Vec<String> = h
        .stages()
        .iter()
        .filter_map(|s| {
            clearance_messages::arm_state::source_error::describe(s.source_errors)
                .map(|words| format!("{}: {words}", s.name()))
        })
        .collect();
    (!parts.is_empty()).then(|| parts.join("; "))
}

/// A recorder that cannot write or did not record samples, in words, for the status line:
/// "record: NOT RECORDING (No space left on device), 1234 samples not recorded"; None when
/// every recorder records. Off the safety path: shown, never a FAULT.
pub fn recorder_trouble(h: &Health) -> Option<String> {
    let parts: Vec<String> = h
        .stages()
        .iter()
        .filter(|s| s.faults & (fault::NOT_RECORDING | fault::DROPPING) != 0 || s.dropped > 0)
        .map(|s| {
            let mut words = format!("{}:", s.name());
            if s.faults & fault::NOT_RECORDING != 0 {
                words.push_str(" NOT RECORDING");
                if s.write_error != 0 {
                    let e = std::io::Error::from_raw_os_error(s.write_error as i32);
                    words.push_str(&format!(" ({e})"));
                }
                words.push(',');
            }
            words.push_str(&format!(" {} samples not recorded", s.dropped));
            words
        })
        .collect();
    (!parts.is_empty()).then(|| parts.join("; "))
}

/// The names of the stages whose bits are set, for logs.
pub fn stage_names(h: &Health, bits: u32) -> String {
    let names: Vec<&str> = h
        .stages()
        .iter()
        .enumerate()
        .filter(|(i, _)| bits & (1 << i) != 0)
        .map(|(_, s)| s.name())
        .collect();
    names.join(",")
}

fn wire_state(s: AlertState) -> WireState {
    match s {
        AlertState::Safe => WireState::Safe,
        AlertState::Warning => WireState::Warning,
        AlertState::Fault => WireState::Fault,
    }
}

fn wire_reasons(d: &Decision) -> u32 {
    const MAP: [(Reasons, u32); 14] = [
        (Reasons::AXIS_BELOW, reason::AXIS_BELOW_THRESHOLD),
        (Reasons::SURFACE_BELOW, reason::SURFACE_BELOW_THRESHOLD),
        (Reasons::NEURAL_BELOW, reason::NEURAL_BELOW_THRESHOLD),
        (Reasons::STALE_INPUT, reason::STALE_INPUT),
        (Reasons::SEQ_GAP, reason::SAMPLES_LOST),
        (Reasons::INVALID_DATA, reason::INVALID_DATA),
        (Reasons::STAGE_DOWN, reason::STAGE_DOWN),
        (Reasons::MISSED_BUDGET, reason::BUDGET_MISSED),
        (Reasons::DISAGREEMENT, reason::DISAGREEMENT),
        (Reasons::NEURAL_MISSING, reason::NEURAL_MISSING),
        (Reasons::PREDICTED_BELOW, reason::PREDICTED_BELOW),
        (
            Reasons::PREDICTION_UNAVAILABLE,
            reason::PREDICTION_UNAVAILABLE,
        ),
        (Reasons::PREDICTION_MISSING, reason::PREDICTION_MISSING),
        (Reasons::MESH_BELOW, reason::MESH_BELOW_THRESHOLD),
    ];
    let mut bits = MAP
        .iter()
        .filter(|(r, _)| d.reasons.intersects(*r))
        .fold(0, |b, (_, w)| b | w);
    if d.state > d.active.state() {
        bits |= reason::HELD;
    }
    bits
}

/// The Alert payload of a decision. `stamps` are the decided sample's (the alert stamp is set
/// by the caller right before publishing).
pub fn alert(d: &Decision, stamps: Stamps) -> Alert {
    let mut est = 0;
    if d.axis_m.is_finite() {
        est |= estimates::AXIS;
    }
    if d.surface_m.is_finite() {
        est |= estimates::SURFACE;
    }
    if d.neural_m.is_some() {
        est |= estimates::NEURAL;
    }
    if d.prediction.is_some() {
        est |= estimates::PREDICTION;
    }
    let p = d.prediction;
    Alert {
        seq: d.seq,
        t_acquired_ns: d.t_acquired_ns,
        stamps,
        axis_m: d.axis_m,
        surface_m: d.surface_m,
        neural_m: d.neural_m.unwrap_or(f64::NAN),
        state: wire_state(d.state) as u8,
        priority: d.priority().code(),
        _pad: [0; 2],
        reason: wire_reasons(d),
        estimates: est,
        _pad2: 0,
        axis_rate_m_s: p.map_or(f64::NAN, |p| p.axis_rate_m_s),
        predicted_axis_m: p.map_or(f64::NAN, |p| p.predicted_axis_m),
        time_to_threshold_s: p.map_or(f64::NAN, |p| p.time_to_threshold_s),
        arms: d.arms,
        links: [d.link_r1, d.link_r2],
        bad_arms: d.bad_arms,
        _pad3: [0; 3],
    }
}

#[cfg(test)]
mod tests {

    /// clearance-alert's priorities and the wire codes are one table.
    #[test]
    fn priority_codes_agree_with_the_wire() {
        use clearance_alert::AlarmPriority;
        use clearance_messages::alert::priority;
        assert_eq!(AlarmPriority::None.code(), priority::NONE);
        assert_eq!(AlarmPriority::Medium.code(), priority::MEDIUM);
        assert_eq!(AlarmPriority::High.code(), priority::HIGH);
    }

    use super::*;
    use clearance_alert::DecisionSource;
    use clearance_messages::geometry::VALID;
    use clearance_messages::{ClosestPair, StageHealth};

    fn clearance(axis: f64) -> Clearance {
        Clearance {
            seq: 9,
            t_acquired_ns: 77,
            stamps: Stamps::default(),
            axis: ClosestPair {
                distance_m: axis,
                witness: [[0.0; 3]; 2],
                link: [3, 8],
                arms: [1, 2],
                _pad: [0; 4],
            },
            surface: ClosestPair {
                distance_m: axis - 0.15,
                ..ClosestPair::NONE
            },
            flags: VALID | clearance_messages::clearance::RATES_VALID,
            reason: 0,
            axis_rate_m_s: -0.4,
            surface_rate_m_s: -0.3,
            mesh: ClosestPair::NONE,
            pair_count: 0,
            bad_arms: 0,
            lagging_arms: 0,
            _pad_pairs: [0; 5],
            pairs: [clearance_messages::PairClearance::NONE; 6],
        }
    }

    #[test]
    fn clearance_validity_is_carried() {
        let a = analytical(&clearance(0.3));
        assert!(a.valid && a.seq == 9 && a.t_acquired_ns == 77);
        assert_eq!((a.link_r1, a.link_r2), (3, 8));
        let mut c = clearance(0.3);
        c.reason = clearance_messages::reason::JOINTS_NOT_FINITE;
        assert!(!analytical(&c).valid);
        let mut c = clearance(0.3);
        c.flags = 0;
        assert!(!analytical(&c).valid);
        let n = NeuralClearance::invalid(3, 4, Stamps::default(), 0);
        assert!(!neural(&n).valid);
        let r = rate(&clearance(0.3)).unwrap();
        assert_eq!((r.axis_m_s, r.surface_m_s), (-0.4, -0.3));
        let mut c = clearance(0.3);
        c.flags = VALID;
        assert_eq!(rate(&c), None, "no RATES_VALID, no rates");
        let mut c = clearance(0.3);
        c.axis_rate_m_s = f64::NAN;
        assert_eq!(rate(&c), None);
    }

    /// Three arms: every pair with its rates (only with RATES_VALID) and mesh clearance (only
    /// with MESH_VALID); the neural estimate with every pair's (two arms: none, the minimum).
    #[test]
    fn the_pairs_travel_with_their_rates_mesh_and_neural_estimates() {
        use clearance_messages::clearance::{MESH_VALID, RATES_VALID};
        let mut c = clearance(0.3);
        c.pair_count = 3;
        for p in 0..3 {
            let d = 0.3 + 0.1 * p as f64;
            let (i, j) = clearance_messages::PAIRS[p];
            c.pairs[p].axis = ClosestPair {
                distance_m: d,
                arms: [i as u8 + 1, j as u8 + 1],
                link: [5, 6],
                ..c.axis
            };
            c.pairs[p].surface.distance_m = d - 0.15;
            c.pairs[p].axis_rate_m_s = -(p as f64);
            c.pairs[p].surface_rate_m_s = -2.0 * p as f64;
            c.pairs[p].mesh.distance_m = d - 0.2;
        }
        c.mesh = c.pairs[0].mesh;
        c.flags = VALID | RATES_VALID | MESH_VALID;
        let (got, n) = pairs(&c);
        assert_eq!(n, 3);
        assert_eq!(got[2].arms, [2, 3]);
        assert_eq!(
            (got[2].axis_rate_m_s, got[2].surface_rate_m_s),
            (-2.0, -4.0)
        );
        assert!((got[1].mesh_m - 0.2).abs() < 1e-12);
        c.flags = VALID;
        let (got, _) = pairs(&c);
        assert!(got[2].axis_rate_m_s.is_nan() && got[1].mesh_m.is_nan());

        let mut nn = NeuralClearance::invalid(9, 77, Stamps::default(), 0);
        nn.flags = VALID;
        nn.predicted_m = 0.3;
        nn.pair_count = 1;
        nn.pair_predicted_m[0] = 0.3;
        assert_eq!(neural(&nn).pairs.count, 0, "two arms: the minimum alone");
        nn.pair_count = 3;
        nn.pair_predicted_m[..3].copy_from_slice(&[0.3, 0.4, 0.5]);
        nn.pair_extrapolated_m[..3].copy_from_slice(&[0.2, 0.3, 0.4]);
        let n = neural(&nn);
        assert_eq!(n.pairs.count, 3);
        assert_eq!(n.pairs.distance_m[..3], [0.3, 0.4, 0.5]);
        assert!(n.pairs.extrapolated_m[0].is_nan(), "no EXTRAPOLATED_VALID");
        nn.flags |= clearance_messages::neural::EXTRAPOLATED_VALID;
        nn.extrapolated_m = 0.2;
        assert_eq!(neural(&nn).pairs.extrapolated_m[..3], [0.2, 0.3, 0.4]);
    }

    #[test]
    fn health_marks_down_stages_but_not_itself() {
        let mut h = Health::EMPTY;
        let mut fk = StageHealth::new("fk");
        fk.status = StageStatus::Alive as u8;
        let mut alert_self = StageHealth::new("alert");
        alert_self.status = StageStatus::Starting as u8;
        let mut infer = StageHealth::new("infer");
        infer.status = StageStatus::Alive as u8;
        h.stages[0] = fk;
        h.stages[1] = alert_self;
        h.stages[2] = infer;
        h.stage_count = 3;
        let mut r = HealthReader::new("alert");
        assert_eq!(r.read(&h), HealthInput::default());
        h.stages[2].status = StageStatus::Restarting as u8;
        h.stages[0].faults = fault::OUTPUT_SILENT;
        let got = r.read(&h);
        assert_eq!(got.stages_down, 0b101);
        assert_eq!(stage_names(&h, got.stages_down), "fk,infer");
        assert!(!got.budget_violated);
        h.stages[0].faults = 0;
        h.stages[2].status = StageStatus::Alive as u8;
        h.stages[0].budget_violations = 1;
        assert!(r.read(&h).budget_violated, "a new violation counts once");
        assert!(!r.read(&h).budget_violated);
        h.stages[1].faults = fault::END_TO_END_BUDGET;
        assert!(r.read(&h).budget_violated, "own budget bits count");
    }

    #[test]
    fn an_observer_stage_never_counts_as_down() {
        let mut h = Health::EMPTY;
        let mut view = StageHealth::new("view");
        view.status = StageStatus::Dead as u8;
        view.faults = fault::CRASHED | fault::DEAD | fault::HOP_BUDGET;
        view.budget_violations = 3;
        view.flags = clearance_messages::health::stage_flag::OBSERVER;
        h.stages[0] = view;
        h.stage_count = 1;
        let mut r = HealthReader::new("alert");
        assert_eq!(r.read(&h), HealthInput::default());
        h.stages[0].flags = 0;
        let got = r.read(&h);
        assert_eq!(got.stages_down, 1);
        assert!(got.budget_violated);
    }

    #[test]
    fn a_slow_neural_stage_is_not_down_but_a_dead_one_is() {
        let mut h = Health::EMPTY;
        let mut infer = StageHealth::new("infer");
        infer.status = StageStatus::Alive as u8;
        infer.faults = fault::OUTPUT_SILENT;
        infer.flags = clearance_messages::health::stage_flag::NEURAL;
        h.stages[0] = infer;
        h.stage_count = 1;
        let mut r = HealthReader::new("alert");
        assert_eq!(r.read(&h).stages_down, 0);
        h.stages[0].faults = fault::CRASHED | fault::RESTARTING;
        h.stages[0].status = StageStatus::Restarting as u8;
        assert_eq!(r.read(&h).stages_down, 1);
    }

    #[test]
    fn alert_payload_of_a_held_warning() {
        let d = Decision {
            seq: 5,
            t_acquired_ns: 6,
            t_ns: 7,
            state: AlertState::Warning,
            reasons: Reasons::AXIS_BELOW,
            active: Reasons::NONE,
            axis_m: 0.21,
            surface_m: 0.06,
            neural_m: Some(0.2),
            mesh_m: None,
            link_r1: 1,
            link_r2: 2,
            arms: [1, 2],
            bad_arms: 0,
            source: DecisionSource::Analytical,
            provisional: false,
            prediction: None,
            neural_predicted_m: None,
            hold_left: 120,
            clearing: clearance_alert::Reasons::NONE,
        };
        let a = alert(&d, Stamps::default());
        assert!(a.time_to_threshold_s.is_nan() && a.estimates & estimates::PREDICTION == 0);
        assert_eq!(a.state(), WireState::Warning);
        assert_eq!(a.reason, reason::AXIS_BELOW_THRESHOLD | reason::HELD);
        assert_eq!(
            a.estimates,
            estimates::AXIS | estimates::SURFACE | estimates::NEURAL
        );
        let stale = Decision {
            state: AlertState::Fault,
            reasons: Reasons::STALE_INPUT | Reasons::NEURAL_MISSING,
            active: Reasons::STALE_INPUT,
            axis_m: f64::NAN,
            surface_m: f64::NAN,
            neural_m: None,
            ..d
        };
        let a = alert(&stale, Stamps::default());
        assert_eq!(a.state(), WireState::Fault);
        assert_eq!(a.reason, reason::STALE_INPUT | reason::NEURAL_MISSING);
        assert_eq!(a.estimates, 0);
        assert!(a.neural_m.is_nan());
        let approaching = Decision {
            reasons: Reasons::PREDICTED_BELOW,
            active: Reasons::PREDICTED_BELOW,
            prediction: Some(clearance_alert::Prediction {
                axis_rate_m_s: -0.9,
                predicted_axis_m: 0.16,
                predicted_surface_m: 0.01,
                time_to_threshold_s: 0.1,
            }),
            ..d
        };
        let a = alert(&approaching, Stamps::default());
        assert_eq!(a.reason, reason::PREDICTED_BELOW);
        assert_ne!(a.estimates & estimates::PREDICTION, 0);
        assert_eq!(
            (a.axis_rate_m_s, a.predicted_axis_m, a.time_to_threshold_s),
            (-0.9, 0.16, 0.1)
        );
        // The priority travels with the state: medium for WARNING, high for FAULT and contact.
        use clearance_messages::alert::priority;
        assert_eq!(alert(&d, Stamps::default()).priority(), priority::MEDIUM);
        assert_eq!(alert(&stale, Stamps::default()).priority(), priority::HIGH);
        let contact = Decision {
            surface_m: -0.002,
            ..d
        };
        assert_eq!(
            alert(&contact, Stamps::default()).priority(),
            priority::HIGH
        );
    }

    #[test]
    fn a_recorder_that_cannot_write_is_said_in_words_and_never_a_stage_down() {
        let mut h = Health::EMPTY;
        h.stage_count = 2;
        h.stages[0] = StageHealth::new("fk");
        h.stages[0].status = StageStatus::Alive as u8;
        h.stages[1] = StageHealth::new("record");
        h.stages[1].status = StageStatus::Alive as u8;
        h.stages[1].flags = clearance_messages::health::stage_flag::OBSERVER;
        assert_eq!(recorder_trouble(&h), None);
        h.stages[1].faults = fault::NOT_RECORDING | fault::DROPPING;
        h.stages[1].write_error = 28;
        h.stages[1].dropped = 1234;
        let words = recorder_trouble(&h).unwrap();
        assert!(
            words.starts_with("record: NOT RECORDING (No space left on device"),
            "{words}"
        );
        assert!(words.ends_with(", 1234 samples not recorded"), "{words}");
        let input = HealthReader::new("alert").read(&h);
        assert_eq!(input.stages_down, 0);
        assert!(!input.budget_violated);
        // Writing again: what it did not record stays said.
        h.stages[1].faults = 0;
        h.stages[1].write_error = 0;
        assert_eq!(
            recorder_trouble(&h).unwrap(),
            "record: 1234 samples not recorded"
        );
    }

    #[test]
    fn permanent_source_errors_are_said_in_words() {
        use clearance_messages::arm_state::source_error::{bit, Device, Kind};
        let mut h = Health::EMPTY;
        h.stage_count = 2;
        h.stages[0] = StageHealth::new("acquire");
        h.stages[1] = StageHealth::new("fk");
        assert_eq!(source_errors(&h), None);
        h.stages[0].source_errors = bit(Device::Arm1, Kind::AuthRefused);
        h.stages[0].faults = fault::SOURCE_REFUSED;
        assert_eq!(
            source_errors(&h).unwrap(),
            "acquire: arm 1: login refused (check the credentials)"
        );
    }
}
