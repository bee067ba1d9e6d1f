//! The display model: the latest sample of every topic the view reads, decimated to one
//! [`Frame`] per display period. Pure (times are passed in), so that the rules that matter
//! are unit-tested: a state more severe than the latest one seen within the period is the one
//! shown, and silence is shown as silence, never as the last state.

use clearance_alert::{bad_arms_words, pair_words, AlarmPriority};
use clearance_geometry::LinkRadii;
use clearance_messages::{
    AlarmAudio, Alert, AlertState, ArmGeometry, Clearance, ClosestPair, Health, NeuralClearance,
    Stage, MAX_ARMS, PAIRS,
};
use serde::Serialize;

use crate::words;

/// Health is published every supervisor tick (100 ms): silent for this long, it is shown stale.
const HEALTH_STALE_NS: u64 = 1_000_000_000;
/// Latency maxima are kept over windows of this length (the page shows last and max).
const LATENCY_WINDOW_NS: u64 = 1_000_000_000;
/// The alert stage says what it sounds every 250 ms: silent for this long, its pause is not
/// shown (the page never shows a pause it cannot vouch for).
const AUDIO_STALE_NS: u64 = 2_000_000_000;

/// The latency paths shown, in the page's order.
pub const LATENCY_PATHS: [&str; 7] = [
    "acquire",
    "fk",
    "distance",
    "alert",
    "end_to_end",
    "infer",
    "neural_end_to_end",
];

#[derive(Clone, Copy, Debug, Default)]
struct Window {
    last_us: f64,
    current_max_us: f64,
    previous_max_us: f64,
    window_start_ns: u64,
    seen: bool,
}

impl Window {
    fn add(&mut self, ns: u64, now_ns: u64) {
        let us = ns as f64 / 1000.0;
        if now_ns.saturating_sub(self.window_start_ns) >= LATENCY_WINDOW_NS {
            self.previous_max_us = self.current_max_us;
            self.current_max_us = 0.0;
            self.window_start_ns = now_ns;
        }
        self.last_us = us;
        self.current_max_us = self.current_max_us.max(us);
        self.seen = true;
    }

    fn shown(&self) -> Option<[f64; 2]> {
        self.seen
            .then(|| [self.last_us, self.current_max_us.max(self.previous_max_us)])
    }
}

