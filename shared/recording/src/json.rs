//! The JSON form of every payload (one MCAP message each) and its JSON Schema.
//!
//! Field names are those of the Rust structs in `clearance-messages`, so a Foxglove plot path
//! reads like the code (`clearance/clearance.axis.distance_m`). NaN has no JSON form: it is
//! written as `null` and read back as NaN. Bit fields are kept as numbers and, where an engineer
//! reads them, also spelled out (`reason_names`).

use clearance_messages::health::fault;
use clearance_messages::{
    alert, reason, AlarmPause, Alert, ArmGeometry, ArmState, Clearance, ClosestPair, Health,
    NeuralClearance, RigidTransform, SourceKind, StageHealth, StageStatus, Stamps, MAX_ARMS,
    MAX_PAIRS,
};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

#[derive(Serialize)]
struct StampsOut {
    acquire_ns: u64,
    fk_ns: u64,
    distance_ns: u64,
    infer_ns: u64,
    alert_ns: u64,
}

fn stamps(s: &Stamps) -> StampsOut {
    StampsOut {
        acquire_ns: s.acquire_ns,
        fk_ns: s.fk_ns,
        distance_ns: s.distance_ns,
        infer_ns: s.infer_ns,
        alert_ns: s.alert_ns,
    }
}

#[derive(Serialize)]
struct TransformOut<'a> {
    position: &'a [f64; 3],
    /// Columns of the rotation: the frame's x, y and z axes in the parent frame.
    axes: &'a [[f64; 3]; 3],
}

fn transform(t: &RigidTransform) -> TransformOut<'_> {
    TransformOut {
        position: &t.position,
        axes: &t.axes,
    }
}

fn reason_names(bits: u32) -> Vec<&'static str> {
    reason::names(bits).collect()
}

#[derive(Serialize)]
struct ArmStateOut<'a> {
    seq: u64,
    t_acquired_ns: u64,
    stamps: StampsOut,
    t_source_ns: u64,
    /// 7 per arm, arm 1's first (14 for two arms, as before the arm count).
    q: &'a [f64],
    dq: &'a [f64],
    /// Arm 2's base (kept for the readers of two-arm files).
    base2: TransformOut<'a>,
    arm_count: u8,
    /// Every arm's base, arm 1's (the identity) first.
    bases: Vec<TransformOut<'a>>,
    bad_arms: u8,
    source: &'static str,
    flags: u32,
    reason: u32,
    reason_names: Vec<&'static str>,
    valid: bool,
}

pub fn arm_state(s: &ArmState, out: &mut Vec<u8>) {
    let v = ArmStateOut {
        seq: s.seq,
        t_acquired_ns: s.t_acquired_ns,
        stamps: stamps(&s.stamps),
        t_source_ns: s.t_source_ns,
        q: &s.q[..7 * s.arms()],
        dq: &s.dq[..7 * s.arms()],
        base2: transform(&s.bases[1]),
        arm_count: s.arms() as u8,
        bases: s.bases[..s.arms()].iter().map(transform).collect(),
        bad_arms: s.bad_arms,
        source: SourceKind::name_of(s.source),
        flags: s.flags,
        reason: s.reason,
        reason_names: reason_names(s.reason),
        valid: s.is_valid(),
    };
    write(out, &v);
}

#[derive(Serialize)]
struct ArmGeometryOut<'a> {
    seq: u64,
    t_acquired_ns: u64,
    stamps: StampsOut,
    /// One entry per arm.
    points: &'a [[[f64; 3]; clearance_messages::MODEL_POINTS]],
    flange: Vec<TransformOut<'a>>,
    point_count: &'a [u8],
    arm_count: u8,
    bad_arms: u8,
    flags: u32,
    reason: u32,
    valid: bool,
    point_velocities: &'a [[[f64; 3]; clearance_messages::MODEL_POINTS]],
}

