//! Mesh clearance against independent references: every pair of parts without bounds or culling,
//! and a brute force over the transformed triangles of Kinova's meshes themselves (the hull
//! distance must never exceed the mesh distance); parallel, touching and overlapping arms.

use clearance_geometry::closest_points;
use clearance_kinematics::{BasePose, JOINT_LIMITS};
use clearance_mesh::data::decode_meshes;
use clearance_mesh::frames::{dh_frames, urdf_to_dh, BodyFrames, BODIES};
use clearance_mesh::model::MESH_BODIES;
use clearance_mesh::triangle::closest_on_triangle;
use clearance_mesh::{ArmShapes, Bracelet, MeshScene, ToolShape};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

const MESHES: &[u8] = include_bytes!("data/gen3_meshes.bin");

struct Config {
    q1: [f64; 7],
    q2: [f64; 7],
    base: BasePose,
}

fn uniform(rng: &mut ChaCha8Rng) -> Config {
    let mut q = || -> [f64; 7] {
        std::array::from_fn(|j| {
            let l = JOINT_LIMITS[j].unwrap_or(PI);
            rng.gen_range(-l..l)
        })
    };
    let (q1, q2) = (q(), q());
    let base = BasePose::from_xyz_yaw(
        rng.gen_range(0.4..1.2),
        rng.gen_range(-0.4..0.4),
        rng.gen_range(-0.05..0.05),
        rng.gen_range(-PI..PI),
    );
    Config { q1, q2, base }
}

fn frames(c: &Config) -> (BodyFrames, BodyFrames) {
    (
        dh_frames(&c.q1, &Isometry3::identity()),
        dh_frames(&c.q2, &c.base.to_isometry()),
    )
}

#[test]
fn culling_by_capsule_bounds_finds_the_minimum_of_all_pairs() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let tool = Some(ToolShape {
        length: 0.2,
        radius: 0.005,
    });
    let scenes = [
        MeshScene::default(),
        MeshScene {
            arms: [
                ArmShapes::new(Bracelet::NoVision, tool),
                ArmShapes::new(Bracelet::Vision, None),
            ],
        },
    ];
    let mut overlapping = 0;
    for i in 0..3000 {
        let scene = &scenes[i % 2];
        let c = uniform(&mut rng);
        let (fa, fb) = frames(&c);
        let fast = scene.clearance_in_frames(&fa, &fb);
        let all = scene.clearance_all_pairs(&fa, &fb);
        assert!(
            (fast.distance - all.distance).abs() < 1e-12,
            "configuration {i}: culled {} vs all pairs {}",
            fast.distance,
            all.distance
        );
        assert_eq!(
            fast,
            scene
                .clearance(&c.q1, &c.q2, &c.base)
                .with_queries(fast.exact_queries)
        );
        if fast.distance > 0.0 {
            let gap = (fast.witness_b - fast.witness_a).norm();
            // The distance is GJK's lower bound, the witnesses its simplex: micrometres apart.
            assert!(
                gap >= fast.distance - 1e-12 && gap - fast.distance < 1e-5,
                "witnesses {gap} apart, distance {}",
                fast.distance
            );
        } else {
            overlapping += 1;
        }
    }
    assert!(
        overlapping > 10,
        "the uniform protocol overlaps sometimes ({overlapping})"
    );
}

/// The meshes of the fixture, vertices carried into the DH body frames.
struct BodyMesh {
    body: usize,
    name: String,
    vertices: Vec<Point3<f64>>,
    triangles: Vec<[u32; 3]>,
}

