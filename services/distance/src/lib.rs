//! The distance stage: the exact minimum distance between the arms over all link pairs, axis to
//! axis (the paper's line-segment model) and between capsule surfaces with per-link radii,
//! with the closest links and witness points (ArmGeometry -> Clearance), and, when the geometry
//! carries point velocities, the exact rate of change of both distances (RATES_VALID; see
//! shared/geometry's `rate` module and docs/prediction.md). Invalid in, invalid out (reasons
//! carried); a non-finite distance is COMPUTE_FAILED; non-finite rates only leave RATES_VALID off.
//! With `mesh = true` it also computes the mesh clearance (the convex hulls of the Gen3 link
//! meshes placed by the sample's joint angles, shared/mesh: negative = penetration depth) into
//! `Clearance.mesh` with MESH_VALID; a mesh clearance that cannot be computed makes the whole
//! sample COMPUTE_FAILED, so that a configured mesh rule never silently goes missing. Three and
//! four arms: every pair's mesh clearance in `pairs[p].mesh` (shared/mesh's N-arm scene, every
//! pair computed: the alert judges each), the minimum on top.
//!
//! Its section of the pipeline TOML:
//! ```toml
//! [distance]
//! input_deadline_ms = 100      # StageSettings (also tick_ms, health_stage)
//! health_stage = "fk"
//! radii = "gen3"               # capsule radii: "gen3" (mesh fit) or "paper" (75 mm)
//! # link_radii_m = [0.062, 0.063, 0.063, 0.063, 0.063, 0.054, 0.054, 0.005]  # overrides radii, links 1..7 + tool
//! mesh = false                 # opt-in mesh clearance (costs latency: docs/geometry.md)
//! bracelet = "vision"          # "vision" or "no_vision", the mesh of link 7
//! ```

use clearance_geometry::{arm_distance_points, arm_distance_rate_points, Closest, LinkRadii};
use clearance_mesh::{ArmShapes, ArmsMeshScene, Bracelet, MeshClearance, MeshScene, ToolShape};
use clearance_messages::clearance::{MESH_VALID, RATES_VALID};
use clearance_messages::geometry::VALID;
use clearance_messages::{
    pair_count, reason, ArmGeometry, Clearance, ClosestPair, Stage as StageId, MAX_ARMS, MAX_PAIRS,
    PAIRS,
};
use clearance_runtime::Stage;
use nalgebra::Point3;

/// `[distance]`: its schema is in clearance-config (the supervisor checks it at load too).
pub use clearance_config::stages::distance::{BraceletKind, DistanceConfig, RadiiPreset};
/// What `[distance]` selects and what places the meshes of a geometry: shared/mesh's, because
/// the recorder and the viewer draw the same bodies.
pub use clearance_mesh::pipeline::{
    bracelet, link_radii, mesh_arms_configuration, mesh_configuration,
};

pub struct DistanceStage {
    radii: LinkRadii,
    mesh: Option<MeshModel>,
}

/// The mesh model of every arm, rebuilt when the instruments the geometry carries change.
struct MeshModel {
    bracelet: Bracelet,
    /// Instrument length per arm (m, 0 = none) the scenes were built with.
    tools: [f64; MAX_ARMS],
    /// Arms 1 and 2: the two-arm computation.
    scene: MeshScene,
    /// Every arm: three and four arms, every pair.
    arms: ArmsMeshScene,
}

/// Every pair's mesh clearance of one sample ([`PAIRS`] order) and the index of the minimum.
struct MeshPairs {
    pairs: [ClosestPair; MAX_PAIRS],
    min: usize,
}

/// Two instrument lengths within this are the same instrument (m).
const TOOL_MATCH_M: f64 = 1e-9;