/// What the page and the Foxglove endpoint show, at one instant.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Frame {
    /// Milliseconds since the view started (the page's plot time axis).
    pub t_ms: f64,
    /// An Alert arrived within the staleness limit.
    pub live: bool,
    /// Milliseconds since the last Alert (null: none yet).
    pub feed_age_ms: Option<f64>,
    /// SAFE / WARNING / FAULT, or NO DATA when the feed is not live.
    pub state: &'static str,
    /// The last state received (also when the feed is not live).
    pub last_state: Option<&'static str>,
    /// The reasons in words.
    pub reasons: Vec<String>,
    /// The latest Alert says the alert stage cannot sound its audible warning (the page then
    /// says so: the operator must know that only the screens warn).
    pub no_sound: bool,
    /// The alarm priority of the state shown (IEC 60601-1-8): "high", "medium" or "none" (also
    /// while NO DATA: the page shows that its own way), in words, and its marks (`!!!`, `!!`),
    /// so that colour is never the only carrier. The banner flashes by it.
    pub priority: &'static str,
    pub priority_words: &'static str,
    pub marks: &'static str,
    /// The audio pause's time left (s), while the alert stage says the sound is paused.
    pub audio_paused_s: Option<f64>,
    /// An unanswered WARNING escalated (its bursts repeat sooner).
    pub escalated: bool,
    pub seq: u64,
    /// Distances, metres (null: not available).
    pub axis_m: Option<f64>,
    pub surface_m: Option<f64>,
    pub neural_m: Option<f64>,
    pub warn_m: f64,
    /// The closest link pairs and witness points (from Clearance).
    pub axis_pair: Option<Pair>,
    pub surface_pair: Option<Pair>,
    /// The mesh surface clearance and its closest bodies (0 = base .. 7 = bracelet, 8 = tool),
    /// when the distance stage computes it (`[distance] mesh = true`).
    pub mesh_m: Option<f64>,
    pub mesh_pair: Option<Pair>,
    /// Per arm the chain's points (robot 1's frame); empty when no valid geometry.
    pub arms: Vec<Vec<[f64; 3]>>,
    /// Arms in the scene (2 to 4): the geometry's count, else the Clearance's pairs', else 2.
    /// The page shows the pair matrix and names the pair in words only for three or more (two
    /// arms look as they always did).
    pub arm_count: usize,
    /// Every pair's clearance (PAIRS order), empty without a valid Clearance.
    pub pairs: Vec<PairRow>,
    /// The arms' link meshes as outlines (the page draws their projections' convex hulls
    /// instead of capsules); empty without valid geometry or without the mesh model.
    pub meshes: Vec<MeshOutline>,
    /// Capsule radius of each link 1..8 (8 = tool).
    pub radii: [f64; 8],
    pub health: Vec<StageRow>,
    pub health_live: bool,
    /// Latency per path: [last, max over the last 1-2 s] in µs.
    pub latency_us: Vec<(&'static str, Option<[f64; 2]>)>,
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Pair {
    pub distance_m: f64,
    /// 1-based numbers of the pair's arms, the lower first (`[1, 2]` for two arms).
    pub arms: [u8; 2],
    /// 1-based links of `arms[0]` and `arms[1]` (8 = tool).
    pub links: [u8; 2],
    pub witness: [[f64; 3]; 2],
}

/// One cell of the page's pair matrix.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct PairRow {
    /// 1-based, the lower first.
    pub arms: [u8; 2],
    pub axis_m: Option<f64>,
    pub surface_m: Option<f64>,
    /// The closest links of the pair (1-based, 8 = tool; 0 = none).
    pub links: [u8; 2],
    /// This pair gives the minimum (the Clearance's top `axis`).
    pub closest: bool,
    /// Its axis distance is below the warning threshold.
    pub below: bool,
    /// The axis witness points (robot 1's frame), for the Foxglove scene's pair lines; not sent
    /// to the page.
    #[serde(skip)]
    pub witness: [[f64; 3]; 2],
}

/// The arms of pair `k` of a Clearance: the pair's own numbers, else its place in PAIRS (a
/// distance stage of before the arms were carried leaves them 0).
fn pair_arms(p: &ClosestPair, k: usize) -> [u8; 2] {
    if p.arms[0] != 0 {
        p.arms
    } else {
        let (i, j) = PAIRS[k.min(PAIRS.len() - 1)];
        [i as u8 + 1, j as u8 + 1]
    }
}

fn pair_rows(c: &Clearance, warn_m: f64) -> Vec<PairRow> {
    let top = pair_arms(&c.axis, 0);
    c.pairs()
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let arms = pair_arms(&p.axis, k);
            let axis_m = finite(p.axis.distance_m);
            PairRow {
                arms,
                axis_m,
                surface_m: finite(p.surface.distance_m),
                links: p.axis.link,
                closest: arms == top,
                below: axis_m.is_some_and(|d| d < warn_m),
                witness: p.axis.witness,
            }
        })
        .collect()
}

/// Arms a Clearance carries by its pair count (1, 3, 6 pairs: 2, 3, 4 arms).
fn arms_of_pairs(pairs: u8) -> Option<usize> {
    (2..=MAX_ARMS).find(|n| clearance_messages::pair_count(*n) == pairs as usize)
}

impl Pair {
    /// A mesh pair: its `links` are bodies, 0 = base.
    fn of_mesh(p: &ClosestPair) -> Option<Pair> {
        let finite = p.distance_m.is_finite() && p.witness.iter().flatten().all(|v| v.is_finite());
        finite.then_some(Pair {
            distance_m: p.distance_m,
            arms: pair_arms(p, 0),
            links: p.link,
            witness: p.witness,
        })
    }