fn body_meshes(bracelet: Bracelet) -> Vec<BodyMesh> {
    let wanted = match bracelet {
        Bracelet::NoVision => "bracelet_no_vision_link",
        Bracelet::Vision => "bracelet_with_vision_link",
    };
    let to_dh = urdf_to_dh();
    decode_meshes(MESHES)
        .unwrap()
        .into_iter()
        .filter_map(|r| {
            let body = MESH_BODIES.iter().find(|(n, _)| *n == r.name)?.1;
            if body == 7 && r.name != wanted {
                return None;
            }
            Some(BodyMesh {
                body,
                vertices: r.mesh.points().iter().map(|p| to_dh[body] * p).collect(),
                triangles: r.mesh.triangles,
                name: r.name,
            })
        })
        .collect()
}

#[derive(Clone, Copy)]
struct Aabb {
    lo: Vector3<f64>,
    hi: Vector3<f64>,
}

impl Aabb {
    fn of(points: impl IntoIterator<Item = Point3<f64>>) -> Aabb {
        let mut b = Aabb {
            lo: Vector3::repeat(f64::INFINITY),
            hi: Vector3::repeat(f64::NEG_INFINITY),
        };
        for p in points {
            b.lo = b.lo.inf(&p.coords);
            b.hi = b.hi.sup(&p.coords);
        }
        b
    }
    fn distance(&self, o: &Aabb) -> f64 {
        let gap = (o.lo - self.hi)
            .sup(&(self.lo - o.hi))
            .sup(&Vector3::zeros());
        gap.norm()
    }
}

/// Distance between two triangles that do not intersect: the least of the six vertex-triangle
/// and nine edge-edge distances.
fn triangle_distance(a: &[Point3<f64>; 3], b: &[Point3<f64>; 3]) -> f64 {
    let mut d = f64::INFINITY;
    for p in a {
        d = d.min((closest_on_triangle(p, &b[0], &b[1], &b[2]) - p).norm());
    }
    for p in b {
        d = d.min((closest_on_triangle(p, &a[0], &a[1], &a[2]) - p).norm());
    }
    for i in 0..3 {
        for j in 0..3 {
            d = d.min(closest_points(&a[i], &a[(i + 1) % 3], &b[j], &b[(j + 1) % 3]).distance);
        }
    }
    d
}

/// Exact distance between two placed meshes below `limit` (or `limit`): triangles are filtered
/// by boxes that shrink around each other, then every remaining pair is measured.
fn mesh_distance(a: &[[Point3<f64>; 3]], b: &[[Point3<f64>; 3]], mut limit: f64) -> f64 {
    let boxes = |t: &[[Point3<f64>; 3]]| t.iter().map(|t| Aabb::of(*t)).collect::<Vec<_>>();
    let (ba, bb) = (boxes(a), boxes(b));
    let near = |boxes: &[Aabb], other: &Aabb, limit: f64| -> Vec<usize> {
        (0..boxes.len())
            .filter(|&i| boxes[i].distance(other) < limit)
            .collect()
    };
    let union = |boxes: &[Aabb], keep: &[usize]| Aabb {
        lo: keep
            .iter()
            .fold(Vector3::repeat(f64::INFINITY), |m, &i| m.inf(&boxes[i].lo)),
        hi: keep
            .iter()
            .fold(Vector3::repeat(f64::NEG_INFINITY), |m, &i| {
                m.sup(&boxes[i].hi)
            }),
    };
    let all_b = union(&bb, &(0..bb.len()).collect::<Vec<_>>());
    let mut ka = near(&ba, &all_b, limit);
    let mut kb = near(&bb, &union(&ba, &ka), limit);
    for _ in 0..2 {
        if ka.is_empty() || kb.is_empty() {
            return limit;
        }
        ka = near(&ba, &union(&bb, &kb), limit);
        kb = near(&bb, &union(&ba, &ka), limit);
    }
    for &i in &ka {
        for &j in &kb {
            if ba[i].distance(&bb[j]) < limit {
                limit = limit.min(triangle_distance(&a[i], &b[j]));
            }
        }
    }
    limit
}