impl MeshModel {
    fn new(bracelet: Bracelet, tools: [f64; MAX_ARMS], tool_radius: f64) -> Self {
        let arm = |l: f64| {
            let tool = (l > 0.0).then_some(ToolShape {
                length: l,
                radius: tool_radius,
            });
            ArmShapes::new(bracelet, tool)
        };
        let shapes: [ArmShapes; MAX_ARMS] = std::array::from_fn(|k| arm(tools[k]));
        MeshModel {
            bracelet,
            tools,
            scene: MeshScene {
                arms: [shapes[0].clone(), shapes[1].clone()],
            },
            arms: ArmsMeshScene { arms: shapes },
        }
    }
}

/// The instrument length of `arm` in `g` (0 = none): its tool tip's distance from the flange.
fn tool_length(g: &ArmGeometry, arm: usize) -> f64 {
    let chain = g.chain(arm);
    match chain {
        [.., p7, tip] if chain.len() == clearance_messages::MODEL_POINTS => {
            (0..3).map(|i| (tip[i] - p7[i]).powi(2)).sum::<f64>().sqrt()
        }
        _ => 0.0,
    }
}

/// The mesh clearance of arms `i < j` (0-based); None when any of it is not finite.
fn mesh_pair(m: &MeshClearance, (i, j): (usize, usize)) -> Option<ClosestPair> {
    let finite = m.distance.is_finite()
        && m.witness_a
            .iter()
            .chain(m.witness_b.iter())
            .all(|v| v.is_finite());
    let w = |p: &Point3<f64>| [p.x, p.y, p.z];
    finite.then(|| ClosestPair {
        distance_m: m.distance,
        witness: [w(&m.witness_a), w(&m.witness_b)],
        link: [m.body_a, m.body_b],
        arms: [i as u8 + 1, j as u8 + 1],
        _pad: [0; 4],
    })
}

/// The closest pair of arms `i < j` (0-based).
fn pair(c: &Closest, (i, j): (usize, usize)) -> ClosestPair {
    let w = |p: &Point3<f64>| [p.x, p.y, p.z];
    ClosestPair {
        distance_m: c.distance,
        witness: [w(&c.witness_a), w(&c.witness_b)],
        link: [c.link_a, c.link_b],
        arms: [i as u8 + 1, j as u8 + 1],
        _pad: [0; 4],
    }
}

/// Index of the smallest of `values` (the first on ties; NaN never smallest).
fn argmin(values: impl Iterator<Item = f64>) -> usize {
    let mut best = (0, f64::INFINITY);
    for (k, v) in values.enumerate() {
        if v < best.1 {
            best = (k, v);
        }
    }
    best.0
}

impl DistanceStage {
    pub fn new(radii: LinkRadii) -> Self {
        DistanceStage { radii, mesh: None }
    }

    /// The stage of `cfg` (its radii, and the mesh clearance when it asks for it) for arms
    /// holding instruments of `tool_length_m` (per arm, fk's or `[[arms]]`', 0 = none; arms
    /// beyond the slice none; another length in the geometry rebuilds the mesh model once).
    pub fn from_config(cfg: &DistanceConfig, tool_length_m: &[f64]) -> Result<Self, String> {
        let stage = DistanceStage::new(link_radii(cfg)?);
        Ok(if cfg.mesh {
            stage.with_mesh(bracelet(cfg.bracelet), tool_length_m)
        } else {
            stage
        })
    }

    /// The same stage computing the mesh clearance too, the model built now for instruments
    /// of `tool_length_m` per arm (arms beyond the slice none; the instrument's radius is the
    /// capsule radius of the tool link).
    pub fn with_mesh(mut self, bracelet: Bracelet, tool_length_m: &[f64]) -> Self {
        let tools = std::array::from_fn(|k| tool_length_m.get(k).copied().unwrap_or(0.0));
        self.mesh = Some(MeshModel::new(
            bracelet,
            tools,
            self.radii.0[clearance_geometry::MAX_LINKS - 1],
        ));
        self
    }

    /// Whether this stage computes the mesh clearance.
    pub fn computes_mesh(&self) -> bool {
        self.mesh.is_some()
    }