    fn of(p: &ClosestPair) -> Option<Pair> {
        let finite = p.distance_m.is_finite() && p.witness.iter().flatten().all(|v| v.is_finite());
        (finite && p.link[0] > 0 && p.link[1] > 0).then_some(Pair {
            distance_m: p.distance_m,
            arms: pair_arms(p, 0),
            links: p.link,
            witness: p.witness,
        })
    }
}

/// One convex part of a link mesh in robot 1's frame: a sample of its hull's vertices (the
/// support points in [`OUTLINE_DIRECTIONS`] directions), millimetre-rounded.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MeshOutline {
    pub arm: u8,
    /// 0 = base .. 7 = bracelet.
    pub body: u8,
    pub points: Vec<[f64; 3]>,
}

/// Directions whose support points outline a part.
pub const OUTLINE_DIRECTIONS: usize = 24;

/// Per convex part its outline vertices in the body frame (both arms carry the same bracelet).
#[derive(Clone, Debug)]
struct MeshModel {
    arm: clearance_mesh::ArmDisplay,
}

impl MeshModel {
    fn new(bracelet: clearance_mesh::Bracelet) -> Self {
        MeshModel {
            arm: clearance_mesh::ArmDisplay::new(bracelet, OUTLINE_DIRECTIONS),
        }
    }

    /// The outlines at the geometry's joint angles and base, None when they are not finite.
    fn outlines(&self, g: &ArmGeometry) -> Option<Vec<MeshOutline>> {
        let (q, base2) = clearance_mesh::pipeline::mesh_configuration(g)?;
        let bases = [nalgebra::Isometry3::identity(), base2.to_isometry()];
        let mm = |v: f64| (v * 1000.0).round() / 1000.0;
        let mut out = Vec::new();
        for (arm, base) in bases.iter().enumerate() {
            for (part, pose) in self.arm.posed(&q[arm], base) {
                out.push(MeshOutline {
                    arm: arm as u8,
                    body: part.body,
                    points: part
                        .vertices
                        .iter()
                        .map(|p| {
                            let w = pose * p;
                            [mm(w.x), mm(w.y), mm(w.z)]
                        })
                        .collect(),
                });
            }
        }
        Some(out)
    }
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct StageRow {
    pub name: String,
    pub status: &'static str,
    pub healthy: bool,
    pub pid: u32,
    pub restarts: u32,
    pub faults: Vec<&'static str>,
}

/// The latest samples and what was seen since the last frame.
#[derive(Debug)]
pub struct Model {
    radii: LinkRadii,
    warn_m: f64,
    stale_ns: u64,
    start_ns: u64,
    alert: Option<(Alert, u64)>,
    /// The most severe Alert since the last frame (shown if more severe than the latest).
    worst: Option<Alert>,
    clearance: Option<Clearance>,
    neural: Option<NeuralClearance>,
    geometry: Option<ArmGeometry>,
    health: Option<(Health, u64)>,
    /// The alert stage's latest account of its sound, and when it came.
    audio: Option<(AlarmAudio, u64)>,
    latency: [Window; 7],
    meshes: Option<MeshModel>,
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

impl Model {
    pub fn new(radii: LinkRadii, warn_m: f64, stale_ms: u64, start_ns: u64) -> Self {
        Model {
            radii,
            warn_m,
            stale_ns: stale_ms * 1_000_000,
            start_ns,
            alert: None,
            worst: None,
            clearance: None,
            neural: None,
            geometry: None,
            health: None,
            audio: None,
            latency: [Window::default(); 7],
            meshes: None,
        }
    }

    /// Draw the arms as their link meshes (the bracelet the distance stage uses).
    pub fn with_meshes(mut self, bracelet: clearance_mesh::Bracelet) -> Self {
        self.meshes = Some(MeshModel::new(bracelet));
        self
    }

