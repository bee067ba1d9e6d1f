//! The derived 3D scene: a `foxglove.SceneUpdate` (the well-known Foxglove schema, JSON
//! encoding) with every arm from ArmGeometry (two to four, entities `arm1`..`arm4`) and the
//! closest pairs from Clearance, so that Foxglove's 3D panel shows the arms next to the plots.
//! With three or more arms every pair's witness line and distance is drawn too (the closest
//! pair red, the others grey), each labelled with its arms.
//!
//! With the link meshes (the default of the recorder: [`SceneBuilder::with_meshes`]) each arm is
//! its convex parts as triangle lists (clearance_mesh::display, the shapes the mesh clearance
//! uses, simplified to [`SCENE_DIRECTIONS`] support points a part), each placed by its body's DH
//! pose: the vertices are in the body frame, the same in every message, so the lz4 chunks
//! compress them away. An instrument, and every link of a geometry without finite joint angles,
//! is a capsule: Foxglove has no capsule primitive, so a cylinder along the link plus a sphere
//! of the same radius at each joint. Frame: robot 1's base (`robot1_base`).

use clearance_geometry::LinkRadii;
use clearance_mesh::{ArmDisplay, Bracelet};
use clearance_messages::{ArmGeometry, Clearance};
use nalgebra::Isometry3;
use serde_json::{json, Value};

pub const SCHEMA_NAME: &str = "foxglove.SceneUpdate";
pub const FRAME: &str = "robot1_base";

/// Support directions of the drawn shape of each convex part (as the view's Foxglove scene).
pub const SCENE_DIRECTIONS: usize = 32;

/// The link meshes of one arm, their vertices and indices as JSON once.
pub struct SceneMeshes {
    display: ArmDisplay,
    /// Per part: its "points" and "indices" values.
    parts: Vec<(Value, Value)>,
}

impl SceneMeshes {
    pub fn new(bracelet: Bracelet) -> Self {
        let display = ArmDisplay::new(bracelet, SCENE_DIRECTIONS);
        let parts = display
            .parts
            .iter()
            .map(|p| {
                let points: Vec<Value> = p.vertices_mm().map(|v| point(&v)).collect();
                let indices: Vec<u32> = p.indices().collect();
                (Value::from(points), json!(indices))
            })
            .collect();
        SceneMeshes { display, parts }
    }
}

/// Decimates the scene to `rate_hz` and builds it from the latest geometry of the same seq.
pub struct SceneBuilder {
    radii: LinkRadii,
    meshes: Option<SceneMeshes>,
    period_ns: u64,
    last_emit_ns: Option<u64>,
    geometry: Option<ArmGeometry>,
}

impl SceneBuilder {
    pub fn new(radii: LinkRadii, rate_hz: f64) -> Self {
        let period_ns = if rate_hz > 0.0 {
            (1e9 / rate_hz) as u64
        } else {
            u64::MAX
        };
        SceneBuilder {
            radii,
            meshes: None,
            period_ns,
            last_emit_ns: None,
            geometry: None,
        }
    }

    /// Draw the arms as their link meshes with `bracelet` (the distance stage's).
    pub fn with_meshes(mut self, bracelet: Bracelet) -> Self {
        self.meshes = Some(SceneMeshes::new(bracelet));
        self
    }

    pub fn on_geometry(&mut self, g: &ArmGeometry) {
        self.geometry = Some(*g);
    }

    /// The scene for this Clearance when one is due (and the geometry of its seq is known):
    /// its log time and JSON.
    pub fn on_clearance(&mut self, c: &Clearance, out: &mut Vec<u8>) -> Option<u64> {
        if self.period_ns == u64::MAX {
            return None;
        }
        let t = c.stamps.distance_ns;
        let g = self.geometry.filter(|g| g.seq == c.seq)?;
        if let Some(last) = self.last_emit_ns {
            if t < last + self.period_ns && t >= last {
                return None;
            }
        }
        self.last_emit_ns = Some(t);
        out.clear();
        let scene = scene(&g, c, &self.radii, self.meshes.as_ref());
        serde_json::to_writer(&mut *out, &scene).expect("JSON value");
        Some(t)
    }
}