pub fn arm_geometry(g: &ArmGeometry, out: &mut Vec<u8>) {
    let v = ArmGeometryOut {
        seq: g.seq,
        t_acquired_ns: g.t_acquired_ns,
        stamps: stamps(&g.stamps),
        points: &g.points[..g.arms()],
        flange: g.flange[..g.arms()].iter().map(transform).collect(),
        point_count: &g.point_count[..g.arms()],
        arm_count: g.arms() as u8,
        bad_arms: g.bad_arms,
        flags: g.flags,
        reason: g.reason,
        valid: g.is_valid(),
        point_velocities: &g.point_velocities[..g.arms()],
    };
    write(out, &v);
}

#[derive(Serialize)]
struct PairOut<'a> {
    distance_m: f64,
    witness: &'a [[f64; 3]; 2],
    link: [u8; 2],
    /// The pair's arms, 1-based (0 = none).
    arms: [u8; 2],
}

fn pair(p: &ClosestPair) -> PairOut<'_> {
    PairOut {
        distance_m: p.distance_m,
        witness: &p.witness,
        link: p.link,
        arms: p.arms,
    }
}

#[derive(Serialize)]
struct PairClearanceOut<'a> {
    axis: PairOut<'a>,
    surface: PairOut<'a>,
    mesh: PairOut<'a>,
    axis_rate_m_s: f64,
    surface_rate_m_s: f64,
}

#[derive(Serialize)]
struct ClearanceOut<'a> {
    seq: u64,
    t_acquired_ns: u64,
    stamps: StampsOut,
    axis: PairOut<'a>,
    surface: PairOut<'a>,
    flags: u32,
    reason: u32,
    valid: bool,
    axis_rate_m_s: f64,
    surface_rate_m_s: f64,
    /// Meaningful only with flags & 4 (MESH_VALID): bodies 0 = base .. 8 = tool.
    mesh: PairOut<'a>,
    pair_count: u8,
    bad_arms: u8,
    /// Every pair of arms (1-2; 1-3, 2-3; 1-4, 2-4, 3-4), the first `pair_count`.
    pairs: Vec<PairClearanceOut<'a>>,
}

pub fn clearance(c: &Clearance, out: &mut Vec<u8>) {
    let v = ClearanceOut {
        seq: c.seq,
        t_acquired_ns: c.t_acquired_ns,
        stamps: stamps(&c.stamps),
        axis: pair(&c.axis),
        surface: pair(&c.surface),
        flags: c.flags,
        reason: c.reason,
        valid: c.is_valid(),
        axis_rate_m_s: c.axis_rate_m_s,
        surface_rate_m_s: c.surface_rate_m_s,
        mesh: pair(&c.mesh),
        pair_count: c.pair_count,
        bad_arms: c.bad_arms,
        pairs: c
            .pairs()
            .iter()
            .map(|p| PairClearanceOut {
                axis: pair(&p.axis),
                surface: pair(&p.surface),
                mesh: pair(&p.mesh),
                axis_rate_m_s: p.axis_rate_m_s,
                surface_rate_m_s: p.surface_rate_m_s,
            })
            .collect(),
    };
    write(out, &v);
}

#[derive(Serialize)]
struct NeuralOut<'a> {
    seq: u64,
    t_acquired_ns: u64,
    stamps: StampsOut,
    predicted_m: f64,
    model_id: u64,
    model_name: &'a str,
    flags: u32,
    reason: u32,
    valid: bool,
    extrapolated_m: f64,
    pair_count: u8,
    pair_predicted_m: &'a [f64],
    pair_extrapolated_m: &'a [f64],
}

pub fn neural(n: &NeuralClearance, out: &mut Vec<u8>) {
    let v = NeuralOut {
        seq: n.seq,
        t_acquired_ns: n.t_acquired_ns,
        stamps: stamps(&n.stamps),
        predicted_m: n.predicted_m,
        model_id: n.model_id,
        model_name: n.model_name(),
        flags: n.flags,
        reason: n.reason,
        valid: n.is_valid(),
        extrapolated_m: n.extrapolated_m,
        pair_count: n.pair_count,
        pair_predicted_m: &n.pair_predicted_m[..(n.pair_count as usize).min(MAX_PAIRS)],
        pair_extrapolated_m: &n.pair_extrapolated_m[..(n.pair_count as usize).min(MAX_PAIRS)],
    };
    write(out, &v);
}