    pub fn on_alert(&mut self, a: &Alert, now_ns: u64) {
        self.alert = Some((*a, now_ns));
        if self.worst.is_none_or(|w| a.state() > w.state()) {
            self.worst = Some(*a);
        }
        let s = &a.stamps;
        let t = a.t_acquired_ns;
        let hops = [
            s.since_acquired_ns(t, Stage::Acquire),
            s.hop_ns(Stage::Acquire, Stage::Fk),
            s.hop_ns(Stage::Fk, Stage::Distance),
            s.hop_ns(Stage::Distance, Stage::Alert),
            s.since_acquired_ns(t, Stage::Alert),
        ];
        for (w, ns) in self.latency.iter_mut().zip(hops) {
            if let Some(ns) = ns {
                w.add(ns, now_ns);
            }
        }
    }

    pub fn on_audio(&mut self, a: &AlarmAudio, now_ns: u64) {
        self.audio = Some((*a, now_ns));
    }

    pub fn on_clearance(&mut self, c: &Clearance) {
        self.clearance = Some(*c);
    }

    pub fn on_neural(&mut self, n: &NeuralClearance, now_ns: u64) {
        self.neural = Some(*n);
        let s = &n.stamps;
        if let Some(ns) = s.hop_ns(Stage::Acquire, Stage::Infer) {
            self.latency[5].add(ns, now_ns);
        }
        if let Some(ns) = s.since_acquired_ns(n.t_acquired_ns, Stage::Infer) {
            self.latency[6].add(ns, now_ns);
        }
    }

    pub fn on_geometry(&mut self, g: &ArmGeometry) {
        self.geometry = Some(*g);
    }

    pub fn on_health(&mut self, h: &Health, now_ns: u64) {
        self.health = Some((*h, now_ns));
    }

    /// The latest valid geometry (for the 3D scene of the Foxglove endpoint).
    pub fn geometry(&self) -> Option<&ArmGeometry> {
        self.geometry.as_ref().filter(|g| g.is_valid())
    }

    pub fn radii(&self) -> &LinkRadii {
        &self.radii
    }