fn time(t_ns: u64) -> Value {
    json!({"sec": t_ns / 1_000_000_000, "nsec": t_ns % 1_000_000_000})
}

fn point(p: &[f64; 3]) -> Value {
    json!({"x": p[0], "y": p[1], "z": p[2]})
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

const IDENTITY: [f64; 4] = [0.0, 0.0, 0.0, 1.0];

fn pose(p: &[f64; 3], q: [f64; 4]) -> Value {
    json!({"position": point(p), "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}})
}

/// The rotation taking +z onto the unit vector `d` (a cylinder's axis is z), as x, y, z, w.
fn z_to(d: [f64; 3]) -> [f64; 4] {
    // Half-way quaternion: (cross(z, d), 1 + dot(z, d)), normalised.
    let w = 1.0 + d[2];
    if w < 1e-9 {
        return [1.0, 0.0, 0.0, 0.0]; // d = -z: half a turn about x
    }
    let (x, y, z) = (-d[1], d[0], 0.0);
    let n = (x * x + y * y + z * z + w * w).sqrt();
    [x / n, y / n, z / n, w / n]
}

/// A capsule (a cylinder along `a`-`b`, a sphere at each end) into the primitive lists.
fn push_capsule(
    a: &[f64; 3],
    b: &[f64; 3],
    r: f64,
    c: &Value,
    cylinders: &mut Vec<Value>,
    spheres: &mut Vec<Value>,
) {
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let mid = [
        (a[0] + b[0]) / 2.0,
        (a[1] + b[1]) / 2.0,
        (a[2] + b[2]) / 2.0,
    ];
    let size = json!({"x": 2.0 * r, "y": 2.0 * r, "z": 2.0 * r});
    spheres.push(json!({"pose": pose(a, IDENTITY), "size": size, "color": c}));
    spheres.push(json!({"pose": pose(b, IDENTITY), "size": size, "color": c}));
    if len > 1e-9 {
        let dir = [d[0] / len, d[1] / len, d[2] / len];
        cylinders.push(json!({
            "pose": pose(&mid, z_to(dir)),
            "size": {"x": 2.0 * r, "y": 2.0 * r, "z": len},
            "bottom_scale": 1.0, "top_scale": 1.0, "color": c,
        }));
    }
}

fn isometry_pose(p: &Isometry3<f64>) -> Value {
    let t = p.translation.vector;
    let q = p.rotation;
    pose(&[t.x, t.y, t.z], [q.i, q.j, q.k, q.w])
}

/// One arm: its link meshes placed at `placed` (joint angles and base), an instrument (link 8)
/// as a capsule; without them every link as a capsule.
fn arm_entity(
    g: &ArmGeometry,
    arm: usize,
    radii: &LinkRadii,
    placed: Option<(&SceneMeshes, &[f64; 7], Isometry3<f64>)>,
    t_ns: u64,
) -> Value {
    // Arms 1 and 2 as with two arms; 3 and 4 apart from both and from the closest pair's red.
    let c = match arm {
        0 => color(0.20, 0.45, 0.90, 0.6),
        1 => color(0.20, 0.75, 0.35, 0.6),
        2 => color(0.95, 0.60, 0.20, 0.6),
        _ => color(0.70, 0.40, 0.95, 0.6),
    };
    let mut triangles = Vec::new();
    if let Some((meshes, q, base)) = placed {
        for ((_, body_pose), (points, indices)) in meshes.display.posed(q, &base).zip(&meshes.parts)
        {
            triangles.push(json!({
                "pose": isometry_pose(&body_pose), "points": points, "color": c,
                "colors": [], "indices": indices,
            }));
        }
    }
    let mut cylinders = Vec::new();
    let mut spheres = Vec::new();
    for (i, w) in g.chain(arm).windows(2).enumerate() {
        // Link i + 1 runs from point i to point i + 1; link 8 is the instrument.
        if placed.is_some() && i + 1 < 8 {
            continue;
        }
        let r = radii.0.get(i).copied().unwrap_or(0.0);
        push_capsule(&w[0], &w[1], r, &c, &mut cylinders, &mut spheres);
    }
    json!({
        "timestamp": time(t_ns), "frame_id": FRAME, "id": format!("arm{}", arm + 1),
        "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": false,
        "metadata": [{"key": "seq", "value": g.seq.to_string()}],
        "arrows": [], "cubes": [], "spheres": spheres, "cylinders": cylinders,
        "lines": [], "triangles": triangles, "texts": [], "models": [],
    })
}

/// A line between two witness points, the colour `c`.
fn witness_line(w: &[[f64; 3]; 2], c: &Value) -> Value {
    json!({
        "type": 0, "pose": pose(&[0.0; 3], IDENTITY), "thickness": 4.0,
        "scale_invariant": true, "points": [point(&w[0]), point(&w[1])],
        "color": c, "colors": [], "indices": [],
    })
}

/// The axis closest pair (red) with its distances as text, and the mesh closest pair (magenta)
/// when the distance stage computes it.
fn closest_entity(c: &Clearance, t_ns: u64) -> Value {
    let p = &c.axis;
    let finite = |w: &[[f64; 3]; 2]| w.iter().flatten().all(|v| v.is_finite());
    let ok = c.is_valid() && finite(&p.witness);
    let (mut lines, mut texts) = (Vec::new(), Vec::new());
    if ok {
        let [a, b] = &p.witness;
        let mid = [
            (a[0] + b[0]) / 2.0,
            (a[1] + b[1]) / 2.0,
            (a[2] + b[2]) / 2.0,
        ];
        let red = color(0.95, 0.15, 0.10, 1.0);
        lines.push(witness_line(&p.witness, &red));
        let mesh = c.mesh().filter(|m| finite(&m.witness));
        let many = c.pair_count > 1;
        let mut text = format!(
            "axis {:.3} m (links {} / {}), surface {:.3} m",
            p.distance_m, p.link[0], p.link[1], c.surface.distance_m
        );
        if many {
            text = format!("arms {}-{} {text}", p.arms[0], p.arms[1]);
        }
        if let Some(m) = mesh {
            lines.push(witness_line(&m.witness, &color(0.90, 0.10, 0.90, 1.0)));
            text += &format!(
                ", mesh {:.3} m (bodies {} / {})",
                m.distance_m, m.link[0], m.link[1]
            );
        }
        texts.push(json!({
            "pose": pose(&mid, IDENTITY), "billboard": true, "font_size": 14.0,
            "scale_invariant": true, "color": red, "text": text,
        }));
        // Three or more arms: every other pair's witness line and distance, grey.
        if many {
            let grey = color(0.75, 0.75, 0.75, 0.8);
            for q in c.pairs().iter().filter(|q| q.axis.arms != p.arms) {
                let a = &q.axis;
                if !(a.distance_m.is_finite() && finite(&a.witness)) {
                    continue;
                }
                lines.push(witness_line(&a.witness, &grey));
                let [u, v] = &a.witness;
                let mid = [
                    (u[0] + v[0]) / 2.0,
                    (u[1] + v[1]) / 2.0,
                    (u[2] + v[2]) / 2.0,
                ];
                texts.push(json!({
                    "pose": pose(&mid, IDENTITY), "billboard": true, "font_size": 12.0,
                    "scale_invariant": true, "color": grey,
                    "text": format!(
                        "arms {}-{} axis {:.3} m (links {} / {})",
                        a.arms[0], a.arms[1], a.distance_m, a.link[0], a.link[1]
                    ),
                }));
            }
        }
    }
    json!({
        "timestamp": time(t_ns), "frame_id": FRAME, "id": "closest_pair",
        "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": false,
        "metadata": [{"key": "seq", "value": c.seq.to_string()}],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
        "lines": lines, "triangles": [], "texts": texts, "models": [],
    })
}

/// The SceneUpdate for one sample: the arms as their link meshes when `meshes` is given and the
/// geometry's joint angles and base are finite, else as capsules.
pub fn scene(
    g: &ArmGeometry,
    c: &Clearance,
    radii: &LinkRadii,
    meshes: Option<&SceneMeshes>,
) -> Value {
    let t = c.stamps.distance_ns;
    let entities = if g.is_valid() {
        // The link meshes are two arms' only (the mesh clearance is refused for more).
        let configuration = meshes
            .filter(|_| g.arms() == 2)
            .zip(clearance_mesh::pipeline::mesh_configuration(g));
        let placed = |arm: usize| {
            configuration.as_ref().map(|(m, (q, base2))| {
                let base = if arm == 0 {
                    Isometry3::identity()
                } else {
                    base2.to_isometry()
                };
                (*m, &q[arm.min(1)], base)
            })
        };
        let mut entities: Vec<Value> = (0..g.arms())
            .map(|arm| arm_entity(g, arm, radii, placed(arm), t))
            .collect();
        entities.push(closest_entity(c, t));
        entities
    } else {
        vec![closest_entity(c, t)]
    };
    json!({"deletions": [], "entities": entities})
}

/// The JSON Schema registered for the scene channel: Foxglove recognises the channel by the schema
/// name `foxglove.SceneUpdate`; this text describes the subset of its fields written here.
pub fn schema() -> String {
    let num = json!({"type": "number"});
    let vec3 = json!({"type": "object", "properties": {"x": num, "y": num, "z": num}});
    let quat = json!({"type": "object", "properties": {"x": num, "y": num, "z": num, "w": num}});
    let pose = json!({"type": "object", "properties": {"position": vec3, "orientation": quat}});
    let color = json!({"type": "object", "properties": {"r": num, "g": num, "b": num, "a": num}});
    let time = json!({"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}});
    let prim = |extra: Value| {
        let mut p = json!({"pose": pose, "color": color});
        for (k, v) in extra.as_object().unwrap() {
            p[k] = v.clone();
        }
        json!({"type": "array", "items": {"type": "object", "properties": p}})
    };
    let entity = json!({
        "type": "object",
        "properties": {
            "timestamp": time, "frame_id": {"type": "string"}, "id": {"type": "string"},
            "lifetime": time, "frame_locked": {"type": "boolean"},
            "metadata": {"type": "array", "items": {"type": "object", "properties": {"key": {"type": "string"}, "value": {"type": "string"}}}},
            "spheres": prim(json!({"size": vec3})),
            "cylinders": prim(json!({"size": vec3, "bottom_scale": num, "top_scale": num})),
            "lines": prim(json!({"type": {"type": "integer"}, "thickness": num, "scale_invariant": {"type": "boolean"}, "points": {"type": "array", "items": vec3}})),
            "texts": prim(json!({"billboard": {"type": "boolean"}, "font_size": num, "scale_invariant": {"type": "boolean"}, "text": {"type": "string"}})),
            "triangles": prim(json!({"points": {"type": "array", "items": vec3}, "indices": {"type": "array", "items": {"type": "integer"}}})),
        }
    });
    json!({
        "title": SCHEMA_NAME,
        "description": "An update to the entities displayed in a 3D scene",
        "type": "object",
        "properties": {"deletions": {"type": "array"}, "entities": {"type": "array", "items": entity}},
    })
    .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn z_maps_onto_the_direction() {
        for d in [
            [1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [0.6, 0.0, 0.8],
        ] {
            let [x, y, z, w] = z_to(d);
            // Rotate (0, 0, 1) by q: the third column of the rotation matrix.
            let r = [
                2.0 * (x * z + w * y),
                2.0 * (y * z - w * x),
                1.0 - 2.0 * (x * x + y * y),
            ];
            for i in 0..3 {
                assert!((r[i] - d[i]).abs() < 1e-12, "{d:?} -> {r:?}");
            }
        }
    }
}