/// Names of the alert's reason bits (`clearance_messages::alert::reason`).
const ALERT_REASONS: [(u32, &str); 14] = [
    (alert::reason::AXIS_BELOW_THRESHOLD, "axis_below"),
    (alert::reason::SURFACE_BELOW_THRESHOLD, "surface_below"),
    (alert::reason::NEURAL_BELOW_THRESHOLD, "neural_below"),
    (alert::reason::HELD, "held"),
    (alert::reason::STALE_INPUT, "stale_input"),
    (alert::reason::INVALID_DATA, "invalid_data"),
    (alert::reason::STAGE_DOWN, "stage_down"),
    (alert::reason::BUDGET_MISSED, "budget_missed"),
    (alert::reason::DISAGREEMENT, "disagreement"),
    (alert::reason::SAMPLES_LOST, "samples_lost"),
    (alert::reason::PREDICTED_BELOW, "predicted_below"),
    (
        alert::reason::PREDICTION_UNAVAILABLE,
        "prediction_unavailable",
    ),
    (alert::reason::PREDICTION_MISSING, "prediction_missing"),
    (alert::reason::MESH_BELOW_THRESHOLD, "mesh_below"),
];

pub fn alert_reason_names(bits: u32) -> Vec<&'static str> {
    ALERT_REASONS
        .iter()
        .filter(|(b, _)| bits & b != 0)
        .map(|(_, n)| *n)
        .collect()
}

#[derive(Serialize)]
struct AlertOut {
    seq: u64,
    t_acquired_ns: u64,
    stamps: StampsOut,
    axis_m: f64,
    surface_m: f64,
    neural_m: f64,
    state: u8,
    state_name: &'static str,
    priority: u8,
    priority_name: &'static str,
    reason: u32,
    reason_names: Vec<&'static str>,
    estimates: u32,
    axis_rate_m_s: f64,
    predicted_axis_m: f64,
    time_to_threshold_s: f64,
    /// The pair of arms the decision is about (1-based; 0 = none) and its closest links.
    arms: [u8; 2],
    links: [u8; 2],
    bad_arms: u8,
}

pub fn alert(a: &Alert, out: &mut Vec<u8>) {
    let v = AlertOut {
        seq: a.seq,
        t_acquired_ns: a.t_acquired_ns,
        stamps: stamps(&a.stamps),
        axis_m: a.axis_m,
        surface_m: a.surface_m,
        neural_m: a.neural_m,
        state: a.state,
        state_name: a.state().name(),
        priority: a.priority(),
        priority_name: clearance_messages::alert::priority::name(a.priority()),
        reason: a.reason,
        reason_names: alert_reason_names(a.reason),
        estimates: a.estimates,
        axis_rate_m_s: a.axis_rate_m_s,
        predicted_axis_m: a.predicted_axis_m,
        time_to_threshold_s: a.time_to_threshold_s,
        arms: a.arms,
        links: a.links,
        bad_arms: a.bad_arms,
    };
    write(out, &v);
}

const FAULTS: [(u32, &str); 11] = [
    (fault::CRASHED, "crashed"),
    (fault::RESTARTING, "restarting"),
    (fault::DEAD, "dead"),
    (fault::OUTPUT_SILENT, "output_silent"),
    (fault::HOP_BUDGET, "hop_budget"),
    (fault::END_TO_END_BUDGET, "end_to_end_budget"),
    (fault::INPUT_CLOSED, "input_closed"),
    (fault::START_FAILED, "start_failed"),
    (fault::SOURCE_REFUSED, "source_refused"),
    (fault::NOT_RECORDING, "not_recording"),
    (fault::DROPPING, "dropping"),
];