    /// Every pair's mesh clearance of valid geometry (None when the stage computes none):
    /// `Some(None)` when it cannot be computed (anything not finite).
    fn mesh_clearance(&mut self, g: &ArmGeometry) -> Option<Option<MeshPairs>> {
        let tool_radius = self.radii.0[clearance_geometry::MAX_LINKS - 1];
        let model = self.mesh.as_mut()?;
        let arms = g.arms();
        let tools: [f64; MAX_ARMS] = std::array::from_fn(|k| {
            if k < arms {
                tool_length(g, k)
            } else {
                model.tools[k]
            }
        });
        if (0..arms).any(|a| (tools[a] - model.tools[a]).abs() > TOOL_MATCH_M) {
            tracing::info!(
                ?tools,
                built = ?model.tools,
                "the geometry's instruments differ from the mesh model's: rebuilt once"
            );
            *model = MeshModel::new(model.bracelet, tools, tool_radius);
        }
        let mut out = MeshPairs {
            pairs: [ClosestPair::NONE; MAX_PAIRS],
            min: 0,
        };
        if arms == 2 {
            // The two-arm computation, as before three and four arms.
            let Some(([q1, q2], base2)) = mesh_configuration(g) else {
                return Some(None);
            };
            let m = model.scene.clearance(&q1, &q2, &base2);
            let Some(pair) = mesh_pair(&m, (0, 1)) else {
                return Some(None);
            };
            out.pairs[0] = pair;
            return Some(Some(out));
        }
        // Every pair computed (no culling): the alert judges each pair's own clearance.
        let Some(config) = mesh_arms_configuration(g) else {
            return Some(None);
        };
        let Ok(m) = model.arms.clearance(&config) else {
            return Some(None);
        };
        for (p, &ij) in PAIRS[..pair_count(arms)].iter().enumerate() {
            match m.pairs[p].computed().and_then(|c| mesh_pair(c, ij)) {
                Some(pair) => out.pairs[p] = pair,
                None => return Some(None),
            }
        }
        out.min = m.closest;
        Some(Some(out))
    }

    /// The clearance of valid geometry (also used offline by tests): every pair of its arms
    /// (the two-arm computation on the world-frame chains), the minimum over them on top.
    pub fn clearance(&mut self, g: &ArmGeometry) -> Clearance {
        let mut c = Clearance::invalid(g.seq, g.t_acquired_ns, g.stamps, g.reason);
        c.bad_arms = g.bad_arms;
        c.lagging_arms = g.lagging_arms;
        let arms = g.arms();
        if (0..arms).any(|arm| g.chain(arm).len() < 2) {
            c.reason |= reason::COMPUTE_FAILED;
            return c;
        }
        let pairs = pair_count(arms);
        for (p, &(i, j)) in PAIRS[..pairs].iter().enumerate() {
            let out = &mut c.pairs[p];
            let d = if g.has_velocities() {
                let r = arm_distance_rate_points(
                    g.chain(i),
                    g.chain_velocities(i),
                    g.chain(j),
                    g.chain_velocities(j),
                    &self.radii,
                    &self.radii,
                );
                out.axis_rate_m_s = r.axis_rate;
                out.surface_rate_m_s = r.surface_rate;
                r.distance
            } else {
                arm_distance_points(g.chain(i), g.chain(j), &self.radii, &self.radii)
            };
            out.axis = pair(&d.axis, (i, j));
            out.surface = pair(&d.surface, (i, j));
        }
        c.pair_count = pairs as u8;
        // The minimum over the pairs, each with the rate of the pair that gives it.
        let used = &c.pairs[..pairs];
        let axis = argmin(used.iter().map(|p| p.axis.distance_m));
        let surface = argmin(used.iter().map(|p| p.surface.distance_m));
        c.axis = used[axis].axis;
        c.axis_rate_m_s = used[axis].axis_rate_m_s;
        c.surface = used[surface].surface;
        c.surface_rate_m_s = used[surface].surface_rate_m_s;
        let pair_values_finite = used
            .iter()
            .all(|p| p.axis.distance_m.is_finite() && p.surface.distance_m.is_finite());
        let rates_finite = used
            .iter()
            .all(|p| p.axis_rate_m_s.is_finite() && p.surface_rate_m_s.is_finite());
        // Every pair's mesh clearance, the minimum on top.
        let mesh = self.mesh_clearance(g);
        if let Some(Some(m)) = &mesh {
            for (out, pair) in c.pairs[..pairs].iter_mut().zip(&m.pairs) {
                out.mesh = *pair;
            }
            c.mesh = m.pairs[m.min];
        }
        let mesh_ok = !matches!(mesh, Some(None));
        if c.axis.distance_m.is_finite()
            && c.surface.distance_m.is_finite()
            && pair_values_finite
            && mesh_ok
        {
            c.flags = VALID;
            if mesh.is_some() {
                c.flags |= MESH_VALID;
            }
            if rates_finite {
                c.flags |= RATES_VALID;
            } else {
                (c.axis_rate_m_s, c.surface_rate_m_s) = (f64::NAN, f64::NAN);
                for p in &mut c.pairs[..pairs] {
                    (p.axis_rate_m_s, p.surface_rate_m_s) = (f64::NAN, f64::NAN);
                }
            }
        } else {
            c.reason |= reason::COMPUTE_FAILED;
        }
        c
    }
}