fn placed(mesh: &BodyMesh, frame: &Isometry3<f64>) -> Vec<[Point3<f64>; 3]> {
    let v: Vec<Point3<f64>> = mesh.vertices.iter().map(|p| frame * p).collect();
    mesh.triangles
        .iter()
        .map(|t| t.map(|i| v[i as usize]))
        .collect()
}

#[test]
fn hull_distance_never_exceeds_the_mesh_distance() {
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let mut gaps: Vec<Vec<f64>> = vec![Vec::new(); BODIES];
    let mut checked = 0;
    for (round, bracelet) in [Bracelet::Vision, Bracelet::NoVision]
        .into_iter()
        .enumerate()
    {
        let scene = MeshScene::from_scene(&Default::default(), [bracelet; 2]);
        let meshes = body_meshes(bracelet);
        let mut n = 0;
        while n < 1000 {
            let c = uniform(&mut rng);
            let (fa, fb) = frames(&c);
            let hull = scene.clearance_in_frames(&fa, &fb);
            // Near misses only: far apart, the brute force proves little and costs much.
            if !(0.0..0.08).contains(&hull.distance) {
                continue;
            }
            n += 1;
            let pa: Vec<_> = meshes.iter().map(|m| placed(m, &fa[m.body])).collect();
            let pb: Vec<_> = meshes.iter().map(|m| placed(m, &fb[m.body])).collect();
            // An upper bound to start from: the mesh vertices nearest the hull's witnesses.
            let nearest = |tris: &[[Point3<f64>; 3]], w: &Point3<f64>| {
                tris.iter()
                    .flatten()
                    .min_by(|x, y| (*x - w).norm().total_cmp(&(*y - w).norm()))
                    .copied()
                    .unwrap()
            };
            let ia = meshes
                .iter()
                .position(|m| m.body == hull.body_a as usize)
                .unwrap();
            let ib = meshes
                .iter()
                .position(|m| m.body == hull.body_b as usize)
                .unwrap();
            let mut best =
                (nearest(&pa[ia], &hull.witness_a) - nearest(&pb[ib], &hull.witness_b)).norm();
            let mut best_pair = (ia, ib);
            let boxes_a: Vec<Aabb> = pa
                .iter()
                .map(|t| Aabb::of(t.iter().flatten().copied()))
                .collect();
            let boxes_b: Vec<Aabb> = pb
                .iter()
                .map(|t| Aabb::of(t.iter().flatten().copied()))
                .collect();
            for i in 0..pa.len() {
                for j in 0..pb.len() {
                    if boxes_a[i].distance(&boxes_b[j]) >= best {
                        continue;
                    }
                    let d = mesh_distance(&pa[i], &pb[j], best);
                    if d < best {
                        best = d;
                        best_pair = (i, j);
                    }
                }
            }
            assert!(
                hull.distance <= best + 1e-9,
                "round {round}: hull distance {} exceeds the mesh distance {best} ({} - {})",
                hull.distance,
                meshes[best_pair.0].name,
                meshes[best_pair.1].name
            );
            let gap = best - hull.distance;
            gaps[meshes[best_pair.0].body].push(gap);
            gaps[meshes[best_pair.1].body].push(gap);
            checked += 1;
        }
    }
    eprintln!("mesh distance minus hull distance, {checked} near-miss configurations, by body in the closest mesh pair:");
    eprintln!("| body | cases | mean mm | p95 mm | max mm |");
    for (body, g) in gaps.iter_mut().enumerate() {
        if g.is_empty() {
            continue;
        }
        g.sort_by(f64::total_cmp);
        let mean = g.iter().sum::<f64>() / g.len() as f64;
        eprintln!(
            "| {body} | {} | {:.2} | {:.2} | {:.2} |",
            g.len(),
            mean * 1e3,
            g[g.len() * 95 / 100] * 1e3,
            g[g.len() - 1] * 1e3
        );
    }
}