fn fault_names(bits: u32) -> Vec<&'static str> {
    FAULTS
        .iter()
        .filter(|(b, _)| bits & b != 0)
        .map(|(_, n)| *n)
        .collect()
}

#[derive(Serialize)]
struct StageOut<'a> {
    name: &'a str,
    pid: u32,
    restarts: u32,
    budget_violations: u64,
    deadline_misses: u64,
    last_seq: u64,
    status: &'static str,
    input: &'static str,
    faults: u32,
    fault_names: Vec<&'static str>,
    /// Permanent errors of its hardware source (bits of `source_error`), 0 when none.
    source_errors: u32,
    /// A recorder: the samples it did not record so far, and the OS error of its failed write.
    dropped: u64,
    write_error: u32,
}

fn stage(s: &StageHealth) -> StageOut<'_> {
    StageOut {
        name: s.name(),
        pid: s.pid,
        restarts: s.restarts,
        budget_violations: s.budget_violations,
        deadline_misses: s.deadline_misses,
        last_seq: s.last_seq,
        status: match s.status() {
            Some(StageStatus::Starting) => "starting",
            Some(StageStatus::Alive) => "alive",
            Some(StageStatus::Restarting) => "restarting",
            Some(StageStatus::Dead) => "dead",
            None => "unknown",
        },
        input: match s.input() {
            Some(clearance_messages::InputStatus::Flowing) => "flowing",
            Some(clearance_messages::InputStatus::Closed) => "closed",
            Some(clearance_messages::InputStatus::Recovered) => "recovered",
            None => "unknown",
        },
        faults: s.faults,
        fault_names: fault_names(s.faults),
        source_errors: s.source_errors,
        dropped: s.dropped,
        write_error: s.write_error,
    }
}

#[derive(Serialize)]
struct HealthOut<'a> {
    seq: u64,
    /// The supervisor's publish time.
    t_acquired_ns: u64,
    faults: u32,
    fault_names: Vec<&'static str>,
    stages: Vec<StageOut<'a>>,
}

pub fn health(h: &Health, out: &mut Vec<u8>) {
    let v = HealthOut {
        seq: h.seq,
        t_acquired_ns: h.t_acquired_ns,
        faults: h.faults,
        fault_names: fault_names(h.faults),
        stages: h.stages().iter().map(stage).collect(),
    };
    write(out, &v);
}

#[derive(Serialize)]
struct AlarmPauseOut<'a> {
    seq: u64,
    t_acquired_ns: u64,
    seconds: u32,
    requester_pid: u32,
    source: &'a str,
    requester: &'a str,
}

/// An audio pause request (an operator control: what the operator asked, for the record).
pub fn alarm_pause(p: &AlarmPause, out: &mut Vec<u8>) {
    let v = AlarmPauseOut {
        seq: p.seq,
        t_acquired_ns: p.t_acquired_ns,
        seconds: p.seconds,
        requester_pid: p.requester_pid,
        source: p.source().map_or("unknown", |s| s.name()),
        requester: p.requester(),
    };
    write(out, &v);
}

fn write<T: Serialize>(out: &mut Vec<u8>, v: &T) {
    out.clear();
    // Serializing plain structs of numbers and strings into a Vec cannot fail.
    serde_json::to_writer(&mut *out, v).expect("JSON of a plain struct");
}

/// An ArmState read back from its JSON form (replay): the data as recorded; flags and reasons
/// are recomputed by the caller exactly as for the CSV recordings.
#[derive(Debug, Deserialize)]
pub struct ArmStateIn {
    pub seq: u64,
    pub t_acquired_ns: u64,
    #[serde(default)]
    pub t_source_ns: u64,
    /// 7 per arm (14 in the two-arm files written before the arm count).
    pub q: Vec<Option<f64>>,
    pub dq: Vec<Option<f64>>,
    pub base2: TransformIn,
    /// Absent in those files: two arms.
    #[serde(default)]
    pub arm_count: Option<u8>,
    /// Every arm's base (absent in the two-arm files: `base2` is arm 2's).
    #[serde(default)]
    pub bases: Option<Vec<TransformIn>>,
    pub source: String,
    #[serde(default)]
    pub reason: u32,
}