impl Stage for DistanceStage {
    type In = ArmGeometry;
    type Out = Clearance;
    const STAGE: StageId = StageId::Distance;
    const INPUT: &'static str = clearance_messages::topics::DISTANCE.input().name();
    const OUTPUT: &'static str = clearance_messages::topics::DISTANCE.output().name();

    fn process(&mut self, g: &ArmGeometry) -> Clearance {
        if g.is_valid() {
            self.clearance(g)
        } else {
            let mut c = Clearance::invalid(g.seq, g.t_acquired_ns, g.stamps, g.reason);
            c.bad_arms = g.bad_arms;
            c.lagging_arms = g.lagging_arms;
            c
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clearance_kinematics::{BasePose, GeometryFk, Scene, Tool};
    use clearance_messages::{ArmState, RigidTransform, SourceKind};

    fn state(q: [f64; 14], dq: [f64; 14]) -> ArmState {
        let mut s = ArmState::empty(5, SourceKind::Mock);
        s.q[..14].copy_from_slice(&q);
        s.dq[..14].copy_from_slice(&dq);
        s.bases[1] = RigidTransform::from(BasePose::from_xyz_yaw(1.2, 0.0, 0.0, 3.1));
        s.t_acquired_ns = 1;
        s.validate(true);
        s
    }

    #[test]
    fn rates_are_the_scene_rates_and_absent_without_velocities() {
        let fk = GeometryFk::new([0.0; 2]);
        let mut stage = DistanceStage::new(LinkRadii::GEN3);
        let q: [f64; 14] = std::array::from_fn(|j| if j % 7 == 1 { 0.6 } else { 0.05 * j as f64 });
        let dq: [f64; 14] = std::array::from_fn(|j| if j % 7 == 1 { 0.4 } else { 0.02 * j as f64 });
        let s = state(q, dq);
        let c = stage.process(&fk.geometry(&s));
        assert!(c.is_valid());
        let expected = Scene::default().evaluate_rates(
            &s.q1(),
            s.dq[..7].try_into().unwrap(),
            &s.q2(),
            s.dq[7..14].try_into().unwrap(),
            &BasePose::from(s.bases[1]),
        );
        let (axis_rate, surface_rate) = c.rates().expect("rates");
        assert!((axis_rate - expected.axis_rate).abs() < 1e-12);
        assert!((surface_rate - expected.surface_rate).abs() < 1e-12);
        assert!(axis_rate < 0.0, "leaning in on joint 2 closes: {axis_rate}");
        assert!((c.axis.distance_m - expected.distance.axis.distance).abs() < 1e-12);

        let mut no_velocities = dq;
        no_velocities[9] = f64::INFINITY;
        let c = stage.process(&fk.geometry(&state(q, no_velocities)));
        assert!(
            c.is_valid(),
            "velocities are informational for the distance"
        );
        assert_eq!(c.rates(), None);
        assert!(c.axis_rate_m_s.is_nan() && c.flags & RATES_VALID == 0);
    }

    /// Equal to a picometre: the same computation up to the rounding of its last bit.
    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12
    }

    /// Equal to the query's accuracy (GJK's 1 um, EPA's relative tolerance on a depth): for
    /// shapes that differ in the last bits, whose searches take other paths.
    fn close_to_accuracy(a: f64, b: f64) -> bool {
        let depth = (-b).max(0.0) * clearance_mesh::epa::RELATIVE_TOLERANCE * 1.1;
        (a - b).abs() <= 2.0 * clearance_mesh::gjk::TOLERANCE + depth
    }

    fn q_of(seed: u64) -> [f64; 14] {
        // Deterministic, varied joint angles within the limits (|q| < 2 rad).
        std::array::from_fn(|j| (((seed * 31 + j as u64 * 17) % 97) as f64 / 97.0 - 0.5) * 3.6)
    }

    #[test]
    fn mesh_is_off_by_default_and_the_library_value_when_on() {
        let fk = GeometryFk::new([0.0; 2]);
        let mut off = DistanceStage::from_config(&DistanceConfig::default(), &[0.0; 2]).unwrap();
        assert!(!off.computes_mesh());
        let cfg = DistanceConfig {
            mesh: true,
            bracelet: BraceletKind::NoVision,
            ..DistanceConfig::default()
        };
        let mut on = DistanceStage::from_config(&cfg, &[0.0; 2]).unwrap();
        let library = MeshScene::from_scene(&Scene::default(), [Bracelet::NoVision; 2]);
        for seed in 0..200 {
            let s = state(q_of(seed), [0.0; 14]);
            let g = fk.geometry(&s);
            let c = off.process(&g);
            assert!(c.is_valid() && c.mesh().is_none() && c.flags & MESH_VALID == 0);
            let c = on.process(&g);
            let m = c.mesh().expect("MESH_VALID on a valid sample");
            let want = library.clearance(&s.q1(), &s.q2(), &BasePose::from(s.bases[1]));
            // The same computation; the stage's warm search may round the last bit differently.
            assert!(
                close(m.distance_m, want.distance),
                "seed {seed}: {m:?} vs {want:?}"
            );
            assert_eq!(m.link, [want.body_a, want.body_b]);
            let wb = [want.witness_b.x, want.witness_b.y, want.witness_b.z];
            assert!(
                (0..3).all(|i| close(m.witness[1][i], wb[i])),
                "seed {seed}: {:?} vs {wb:?}",
                m.witness[1]
            );
            // The same axis and surface as without the mesh.
            let plain = off.process(&g);
            assert_eq!((c.axis, c.surface), (plain.axis, plain.surface));
        }
        // Robot 2's base 0.1 m from robot 1's: the arms overlap, the clearance is a (negative)
        // penetration depth.
        let mut s = state(q_of(3), [0.0; 14]);
        s.bases[1] = RigidTransform::from(BasePose::from_xyz_yaw(0.1, 0.0, 0.0, 3.1));
        s.validate(true);
        let m = *on.process(&fk.geometry(&s)).mesh().expect("mesh");
        let want = library.clearance(&s.q1(), &s.q2(), &BasePose::from(s.bases[1]));
        assert!(
            m.distance_m < 0.0 && close(m.distance_m, want.distance),
            "{m:?} vs {want:?}"
        );
        // Invalid in, invalid out, without a mesh.
        let mut bad = state(q_of(1), [0.0; 14]);
        bad.q[2] = f64::NAN;
        bad.validate(true);
        let c = on.process(&fk.geometry(&bad));
        assert!(!c.is_valid() && c.mesh().is_none());
    }

    #[test]
    fn mesh_follows_the_instruments_of_the_geometry() {
        let fk = GeometryFk::new([0.3, 0.0]);
        let cfg = DistanceConfig {
            mesh: true,
            ..DistanceConfig::default()
        };
        // Built for the instruments fk uses, and built without them (rebuilt on the first sample).
        let mut stages = [
            DistanceStage::from_config(&cfg, &[0.3, 0.0]).unwrap(),
            DistanceStage::from_config(&cfg, &[0.0, 0.0]).unwrap(),
        ];
        let scene = Scene {
            tools: [Some(Tool { length: 0.3 }), None],
            ..Scene::default()
        };
        let library = MeshScene::from_scene(&scene, [Bracelet::Vision; 2]);
        let mut tool_closest = 0;
        for seed in 0..300 {
            let s = state(q_of(seed), [0.0; 14]);
            let g = fk.geometry(&s);
            let want = library.clearance(&s.q1(), &s.q2(), &BasePose::from(s.bases[1]));
            for stage in &mut stages {
                let m = *stage.process(&g).mesh().expect("mesh");
                // The second stage's model is rebuilt for the instrument length measured from
                // the geometry's points, off in the last bits.
                assert!(
                    close_to_accuracy(m.distance_m, want.distance),
                    "seed {seed}: {m:?} vs {want:?}"
                );
                assert_eq!(m.link, [want.body_a, want.body_b]);
            }
            tool_closest += usize::from(want.body_a == clearance_mesh::TOOL_BODY as u8);
        }
        assert!(
            tool_closest > 0,
            "the instrument is the closest body sometimes"
        );
    }

    /// Three and four arms: every pair's mesh clearance is the library's N-arm computation of
    /// that pair, the minimum on top naming its pair; the axis and surface as without the mesh.
    #[test]
    fn three_and_four_arms_carry_every_pairs_mesh_clearance() {
        use clearance_kinematics::ArmsScene;
        let cfg = DistanceConfig {
            mesh: true,
            ..DistanceConfig::default()
        };
        let library =
            ArmsMeshScene::from_scene(&ArmsScene::default(), [Bracelet::Vision; MAX_ARMS]);
        for (file, n) in [("arms3_approach.toml", 3), ("arms4_approach.toml", 4)] {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../config/scenarios")
                .join(file);
            let states: Vec<ArmState> = clearance_scenario::Scenario::load(&path)
                .unwrap()
                .run(1)
                .step_by(97)
                .collect();
            let fk = GeometryFk::with_tools([0.0; MAX_ARMS]);
            let mut on = DistanceStage::from_config(&cfg, &[0.0; MAX_ARMS]).unwrap();
            let mut off = DistanceStage::from_config(&DistanceConfig::default(), &[]).unwrap();
            let mut closest = std::collections::BTreeSet::new();
            for s in &states {
                let g = fk.geometry(s);
                assert_eq!(g.arms(), n);
                let c = on.process(&g);
                assert!(c.is_valid() && c.flags & MESH_VALID != 0, "{c:?}");
                let config = mesh_arms_configuration(&g).unwrap();
                for k in 0..n {
                    assert_eq!(config.joints(k)[..], s.q[k * 7..(k + 1) * 7]);
                }
                let want = library.clearance(&config).unwrap();
                assert_eq!(c.pairs().len(), pair_count(n));
                for (p, &(i, j)) in PAIRS[..pair_count(n)].iter().enumerate() {
                    let m = &c.pairs[p].mesh;
                    let w = want.pairs[p].computed().expect("every pair computed");
                    assert_eq!(m.distance_m, w.distance, "pair {p}");
                    assert_eq!(m.link, [w.body_a, w.body_b]);
                    assert_eq!(m.arms, [i as u8 + 1, j as u8 + 1]);
                }
                let (i, j, min) = want.min();
                let top = c.mesh().expect("the minimum on top");
                assert_eq!(top.distance_m, min.distance);
                assert_eq!(top.arms, [i as u8 + 1, j as u8 + 1]);
                closest.insert(top.arms);
                let without = off.process(&g);
                assert_eq!((c.axis, c.surface), (without.axis, without.surface));
                assert_eq!(c.pairs[0].axis, without.pairs[0].axis);
            }
            assert!(!closest.is_empty());
        }
    }
}