#[test]
fn parallel_touching_and_overlapping_arms() {
    let scene = MeshScene::default();
    // Parallel: both arms upright side by side; moving robot 2 away along x adds exactly that
    // much clearance, since the closest faces are parallel and face each other along x.
    let q = [0.0; 7];
    let at = |x: f64| scene.clearance(&q, &q, &BasePose::from_xyz_yaw(x, 0.0, 0.0, 0.0));
    let (d1, d2) = (at(0.5).distance, at(0.53).distance);
    assert!(d1 > 0.2 && d1 < 0.45, "{d1}");
    assert!((d2 - d1 - 0.03).abs() < 1e-5, "{d1} then {d2}");

    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let mut cases = 0;
    while cases < 200 {
        let c = uniform(&mut rng);
        let m = scene.clearance(&c.q1, &c.q2, &c.base);
        if !(0.01..0.3).contains(&m.distance) {
            continue;
        }
        cases += 1;
        // Touching: robot 2 moved towards robot 1 along the witness direction by the clearance.
        let n = (m.witness_b - m.witness_a) / m.distance;
        let shift = |by: f64| {
            let mut base = c.base;
            for k in 0..3 {
                base.position[k] -= n[k] * by;
            }
            scene.clearance(&c.q1, &c.q2, &base)
        };
        let touch = shift(m.distance);
        // The witnesses carry GJK's tolerance into the direction: tens of micrometres. Where
        // the shift leaves the parts just overlapping and EPA cannot resolve the contact, the
        // clearance is GJK's lower bound (never overstated): a fraction of a millimetre.
        assert!(
            touch.distance < 5e-5 && touch.distance > -2.5e-4,
            "touching: {}",
            touch.distance
        );
        // Overlapping by 10 mm: a penetration, negative, no deeper than the shift (to EPA's
        // relative tolerance: a depth is reported up to 3 % too deep, never too shallow).
        let over = shift(m.distance + 0.01);
        let deepest = (0.01 + 5e-5) / (1.0 - clearance_mesh::epa::RELATIVE_TOLERANCE);
        assert!(
            over.distance < -1e-6 && over.distance >= -deepest,
            "overlapping by 10 mm: {}",
            over.distance
        );
    }
}

#[test]
fn bounded_epa_is_conservative_and_within_tolerance_of_parrys() {
    use clearance_mesh::epa::RELATIVE_TOLERANCE;
    use clearance_mesh::gjk::with_parry_epa;
    let scene = MeshScene::default();
    let mut rng = ChaCha8Rng::seed_from_u64(29);
    let (mut overlapping, mut worst) = (0, 0.0f64);
    for _ in 0..4000 {
        let c = uniform(&mut rng);
        let (fa, fb) = frames(&c);
        let ours = scene.clearance_in_frames(&fa, &fb);
        let parry = with_parry_epa(|| scene.clearance_in_frames(&fa, &fb));
        if parry.distance >= 0.0 && ours.distance >= 0.0 {
            // Separated: GJK alone, the same code either way.
            assert_eq!(ours.distance, parry.distance);
            continue;
        }
        overlapping += 1;
        // parry reports the closest face of its polytope (a lower bound of the depth); ours
        // is the smallest support value (an upper bound): never the shallower of the two.
        assert!(
            ours.distance <= parry.distance + 1e-9,
            "ours {} vs parry {}",
            ours.distance,
            parry.distance
        );
        // Deeper by at most the relative tolerance (3 %), beyond parry's own shortfall.
        let allowed = RELATIVE_TOLERANCE / (1.0 - RELATIVE_TOLERANCE) * -ours.distance;
        worst = worst.max(parry.distance - ours.distance - allowed);
    }
    eprintln!(
        "{overlapping} overlapping configurations, largest depth difference beyond 3 % {:.2} um",
        worst * 1e6
    );
    assert!(
        overlapping > 50,
        "the uniform protocol overlaps: {overlapping}"
    );
    assert!(
        worst < 2e-4,
        "bounded EPA within 3 % and 0.2 mm of parry's: {worst}"
    );
}