#[derive(Debug, Deserialize)]
pub struct TransformIn {
    pub position: [Option<f64>; 3],
    pub axes: [[Option<f64>; 3]; 3],
}

impl ArmStateIn {
    /// The sample as a replay publishes it: source `replay`, `t_source_ns` = the recorded
    /// acquisition time, SOURCE_FAULT kept, validity recomputed from the data.
    pub fn to_replayed(&self) -> Result<ArmState, String> {
        if self.seq == 0 {
            return Err("seq must be >= 1".into());
        }
        if SourceKind::from_name(&self.source).is_none() {
            return Err(format!(
                "source {:?} is not mock, replay or kortex",
                self.source
            ));
        }
        let arms = usize::from(self.arm_count.unwrap_or(2));
        if !(2..=MAX_ARMS).contains(&arms) {
            return Err(format!("arm_count {arms} must be 2 to {MAX_ARMS}"));
        }
        for (name, v) in [("q", &self.q), ("dq", &self.dq)] {
            if v.len() != 7 * arms {
                return Err(format!(
                    "{name} has {} values: {arms} arms need {}",
                    v.len(),
                    7 * arms
                ));
            }
        }
        let nan = |v: &Option<f64>| v.unwrap_or(f64::NAN);
        let mut s = ArmState::empty_of(self.seq, SourceKind::Replay, arms);
        s.t_source_ns = self.t_acquired_ns;
        for (dst, v) in s.q.iter_mut().zip(&self.q) {
            *dst = nan(v);
        }
        for (dst, v) in s.dq.iter_mut().zip(&self.dq) {
            *dst = nan(v);
        }
        let bases: Vec<&TransformIn> = match &self.bases {
            Some(b) if b.len() != arms => {
                return Err(format!("bases has {} entries: {arms} arms", b.len()))
            }
            Some(b) => b.iter().skip(1).collect(),
            None if arms == 2 => vec![&self.base2],
            None => return Err(format!("{arms} arms need bases")),
        };
        let mut base_present = true;
        for (k, b) in bases.into_iter().enumerate() {
            s.bases[k + 1].position = b.position.map(|v| nan(&v));
            s.bases[k + 1].axes = b.axes.map(|c| c.map(|v| nan(&v)));
            base_present &= b.position.iter().all(Option::is_some)
                && b.axes.iter().flatten().all(Option::is_some);
        }
        s.reason = self.reason & reason::SOURCE_FAULT;
        s.validate(base_present);
        Ok(s)
    }
}

// ---- JSON Schemas (draft 2020-12 subset; Foxglove reads the field names and types) ----

fn num() -> Value {
    json!({"type": ["number", "null"]})
}
fn int() -> Value {
    json!({"type": "integer", "minimum": 0})
}
fn string() -> Value {
    json!({"type": "string"})
}
fn boolean() -> Value {
    json!({"type": "boolean"})
}
fn array(item: Value, n: usize) -> Value {
    json!({"type": "array", "items": item, "minItems": n, "maxItems": n})
}
fn list(item: Value) -> Value {
    json!({"type": "array", "items": item})
}
fn object(fields: &[(&str, Value)]) -> Value {
    let props: serde_json::Map<String, Value> = fields
        .iter()
        .map(|(k, v)| ((*k).to_owned(), v.clone()))
        .collect();
    let required: Vec<&str> = fields.iter().map(|(k, _)| *k).collect();
    json!({"type": "object", "properties": props, "required": required})
}
fn titled(title: &str, description: &str, mut v: Value) -> String {
    v["title"] = json!(title);
    v["description"] = json!(description);
    v.to_string()
}