    /// The frame for `now_ns`; starts a new decimation period.
    pub fn frame(&mut self, now_ns: u64) -> Frame {
        let worst = self.worst.take();
        let age = self.alert.map(|(_, t)| now_ns.saturating_sub(t));
        let live = age.is_some_and(|a| a <= self.stale_ns);
        let latest = self.alert.map(|(a, _)| a);
        // Within the period the most severe decision wins: a FAULT that lasted one sample
        // between two frames is still shown for one frame.
        let shown = match (latest, worst) {
            (Some(l), Some(w)) if w.state() > l.state() => Some(w),
            (l, _) => l,
        };
        let clearance = self.clearance.filter(|c| c.is_valid());
        let arm_count = self
            .geometry()
            .map(|g| g.arms())
            .or_else(|| self.clearance.and_then(|c| arms_of_pairs(c.pair_count)))
            .unwrap_or(2);
        let (state, reasons) = match (&shown, age) {
            (Some(a), Some(_)) if live => (a.state().name(), self.reasons_of(a, arm_count)),
            (Some(a), Some(age)) => (
                "NO DATA",
                vec![format!(
                    "no decision from the pipeline for {:.1} s (last state {})",
                    age as f64 / 1e9,
                    a.state().name()
                )],
            ),
            _ => (
                "NO DATA",
                vec!["waiting for the first decision of the pipeline".to_owned()],
            ),
        };
        let neural = self.neural.filter(|n| n.is_valid());
        let alert_axis = shown.and_then(|a| finite(a.axis_m));
        let health_live = self
            .health
            .is_some_and(|(_, t)| now_ns.saturating_sub(t) <= HEALTH_STALE_NS);
        let health = self
            .health
            .map(|(h, _)| h.stages().iter().map(words::stage_row).collect())
            .unwrap_or_default();
        let mut radii = [0.0; 8];
        radii.copy_from_slice(&self.radii.0[..8]);
        let priority = match shown {
            Some(a) if live => {
                AlarmPriority::from_code(a.priority()).unwrap_or(AlarmPriority::High)
            }
            _ => AlarmPriority::None,
        };
        let audio = self
            .audio
            .filter(|(_, t)| live && now_ns.saturating_sub(*t) <= AUDIO_STALE_NS)
            .map(|(a, t)| (a, now_ns.saturating_sub(t)));
        Frame {
            t_ms: now_ns.saturating_sub(self.start_ns) as f64 / 1e6,
            live,
            feed_age_ms: age.map(|a| a as f64 / 1e6),
            state,
            last_state: latest.map(|a| a.state().name()),
            reasons,
            no_sound: latest
                .is_some_and(|a| a.reason & clearance_messages::alert::reason::NO_SOUND != 0),
            priority: clearance_messages::alert::priority::name(priority.code()),
            priority_words: priority.words(),
            marks: priority.marks(),
            // Counted down from the alert stage's own publish time.
            audio_paused_s: audio.and_then(|(a, age)| {
                a.paused_for(a.t_ns.saturating_add(age))
                    .map(|left| left as f64 / 1e9)
            }),
            escalated: audio.is_some_and(|(a, _)| a.escalated != 0),
            seq: shown.map_or(0, |a| a.seq),
            axis_m: clearance
                .and_then(|c| finite(c.axis.distance_m))
                .or(alert_axis),
            surface_m: clearance.and_then(|c| finite(c.surface.distance_m)),
            neural_m: neural.and_then(|n| finite(n.predicted_m)),
            warn_m: self.warn_m,
            axis_pair: clearance.and_then(|c| Pair::of(&c.axis)),
            surface_pair: clearance.and_then(|c| Pair::of(&c.surface)),
            mesh_m: clearance
                .as_ref()
                .and_then(|c| c.mesh())
                .map(|m| m.distance_m),
            mesh_pair: clearance
                .as_ref()
                .and_then(|c| c.mesh())
                .and_then(Pair::of_mesh),
            arms: self
                .geometry()
                .map(|g| (0..g.arms()).map(|arm| g.chain(arm).to_vec()).collect())
                .unwrap_or_default(),
            arm_count,
            pairs: clearance
                .map(|c| pair_rows(&c, self.warn_m))
                .unwrap_or_default(),
            // The mesh clearance is two arms' only (the config check refuses it for more).
            meshes: match (&self.meshes, self.geometry()) {
                (Some(m), Some(g)) if g.arms() == 2 => m.outlines(g).unwrap_or_default(),
                _ => Vec::new(),
            },
            radii,
            health,
            health_live,
            latency_us: LATENCY_PATHS
                .iter()
                .zip(&self.latency)
                .map(|(name, w)| (*name, w.shown()))
                .collect(),
        }
    }

    /// The reasons of a live Alert in words; with three or more arms the pair it is about
    /// first ("arm 1 and arm 3, links 6 and 7") when it is not SAFE, and an invalid arm by
    /// number whatever the count ("arm 3 invalid").
    fn reasons_of(&self, a: &Alert, arm_count: usize) -> Vec<String> {
        let mut out = Vec::new();
        if a.bad_arms != 0 {
            out.push(bad_arms_words(a.bad_arms));
        }
        if arm_count > 2 && a.state() != AlertState::Safe && a.arms[0] != 0 && a.bad_arms == 0 {
            out.push(pair_words(a.arms, a.links));
        }
        out.extend(words::alert_reasons(a.reason, self.warn_m));
        out
    }

    /// Whether the state shown is a live SAFE/WARNING/FAULT (for tests and logs).
    pub fn live_state(&self, now_ns: u64) -> Option<AlertState> {
        self.alert
            .filter(|(_, t)| now_ns.saturating_sub(*t) <= self.stale_ns)
            .map(|(a, _)| a.state())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clearance_messages::geometry::VALID;
    use clearance_messages::{StageHealth, Stamps};

    const MS: u64 = 1_000_000;

    fn alert(seq: u64, state: AlertState, reason: u32) -> Alert {
        Alert {
            seq,
            t_acquired_ns: 1000,
            stamps: Stamps {
                acquire_ns: 2000,
                fk_ns: 3000,
                distance_ns: 5000,
                infer_ns: 0,
                alert_ns: 9000,
            },
            axis_m: 0.3,
            surface_m: 0.2,
            neural_m: f64::NAN,
            state: state as u8,
            priority: 0,
            _pad: [0; 2],
            reason,
            estimates: 1,
            _pad2: 0,
            axis_rate_m_s: f64::NAN,
            predicted_axis_m: f64::NAN,
            time_to_threshold_s: f64::NAN,
            arms: [1, 2],
            links: [7, 7],
            bad_arms: 0,
            _pad3: [0; 3],
        }
    }

    fn model() -> Model {
        Model::new(LinkRadii::GEN3, 0.2, 300, 0)
    }

    #[test]
    fn silence_is_no_data_never_the_last_state() {
        let mut m = model();
        let f = m.frame(10 * MS);
        assert_eq!(f.state, "NO DATA");
        assert!(!f.live);
        m.on_alert(&alert(1, AlertState::Safe, 0), 20 * MS);
        let f = m.frame(30 * MS);
        assert_eq!((f.state, f.live), ("SAFE", true));
        let f = m.frame(400 * MS);
        assert_eq!(
            (f.state, f.live, f.last_state),
            ("NO DATA", false, Some("SAFE"))
        );
        assert!(f.reasons[0].contains("last state SAFE"), "{:?}", f.reasons);
    }

    /// The priority in words and marks, and the audio pause's countdown while the alert stage
    /// (heard within 2 s) says the sound is paused.
    #[test]
    fn the_priority_and_the_pause_are_shown() {
        let mut m = model();
        let mut a = alert(1, AlertState::Warning, 0);
        a.priority = clearance_messages::alert::priority::MEDIUM;
        m.on_alert(&a, MS);
        let f = m.frame(2 * MS);
        assert_eq!(
            (f.priority, f.priority_words, f.marks),
            ("medium", "medium priority", "!!")
        );
        assert_eq!(f.audio_paused_s, None);
        let mut audio = AlarmAudio::EMPTY;
        audio.t_ns = 2 * MS;
        audio.paused_until_ns = 2 * MS + 120_000 * MS;
        m.on_audio(&audio, 2 * MS);
        m.on_alert(&a, 100 * MS);
        let f = m.frame(102 * MS);
        assert_eq!(f.audio_paused_s, Some(119.9));
        // The alert stage silent (or the feed lost): no pause shown.
        m.on_alert(&a, 2_500 * MS);
        assert_eq!(m.frame(2_600 * MS).audio_paused_s, None);
        a.priority = 9; // unknown: high (fail-safe)
        m.on_alert(&a, 2_700 * MS);
        assert_eq!(m.frame(2_701 * MS).marks, "!!!");
        assert_eq!(m.frame(9_000 * MS).priority, "none", "NO DATA");
    }

    /// A cart that cannot sound its alarm is said on the page (a notice: no reason of the
    /// state, and no state raised), until an Alert says it sounds again.
    #[test]
    fn a_silent_alert_stage_is_said_apart_from_the_reasons() {
        use clearance_messages::alert::reason::NO_SOUND;
        let mut m = model();
        assert!(!m.frame(MS).no_sound);
        m.on_alert(&alert(1, AlertState::Safe, NO_SOUND), 2 * MS);
        let f = m.frame(3 * MS);
        assert!(f.no_sound && f.reasons.is_empty());
        assert_eq!(f.state, "SAFE");
        m.on_alert(&alert(2, AlertState::Safe, 0), 4 * MS);
        assert!(!m.frame(5 * MS).no_sound);
    }

    #[test]
    fn the_most_severe_state_of_a_period_is_shown_once() {
        let mut m = model();
        m.on_alert(&alert(1, AlertState::Safe, 0), MS);
        m.on_alert(
            &alert(
                2,
                AlertState::Fault,
                clearance_messages::alert::reason::STALE_INPUT,
            ),
            2 * MS,
        );
        m.on_alert(&alert(3, AlertState::Safe, 0), 3 * MS);
        let f = m.frame(4 * MS);
        assert_eq!((f.state, f.seq), ("FAULT", 2));
        assert!(!f.reasons.is_empty());
        let f = m.frame(5 * MS);
        assert_eq!((f.state, f.seq), ("SAFE", 3));
    }

    #[test]
    fn latency_and_geometry_come_from_the_samples() {
        let mut m = model();
        m.on_alert(&alert(1, AlertState::Warning, 1), MS);
        let f = m.frame(2 * MS);
        let e2e = f
            .latency_us
            .iter()
            .find(|(n, _)| *n == "end_to_end")
            .unwrap();
        assert_eq!(e2e.1, Some([8.0, 8.0]));
        assert!(f.arms.is_empty());
        let mut g = ArmGeometry::invalid(1, 0, Stamps::default(), 0);
        g.flags = VALID;
        g.point_count = [8, 9, 0, 0];
        g.points = [[[0.5; 3]; 9]; MAX_ARMS];
        m.on_geometry(&g);
        let mut h = Health::EMPTY;
        h.stage_count = 1;
        h.stages[0] = StageHealth::new("fk");
        m.on_health(&h, 2 * MS);
        let f = m.frame(3 * MS);
        assert_eq!((f.arms[0].len(), f.arms[1].len()), (8, 9));
        assert_eq!(f.health[0].name, "fk");
        assert!(f.health_live);
        // Serialises (NaN-free) for the page.
        let json = serde_json::to_string(&f).unwrap();
        assert!(json.contains("\"state\":\"WARNING\""), "{json}");
        assert!(f.meshes.is_empty(), "no mesh model, no meshes");
    }

    /// Three arms: every arm's chain, the pair matrix (the closest pair and a pair below the
    /// threshold marked), the WARNING naming its pair; two arms keep today's reasons.
    #[test]
    fn three_arms_give_every_chain_the_pairs_and_the_pair_in_words() {
        use clearance_messages::{PairClearance, MAX_PAIRS};
        let mut m = model();
        let mut g = ArmGeometry::invalid(1, 0, Stamps::default(), 0);
        g.flags = VALID;
        g.arm_count = 3;
        g.point_count = [9, 9, 9, 0];
        g.points = std::array::from_fn(|a| [[a as f64; 3]; 9]);
        m.on_geometry(&g);
        let mut c = Clearance::invalid(1, 0, Stamps::default(), 0);
        c.flags = VALID;
        c.pair_count = 3;
        let pair = |arms: [u8; 2], d: f64, links: [u8; 2]| {
            let mut p = PairClearance::NONE;
            p.axis = ClosestPair {
                distance_m: d,
                witness: [[0.0; 3], [d, 0.0, 0.0]],
                link: links,
                arms,
                _pad: [0; 4],
            };
            p.surface = ClosestPair {
                distance_m: d - 0.1,
                ..p.axis
            };
            p
        };
        c.pairs = [PairClearance::NONE; MAX_PAIRS];
        c.pairs[0] = pair([1, 2], 0.6, [7, 7]);
        c.pairs[1] = pair([1, 3], 0.15, [6, 7]);
        c.pairs[2] = pair([2, 3], 0.25, [8, 5]);
        c.axis = c.pairs[1].axis;
        c.surface = c.pairs[1].surface;
        m.on_clearance(&c);
        let mut a = alert(
            1,
            AlertState::Warning,
            clearance_messages::alert::reason::AXIS_BELOW_THRESHOLD,
        );
        a.arms = [1, 3];
        a.links = [6, 7];
        m.on_alert(&a, MS);
        let f = m.frame(2 * MS);
        assert_eq!(f.arm_count, 3);
        assert_eq!(f.arms.len(), 3);
        assert_eq!(f.arms[2][0], [2.0; 3]);
        let cells: Vec<([u8; 2], bool, bool)> = f
            .pairs
            .iter()
            .map(|p| (p.arms, p.closest, p.below))
            .collect();
        assert_eq!(
            cells,
            [
                ([1, 2], false, false),
                ([1, 3], true, true),
                ([2, 3], false, false)
            ]
        );
        assert_eq!(f.pairs[2].links, [8, 5]);
        assert_eq!(f.axis_pair.as_ref().unwrap().arms, [1, 3]);
        assert_eq!(
            f.reasons[0], "arm 1 and arm 3, links 6 and 7",
            "{:?}",
            f.reasons
        );
        assert!(
            f.reasons[1].starts_with("arms closer than"),
            "{:?}",
            f.reasons
        );
        // An invalid arm is named (and no pair).
        a.state = AlertState::Fault as u8;
        a.reason = clearance_messages::alert::reason::INVALID_DATA;
        a.bad_arms = 0b100;
        m.on_alert(&a, 3 * MS);
        let f = m.frame(4 * MS);
        assert_eq!(f.reasons[0], "arm 3 invalid", "{:?}", f.reasons);
        assert!(
            !f.reasons.iter().any(|r| r.starts_with("arm 1 and")),
            "{:?}",
            f.reasons
        );

        // Two arms: the reasons as they always were, one pair.
        let mut m = model();
        let mut g2 = g;
        g2.arm_count = 2;
        m.on_geometry(&g2);
        c.pair_count = 1;
        c.pairs[0] = pair([1, 2], 0.15, [6, 7]);
        c.axis = c.pairs[0].axis;
        m.on_clearance(&c);
        let mut a = alert(
            1,
            AlertState::Warning,
            clearance_messages::alert::reason::AXIS_BELOW_THRESHOLD,
        );
        a.arms = [1, 2];
        m.on_alert(&a, MS);
        let f = m.frame(2 * MS);
        assert_eq!((f.arm_count, f.arms.len(), f.pairs.len()), (2, 2, 1));
        assert_eq!(f.reasons, ["arms closer than 0.20 m"]);
    }

    #[test]
    fn mesh_outlines_follow_the_joint_angles_and_base() {
        use clearance_messages::{ArmState, RigidTransform, SourceKind};
        let mut m = model().with_meshes(clearance_mesh::Bracelet::Vision);
        let mut s = ArmState::empty(1, SourceKind::Mock);
        s.q = std::array::from_fn(|j| 0.3 - 0.07 * j as f64);
        s.bases[1] = RigidTransform::from(clearance_kinematics::BasePose::from_xyz_yaw(
            1.0, 0.1, 0.0, 2.9,
        ));
        // The geometry fk publishes: points from the kinematics, joints and base copied.
        let mut g = ArmGeometry::invalid(1, 1, Stamps::default(), 0);
        g.flags = VALID;
        g.point_count = [8, 8, 0, 0];
        g.joints = s.q;
        g.bases[1] = s.bases[1];
        let bases = [
            clearance_kinematics::BasePose::IDENTITY,
            clearance_kinematics::BasePose::from(s.bases[1]),
        ];
        let qs = [s.q1(), s.q2()];
        for arm in 0..2 {
            let pose = clearance_kinematics::forward(&qs[arm], &bases[arm]);
            for (dst, p) in g.points[arm].iter_mut().zip(&pose.points) {
                *dst = [p.x, p.y, p.z];
            }
        }
        m.on_geometry(&g);
        let f = m.frame(MS);
        // Vision bracelets: 13 convex parts per arm.
        assert_eq!(f.meshes.len(), 26);
        for o in &f.meshes {
            assert!(o.points.len() >= 8, "{o:?}");
            // Every outline vertex lies near its body's origin (within the longest link).
            let origin = g.points[o.arm as usize][o.body as usize];
            for p in &o.points {
                let d = (0..3)
                    .map(|i| (p[i] - origin[i]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                assert!(
                    d < 0.6,
                    "arm {} body {}: {d} m from its origin",
                    o.arm,
                    o.body
                );
            }
        }
        // Non-finite joints: no outlines, the rest of the frame as before.
        g.joints[3] = f64::NAN;
        m.on_geometry(&g);
        assert!(m.frame(2 * MS).meshes.is_empty());
    }
}