fn stamps_schema() -> Value {
    object(&[
        ("acquire_ns", int()),
        ("fk_ns", int()),
        ("distance_ns", int()),
        ("infer_ns", int()),
        ("alert_ns", int()),
    ])
}
fn vec3() -> Value {
    array(num(), 3)
}
fn transform_schema() -> Value {
    object(&[("position", vec3()), ("axes", array(vec3(), 3))])
}
fn pair_schema() -> Value {
    object(&[
        ("distance_m", num()),
        ("witness", array(vec3(), 2)),
        ("link", array(int(), 2)),
        ("arms", array(int(), 2)),
    ])
}

pub fn arm_state_schema() -> String {
    titled(
        "clearance.ArmState",
        "Joint feedback of two to four arms (rad, rad/s; arm 1 joints 1..7, then arm 2, ...) and every arm's base in arm 1's frame (m; base2 = arm 2's)",
        object(&[
            ("seq", int()),
            ("t_acquired_ns", int()),
            ("stamps", stamps_schema()),
            ("t_source_ns", int()),
            ("q", list(num())),
            ("dq", list(num())),
            ("base2", transform_schema()),
            ("arm_count", int()),
            ("bases", list(transform_schema())),
            ("bad_arms", int()),
            ("source", string()),
            ("flags", int()),
            ("reason", int()),
            ("reason_names", list(string())),
            ("valid", boolean()),
        ]),
    )
}

pub fn arm_geometry_schema() -> String {
    titled(
        "clearance.ArmGeometry",
        "Model points p0..p7 (+ tool tip) and flange frames of every arm in arm 1's base frame, m",
        object(&[
            ("seq", int()),
            ("t_acquired_ns", int()),
            ("stamps", stamps_schema()),
            (
                "points",
                list(array(vec3(), clearance_messages::MODEL_POINTS)),
            ),
            ("flange", list(transform_schema())),
            ("point_count", list(int())),
            ("arm_count", int()),
            ("bad_arms", int()),
            ("flags", int()),
            ("reason", int()),
            ("valid", boolean()),
            (
                "point_velocities",
                list(array(vec3(), clearance_messages::MODEL_POINTS)),
            ),
        ]),
    )
}

pub fn clearance_schema() -> String {
    titled(
        "clearance.Clearance",
        "Exact minimum distance between the arms: axis to axis, capsule surfaces and (flags & 4) the link meshes' convex hulls, closest links and witness points, m",
        object(&[
            ("seq", int()),
            ("t_acquired_ns", int()),
            ("stamps", stamps_schema()),
            ("axis", pair_schema()),
            ("surface", pair_schema()),
            ("flags", int()),
            ("reason", int()),
            ("valid", boolean()),
            ("axis_rate_m_s", num()),
            ("surface_rate_m_s", num()),
            ("mesh", pair_schema()),
            ("pair_count", int()),
            ("bad_arms", int()),
            (
                "pairs",
                list(object(&[
                    ("axis", pair_schema()),
                    ("surface", pair_schema()),
                    ("mesh", pair_schema()),
                    ("axis_rate_m_s", num()),
                    ("surface_rate_m_s", num()),
                ])),
            ),
        ]),
    )
}

pub fn neural_schema() -> String {
    titled(
        "clearance.NeuralClearance",
        "The network's axis-to-axis distance estimate, m",
        object(&[
            ("seq", int()),
            ("t_acquired_ns", int()),
            ("stamps", stamps_schema()),
            ("predicted_m", num()),
            ("model_id", int()),
            ("model_name", string()),
            ("flags", int()),
            ("reason", int()),
            ("valid", boolean()),
            ("extrapolated_m", num()),
            ("pair_count", int()),
            ("pair_predicted_m", list(num())),
            ("pair_extrapolated_m", list(num())),
        ]),
    )
}

pub fn alert_schema() -> String {
    titled(
        "clearance.Alert",
        "The fused decision: state 1 SAFE, 2 WARNING, 3 FAULT, its alarm priority (IEC 60601-1-8: 0 none, 2 medium, 3 high), its reasons and the estimates used",
        object(&[
            ("seq", int()),
            ("t_acquired_ns", int()),
            ("stamps", stamps_schema()),
            ("axis_m", num()),
            ("surface_m", num()),
            ("neural_m", num()),
            ("state", int()),
            ("state_name", string()),
            ("priority", int()),
            ("priority_name", string()),
            ("reason", int()),
            ("reason_names", list(string())),
            ("estimates", int()),
            ("axis_rate_m_s", num()),
            ("predicted_axis_m", num()),
            ("time_to_threshold_s", num()),
            ("arms", array(int(), 2)),
            ("links", array(int(), 2)),
            ("bad_arms", int()),
        ]),
    )
}

pub fn health_schema() -> String {
    let stage = object(&[
        ("name", string()),
        ("pid", int()),
        ("restarts", int()),
        ("budget_violations", int()),
        ("deadline_misses", int()),
        ("last_seq", int()),
        ("status", string()),
        ("input", string()),
        ("faults", int()),
        ("fault_names", list(string())),
        ("source_errors", int()),
        ("dropped", int()),
        ("write_error", int()),
    ]);
    titled(
        "clearance.Health",
        "The supervisor's view of every stage",
        object(&[
            ("seq", int()),
            ("t_acquired_ns", int()),
            ("faults", int()),
            ("fault_names", list(string())),
            ("stages", list(stage)),
        ]),
    )
}

pub fn alarm_pause_schema() -> String {
    titled(
        "clearance.AlarmPause",
        "An operator's audio pause request (seconds 0 = the configured pause); it silences the sound only",
        object(&[
            ("seq", int()),
            ("t_acquired_ns", int()),
            ("seconds", int()),
            ("requester_pid", int()),
            ("source", string()),
            ("requester", string()),
        ]),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use clearance_messages::reason;

    fn sample() -> ArmState {
        let mut s = ArmState::empty(7, SourceKind::Mock);
        s.q[..14].copy_from_slice(&std::array::from_fn::<f64, 14, _>(|j| {
            0.1 * j as f64 + 1.0 / 3.0
        }));
        s.dq[..14].copy_from_slice(&std::array::from_fn::<f64, 14, _>(|j| {
            -0.01 * j as f64 / 7.0
        }));
        s.bases[1].position = [1.2, 0.1 / 3.0, -0.0];
        s.t_acquired_ns = 123_456_789_012;
        s.validate(true);
        s
    }

    #[test]
    fn arm_state_round_trips_bit_for_bit() {
        let mut s = sample();
        s.q[3] = f64::NAN;
        s.reason |= reason::SOURCE_FAULT;
        s.validate(true);
        let mut buf = Vec::new();
        arm_state(&s, &mut buf);
        let back: ArmStateIn = serde_json::from_slice(&buf).unwrap();
        let r = back.to_replayed().unwrap();
        assert_eq!(r.q.map(f64::to_bits), s.q.map(f64::to_bits));
        assert_eq!(r.dq.map(f64::to_bits), s.dq.map(f64::to_bits));
        assert_eq!(r.bases[1], s.bases[1]);
        assert_eq!(r.flags, s.flags);
        assert_eq!(r.reason, s.reason);
        assert_eq!(r.t_source_ns, s.t_acquired_ns);
        assert_eq!(r.source, SourceKind::Replay as u8);
    }

    #[test]
    fn schemas_are_json_and_name_every_field() {
        let mut buf = Vec::new();
        arm_state(&sample(), &mut buf);
        let msg: Value = serde_json::from_slice(&buf).unwrap();
        let schema: Value = serde_json::from_str(&arm_state_schema()).unwrap();
        for k in msg.as_object().unwrap().keys() {
            assert!(
                schema["properties"].get(k).is_some(),
                "{k} not in the schema"
            );
        }
        for s in [
            arm_geometry_schema(),
            clearance_schema(),
            neural_schema(),
            alert_schema(),
            health_schema(),
            alarm_pause_schema(),
        ] {
            serde_json::from_str::<Value>(&s).unwrap();
        }
    }
}
