//! The Foxglove live endpoint (the official `foxglove` SDK's WebSocket server): every arm (two
//! to four; entities `arm1`..`arm4`) in a `SceneUpdate`, two arms as their link meshes
//! (triangle lists, an instrument as a capsule), more as capsules; the closest pairs as lines
//! (with three or more arms every pair's line and distance, the closest red, the others grey),
//! the frames as `FrameTransforms`, and the distances, alert, health and latency as JSON
//! messages Foxglove plots.
//!
//! Frames: `robot1_base` (robot 1's base, the frame every point of the pipeline is in; its
//! parent `world` is the same frame), `robotK_base` (arm K's base pose in robot 1's frame, as
//! the acquire stage measured it: ArmGeometry's `bases`), `robotK_flange` (from ArmGeometry),
//! for every arm K the geometry carries.
//!
//! Logging is non-blocking: the SDK queues per client and drops the oldest messages of a slow
//! client; with no client connected a log call only checks that there is no sink.

use std::sync::Arc;

use foxglove::schemas::{
    line_primitive, Color, CylinderPrimitive, FrameTransform, FrameTransforms, LinePrimitive,
    Point3, Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, TextPrimitive,
    TriangleListPrimitive, Vector3,
};
use foxglove::{Channel, ChannelBuilder, Context, RawChannel, Schema};
use serde_json::json;

use crate::model::Frame;
use clearance_mesh::{ArmDisplay, Bracelet, DisplayPart};
use clearance_messages::{ArmGeometry, RigidTransform};

pub const TOPIC_ARMS: &str = "/clearance/arms";
pub const TOPIC_CLOSEST: &str = "/clearance/closest_pair";
pub const TOPIC_TF: &str = "/tf";
pub const TOPIC_DISTANCES: &str = "/clearance/distances";
pub const TOPIC_ALERT: &str = "/clearance/alert";
pub const TOPIC_HEALTH: &str = "/clearance/health";
pub const TOPIC_LATENCY: &str = "/clearance/latency";

/// Per arm, as on the operator page (blue, orange, teal, violet).
const ARM_COLOURS: [Color; 4] = [
    Color {
        r: 0.25,
        g: 0.55,
        b: 0.95,
        a: 0.85,
    },
    Color {
        r: 0.95,
        g: 0.6,
        b: 0.2,
        a: 0.85,
    },
    Color {
        r: 0.18,
        g: 0.77,
        b: 0.66,
        a: 0.85,
    },
    Color {
        r: 0.78,
        g: 0.49,
        b: 1.0,
        a: 0.85,
    },
];
/// The other pairs' lines and distances (three or more arms).
const OTHER_PAIR: Color = Color {
    r: 0.75,
    g: 0.75,
    b: 0.75,
    a: 0.8,
};
const CLOSEST: Color = Color {
    r: 0.95,
    g: 0.1,
    b: 0.1,
    a: 1.0,
};
/// The alarm text in the scene by priority (IEC 60601-1-8's colours: high red, medium yellow);
/// the marks and words carry the priority without colour too.
const HIGH: Color = CLOSEST;
const MEDIUM: Color = Color {
    r: 0.95,
    g: 0.8,
    b: 0.1,
    a: 1.0,
};
const NO_ALARM: Color = Color {
    r: 0.85,
    g: 0.85,
    b: 0.85,
    a: 1.0,
};
/// Where the alarm text floats: above robot 1's base, clear of the arms (m).
const ALARM_TEXT_AT: [f64; 3] = [0.0, 0.0, 1.4];
const MESH_CLOSEST: Color = Color {
    r: 0.9,
    g: 0.1,
    b: 0.9,
    a: 1.0,
};

pub struct FoxgloveOut {
    /// The link meshes drawn in the arms' scene.
    meshes: ArmDisplay,
    /// When the arms' scene was last logged (the frame's t_ms).
    arms_logged_ms: std::cell::Cell<Option<f64>>,
    arms: Channel<SceneUpdate>,
    closest: Channel<SceneUpdate>,
    tf: Channel<FrameTransforms>,
    distances: Arc<RawChannel>,
    alert: Arc<RawChannel>,
    health: Arc<RawChannel>,
    latency: Arc<RawChannel>,
}

fn json_channel(
    ctx: &Arc<Context>,
    topic: &str,
    name: &str,
    schema: serde_json::Value,
) -> anyhow::Result<Arc<RawChannel>> {
    Ok(ChannelBuilder::new(topic)
        .context(ctx)
        .message_encoding("json")
        .schema(Schema::new(
            name,
            "jsonschema",
            serde_json::to_vec(&schema)?,
        ))
        .build_raw()?)
}

fn number_or_null() -> serde_json::Value {
    json!({"type": ["number", "null"]})
}

impl FoxgloveOut {
    /// The channels in `ctx`; the arms drawn with `bracelet` (the distance stage's).
    pub fn new(ctx: &Arc<Context>, bracelet: Bracelet) -> anyhow::Result<Self> {
        let n = number_or_null;
        Ok(FoxgloveOut {
            meshes: ArmDisplay::new(bracelet, SCENE_DIRECTIONS),
            arms_logged_ms: std::cell::Cell::new(None),
            arms: ChannelBuilder::new(TOPIC_ARMS).context(ctx).build(),
            closest: ChannelBuilder::new(TOPIC_CLOSEST).context(ctx).build(),
            tf: ChannelBuilder::new(TOPIC_TF).context(ctx).build(),
            distances: json_channel(
                ctx,
                TOPIC_DISTANCES,
                "clearance.Distances",
                json!({"type": "object", "properties": {
                    "axis_m": n(), "surface_m": n(), "neural_m": n(), "warn_m": {"type": "number"},
                    "link_r1": {"type": "integer"}, "link_r2": {"type": "integer"}}}),
            )?,
            alert: json_channel(
                ctx,
                TOPIC_ALERT,
                "clearance.Alert",
                json!({"type": "object", "properties": {
                    "state": {"type": "string"}, "level": {"type": "integer"},
                    "priority": {"type": "string", "enum": ["none", "medium", "high"]},
                    "marks": {"type": "string"},
                    "live": {"type": "boolean"}, "seq": {"type": "integer"},
                    "reasons": {"type": "array", "items": {"type": "string"}}}}),
            )?,
            health: json_channel(
                ctx,
                TOPIC_HEALTH,
                "clearance.Health",
                json!({"type": "object", "properties": {
                    "live": {"type": "boolean"}, "unhealthy": {"type": "integer"},
                    "stages": {"type": "array", "items": {"type": "object"}}}}),
            )?,
            latency: json_channel(
                ctx,
                TOPIC_LATENCY,
                "clearance.Latency",
                json!({"type": "object", "additionalProperties": n()}),
            )?,
        })
    }

    /// Log one display frame (and the geometry it shows) to every connected client.
    pub fn log(&self, frame: &Frame, geometry: Option<&ArmGeometry>, radii: &[f64]) {
        if let Some(g) = geometry {
            let due = self
                .arms_logged_ms
                .get()
                .is_none_or(|t| frame.t_ms - t >= ARMS_PERIOD_MS - 1.0 || frame.t_ms < t);
            if due && self.arms.has_sinks() {
                self.arms
                    .log(&arms_scene(g, frame, radii, Some(&self.meshes)));
                self.arms_logged_ms.set(Some(frame.t_ms));
            }
            if self.tf.has_sinks() {
                self.tf.log(&transforms(g));
            }
        }
        if self.closest.has_sinks() {
            self.closest.log(&closest_scene(frame));
        }
        let level = match frame.state {
            "SAFE" => 0,
            "WARNING" => 1,
            "FAULT" => 2,
            _ => 3,
        };
        let pair = frame.axis_pair.as_ref().map(|p| p.links);
        let messages = [
            (
                &self.distances,
                json!({"axis_m": frame.axis_m, "surface_m": frame.surface_m,
                       "neural_m": frame.neural_m, "warn_m": frame.warn_m,
                       "link_r1": pair.map(|l| l[0]), "link_r2": pair.map(|l| l[1])}),
            ),
            (
                &self.alert,
                json!({"state": frame.state, "level": level, "priority": frame.priority,
                       "marks": frame.marks, "live": frame.live,
                       "seq": frame.seq, "reasons": frame.reasons}),
            ),
            (
                &self.health,
                json!({"live": frame.health_live,
                       "unhealthy": frame.health.iter().filter(|s| !s.healthy).count(),
                       "stages": frame.health}),
            ),
            (
                &self.latency,
                serde_json::Value::Object(
                    frame
                        .latency_us
                        .iter()
                        .map(|(k, v)| (format!("{k}_us"), json!(v.map(|v| v[0]))))
                        .collect(),
                ),
            ),
        ];
        for (channel, value) in messages {
            if channel.has_sinks() {
                if let Ok(bytes) = serde_json::to_vec(&value) {
                    channel.log(&bytes);
                }
            }
        }
    }
}

fn v3(p: &[f64; 3]) -> Vector3 {
    Vector3 {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn p3(p: &[f64; 3]) -> Point3 {
    Point3 {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

const IDENTITY: Quaternion = Quaternion {
    x: 0.0,
    y: 0.0,
    z: 0.0,
    w: 1.0,
};

/// The rotation that takes +z onto the unit vector `d`.
fn z_onto(d: [f64; 3]) -> Quaternion {
    let w = 1.0 + d[2];
    if w < 1e-9 {
        return Quaternion {
            x: 1.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
    }
    let (x, y) = (-d[1], d[0]);
    let n = (x * x + y * y + w * w).sqrt();
    Quaternion {
        x: x / n,
        y: y / n,
        z: 0.0,
        w: w / n,
    }
}

/// The quaternion of a rotation given by its columns (the frame's axes).
fn quaternion(t: &RigidTransform) -> Quaternion {
    let [x, y, z] = t.axes;
    // m[row][col] with columns x, y, z.
    let m = [[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]];
    let trace = m[0][0] + m[1][1] + m[2][2];
    let q = if trace > 0.0 {
        let s = (trace + 1.0).sqrt() * 2.0;
        [
            (m[2][1] - m[1][2]) / s,
            (m[0][2] - m[2][0]) / s,
            (m[1][0] - m[0][1]) / s,
            0.25 * s,
        ]
    } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
        let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
        [
            0.25 * s,
            (m[0][1] + m[1][0]) / s,
            (m[0][2] + m[2][0]) / s,
            (m[2][1] - m[1][2]) / s,
        ]
    } else if m[1][1] > m[2][2] {
        let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
        [
            (m[0][1] + m[1][0]) / s,
            0.25 * s,
            (m[1][2] + m[2][1]) / s,
            (m[0][2] - m[2][0]) / s,
        ]
    } else {
        let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
        [
            (m[0][2] + m[2][0]) / s,
            (m[1][2] + m[2][1]) / s,
            0.25 * s,
            (m[1][0] - m[0][1]) / s,
        ]
    };
    Quaternion {
        x: q[0],
        y: q[1],
        z: q[2],
        w: q[3],
    }
}

fn sphere(at: &[f64; 3], radius: f64, color: Color) -> SpherePrimitive {
    SpherePrimitive {
        pose: Some(Pose {
            position: Some(v3(at)),
            orientation: Some(IDENTITY),
        }),
        size: Some(Vector3 {
            x: 2.0 * radius,
            y: 2.0 * radius,
            z: 2.0 * radius,
        }),
        color: Some(color),
    }
}

/// Support directions of the drawn shape of each convex part in the Foxglove scene (about 30
/// vertices and 55 triangles a part: docs/view.md has the message size).
pub const SCENE_DIRECTIONS: usize = 32;
/// The arms' scene is logged at most this often (ms): 30 Hz, as the recorder's scene.
pub const ARMS_PERIOD_MS: f64 = 1000.0 / 30.0;

/// A capsule (a cylinder along `a`-`b` and a sphere at each end) into `entity`.
fn push_capsule(entity: &mut SceneEntity, a: &[f64; 3], b: &[f64; 3], r: f64, color: Color) {
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if len > 1e-9 {
        let mid = [
            (a[0] + b[0]) / 2.0,
            (a[1] + b[1]) / 2.0,
            (a[2] + b[2]) / 2.0,
        ];
        entity.cylinders.push(CylinderPrimitive {
            pose: Some(Pose {
                position: Some(v3(&mid)),
                orientation: Some(z_onto([d[0] / len, d[1] / len, d[2] / len])),
            }),
            size: Some(Vector3 {
                x: 2.0 * r,
                y: 2.0 * r,
                z: len,
            }),
            bottom_scale: 1.0,
            top_scale: 1.0,
            color: Some(color),
        });
    }
    entity.spheres.push(sphere(a, r, color));
    entity.spheres.push(sphere(b, r, color));
}

/// A convex part as a triangle list: its vertices in its body frame (millimetre-rounded, the
/// same in every message), placed by the body's pose.
fn triangles(
    part: &DisplayPart,
    pose: &nalgebra::Isometry3<f64>,
    color: Color,
) -> TriangleListPrimitive {
    let t = pose.translation.vector;
    let q = pose.rotation;
    TriangleListPrimitive {
        pose: Some(Pose {
            position: Some(Vector3 {
                x: t.x,
                y: t.y,
                z: t.z,
            }),
            orientation: Some(Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            }),
        }),
        points: part.vertices_mm().map(|v| p3(&v)).collect(),
        color: Some(color),
        colors: Vec::new(),
        indices: part.indices().collect(),
    }
}

/// Every arm: with two arms, `meshes` (and finite joint angles and base) every convex part of the link
/// meshes as a triangle list, an instrument as a capsule; else every link as a capsule. The
/// closest bodies (the mesh pair when the distance stage computes it, else the axis pair's
/// links) in red.
pub fn arms_scene(
    g: &ArmGeometry,
    frame: &Frame,
    radii: &[f64],
    meshes: Option<&ArmDisplay>,
) -> SceneUpdate {
    let closest = frame.mesh_pair.as_ref().or(frame.axis_pair.as_ref());
    let colour = |arm: usize, link: usize| {
        let hot = closest.is_some_and(|p| {
            (0..2).any(|k| p.arms[k] as usize == arm + 1 && p.links[k] as usize == link)
        });
        if hot {
            CLOSEST
        } else {
            ARM_COLOURS[arm % ARM_COLOURS.len()]
        }
    };
    // The link meshes are two arms' only (the mesh clearance is refused for more).
    let placed = meshes
        .filter(|_| g.arms() == 2)
        .zip(clearance_mesh::pipeline::mesh_configuration(g));
    let entities = (0..g.arms())
        .map(|arm| {
            let mut entity = SceneEntity {
                frame_id: "robot1_base".into(),
                id: format!("arm{}", arm + 1),
                ..SceneEntity::default()
            };
            if let Some((display, (q, base2))) = &placed {
                let base = if arm == 0 {
                    nalgebra::Isometry3::identity()
                } else {
                    base2.to_isometry()
                };
                for (part, pose) in display.posed(&q[arm.min(1)], &base) {
                    let c = colour(arm, part.body as usize);
                    entity.triangles.push(triangles(part, &pose, c));
                }
            }
            for (i, seg) in g.chain(arm).windows(2).enumerate() {
                // Link i + 1 runs from point i to point i + 1; link 8 is the instrument.
                let link = i + 1;
                if placed.is_some() && link < 8 {
                    continue;
                }
                let r = radii.get(i).copied().unwrap_or(0.05).max(0.002);
                push_capsule(&mut entity, &seg[0], &seg[1], r, colour(arm, link));
            }
            entity
        })
        .collect();
    SceneUpdate {
        entities,
        ..SceneUpdate::default()
    }
}

/// The closest pairs as lines between their witness points, with a sphere on each: the axis
/// pair in red, the mesh pair (when the distance stage computes it) in magenta; with three or
/// more arms every other pair's line in grey, and every pair's arms and distance as text.
pub fn closest_scene(frame: &Frame) -> SceneUpdate {
    let mut entity = SceneEntity {
        frame_id: "robot1_base".into(),
        id: "closest_pair".into(),
        ..SceneEntity::default()
    };
    if frame.arm_count > 2 {
        for row in &frame.pairs {
            let Some(d) = row.axis_m else { continue };
            if !row.witness.iter().flatten().all(|v| v.is_finite()) {
                continue;
            }
            let color = if row.closest { CLOSEST } else { OTHER_PAIR };
            if !row.closest {
                entity.lines.push(LinePrimitive {
                    r#type: line_primitive::Type::LineList as i32,
                    pose: Some(Pose {
                        position: Some(Vector3::default()),
                        orientation: Some(IDENTITY),
                    }),
                    thickness: 2.0,
                    scale_invariant: true,
                    points: row.witness.iter().map(p3).collect(),
                    color: Some(color),
                    ..LinePrimitive::default()
                });
            }
            let [a, b] = row.witness;
            let mid = [
                (a[0] + b[0]) / 2.0,
                (a[1] + b[1]) / 2.0,
                (a[2] + b[2]) / 2.0,
            ];
            let mark = if row.below { " !" } else { "" };
            entity.texts.push(TextPrimitive {
                pose: Some(Pose {
                    position: Some(v3(&mid)),
                    orientation: Some(IDENTITY),
                }),
                billboard: true,
                font_size: 14.0,
                scale_invariant: true,
                color: Some(color),
                text: format!(
                    "arms {}-{} {d:.3} m (links {} / {}){mark}",
                    row.arms[0], row.arms[1], row.links[0], row.links[1]
                ),
            });
        }
    }
    for (pair, color) in [
        (&frame.axis_pair, CLOSEST),
        (&frame.mesh_pair, MESH_CLOSEST),
    ] {
        let Some(p) = pair else { continue };
        entity.lines.push(LinePrimitive {
            r#type: line_primitive::Type::LineList as i32,
            pose: Some(Pose {
                position: Some(Vector3::default()),
                orientation: Some(IDENTITY),
            }),
            thickness: 4.0,
            scale_invariant: true,
            points: p.witness.iter().map(p3).collect(),
            color: Some(color),
            ..LinePrimitive::default()
        });
        for w in &p.witness {
            entity.spheres.push(sphere(w, 0.015, color));
        }
    }
    SceneUpdate {
        entities: vec![entity, alarm_text(frame)],
        ..SceneUpdate::default()
    }
}

/// The decision and its alarm priority as text in the scene ("!!! FAULT (high priority)"), so
/// that a 3D panel alone shows the alarm: coloured by priority, marked and worded for when
/// colour is not seen.
fn alarm_text(frame: &Frame) -> SceneEntity {
    let color = match frame.priority {
        "high" => HIGH,
        "medium" => MEDIUM,
        _ => NO_ALARM,
    };
    let text = if frame.marks.is_empty() {
        format!("{} ({})", frame.state, frame.priority_words)
    } else {
        format!("{} {} ({})", frame.marks, frame.state, frame.priority_words)
    };
    SceneEntity {
        frame_id: "robot1_base".into(),
        id: "alarm".into(),
        texts: vec![TextPrimitive {
            pose: Some(Pose {
                position: Some(v3(&ALARM_TEXT_AT)),
                orientation: Some(IDENTITY),
            }),
            billboard: true,
            font_size: 24.0,
            scale_invariant: true,
            color: Some(color),
            text,
        }],
        ..SceneEntity::default()
    }
}

pub fn transforms(g: &ArmGeometry) -> FrameTransforms {
    let tf = |parent: &str, child: &str, t: Vector3, r: Quaternion| FrameTransform {
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: Some(t),
        rotation: Some(r),
        ..FrameTransform::default()
    };
    let mut transforms = vec![tf("world", "robot1_base", Vector3::default(), IDENTITY)];
    // Bases first, then flanges (the two-arm order of before: robot2_base, robot1_flange, ...).
    for arm in 1..g.arms() {
        transforms.push(tf(
            "robot1_base",
            &format!("robot{}_base", arm + 1),
            v3(&g.bases[arm].position),
            quaternion(&g.bases[arm]),
        ));
    }
    for arm in 0..g.arms() {
        transforms.push(tf(
            "robot1_base",
            &format!("robot{}_flange", arm + 1),
            v3(&g.flange[arm].position),
            quaternion(&g.flange[arm]),
        ));
    }
    FrameTransforms { transforms }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rotate(q: &Quaternion, v: [f64; 3]) -> [f64; 3] {
        // v' = v + 2w (u x v) + 2 u x (u x v)
        let u = [q.x, q.y, q.z];
        let cross = |a: [f64; 3], b: [f64; 3]| {
            [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ]
        };
        let t = cross(u, v);
        let t2 = cross(u, t);
        [0, 1, 2].map(|i| v[i] + 2.0 * q.w * t[i] + 2.0 * t2[i])
    }

    /// The geometry fk publishes for joint angles `q` (both arms) and robot 2's base, with
    /// instruments of `tool` metres when given (a ninth point along the flange z axis).
    fn geometry(
        q: [f64; 14],
        base2: clearance_kinematics::BasePose,
        tool: Option<f64>,
    ) -> ArmGeometry {
        use clearance_messages::geometry::VALID;
        let mut g = ArmGeometry::invalid(1, 1, Default::default(), 0);
        g.flags = VALID;
        g.joints[..14].copy_from_slice(&q);
        g.bases[1] = RigidTransform::from(base2);
        let bases = [clearance_kinematics::BasePose::IDENTITY, base2];
        for arm in 0..2 {
            let qa: [f64; 7] = std::array::from_fn(|j| q[7 * arm + j]);
            let pose = clearance_kinematics::forward(&qa, &bases[arm]);
            for (dst, p) in g.points[arm].iter_mut().zip(&pose.points) {
                *dst = [p.x, p.y, p.z];
            }
            g.point_count[arm] = 8;
            if let Some(l) = tool {
                let tip = pose.flange * nalgebra::Point3::new(0.0, 0.0, l);
                g.points[arm][8] = [tip.x, tip.y, tip.z];
                g.point_count[arm] = 9;
            }
        }
        g
    }

    fn frame_of(g: &ArmGeometry) -> Frame {
        let mut m = crate::model::Model::new(clearance_geometry::LinkRadii::GEN3, 0.2, 300, 0);
        m.on_geometry(g);
        m.frame(1_000_000)
    }

    #[test]
    fn the_arms_are_drawn_as_their_meshes_and_decode_back() {
        use prost::Message as _;
        let q: [f64; 14] = std::array::from_fn(|j| 0.4 - 0.09 * j as f64);
        let base2 = clearance_kinematics::BasePose::from_xyz_yaw(1.0, 0.1, 0.0, 2.9);
        let g = geometry(q, base2, None);
        let frame = frame_of(&g);
        let meshes = ArmDisplay::new(Bracelet::Vision, SCENE_DIRECTIONS);
        let scene = arms_scene(
            &g,
            &frame,
            &clearance_geometry::LinkRadii::GEN3.0,
            Some(&meshes),
        );
        let mut bytes = Vec::new();
        foxglove::Encode::encode(&scene, &mut bytes).unwrap();
        let back = SceneUpdate::decode(bytes.as_slice()).unwrap();
        assert_eq!(back, scene);
        // The size of one message (docs/view.md): at the view's 50 Hz about 1 MB/s.
        println!("arms scene with meshes: {} bytes", bytes.len());
        assert!(bytes.len() < 64 * 1024, "{} bytes", bytes.len());
        assert_eq!(back.entities.len(), 2);
        let bases = [nalgebra::Isometry3::identity(), base2.to_isometry()];
        for (arm, e) in back.entities.iter().enumerate() {
            assert_eq!(e.frame_id, "robot1_base");
            // Vision bracelets: 13 convex parts an arm, no capsule without an instrument.
            assert_eq!(e.triangles.len(), 13, "{}", e.id);
            assert!(e.cylinders.is_empty() && e.spheres.is_empty());
            let qa: [f64; 7] = std::array::from_fn(|j| q[7 * arm + j]);
            for (t, (part, pose)) in e.triangles.iter().zip(meshes.posed(&qa, &bases[arm])) {
                assert_eq!(t.points.len(), part.vertices.len());
                assert_eq!(t.indices.len(), 3 * part.triangles.len());
                assert!(t.indices.iter().all(|&i| (i as usize) < t.points.len()));
                // The vertices in the world are the part's at the DH pose, to the millimetre.
                let p = t.pose.as_ref().unwrap();
                let (tr, ro) = (p.position.unwrap(), p.orientation.unwrap());
                let placed = nalgebra::Isometry3::from_parts(
                    nalgebra::Translation3::new(tr.x, tr.y, tr.z),
                    nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                        ro.w, ro.x, ro.y, ro.z,
                    )),
                );
                for (v, want) in t.points.iter().zip(&part.vertices) {
                    let got = placed * nalgebra::Point3::new(v.x, v.y, v.z);
                    assert!(
                        (got - pose * want).norm() < 1e-3,
                        "arm {arm} body {}",
                        part.body
                    );
                }
            }
        }
    }

    #[test]
    fn an_instrument_stays_a_capsule_and_bad_joints_fall_back_to_capsules() {
        let q: [f64; 14] = std::array::from_fn(|j| 0.2 + 0.05 * j as f64);
        let base2 = clearance_kinematics::BasePose::from_xyz_yaw(1.1, 0.0, 0.0, 3.1);
        let meshes = ArmDisplay::new(Bracelet::NoVision, SCENE_DIRECTIONS);
        let radii = clearance_geometry::LinkRadii::GEN3.0;
        let g = geometry(q, base2, Some(0.12));
        let scene = arms_scene(&g, &frame_of(&g), &radii, Some(&meshes));
        for e in &scene.entities {
            assert_eq!(e.triangles.len(), 12, "no-vision bracelets: 12 parts");
            assert_eq!(
                (e.cylinders.len(), e.spheres.len()),
                (1, 2),
                "the instrument"
            );
        }
        let mut bad = g;
        bad.joints[3] = f64::NAN;
        let scene = arms_scene(&bad, &frame_of(&bad), &radii, Some(&meshes));
        for e in &scene.entities {
            assert!(e.triangles.is_empty());
            // Every link a capsule (link 6 has no length: its spheres only).
            assert_eq!((e.cylinders.len(), e.spheres.len()), (7, 16));
        }
    }

    /// The alarm floats in the scene as text, coloured, marked and worded by its priority.
    #[test]
    fn the_scene_says_the_alarm_with_its_priority() {
        let text = |frame: &Frame| {
            let scene = closest_scene(frame);
            let alarm = scene.entities.iter().find(|e| e.id == "alarm").unwrap();
            let t = &alarm.texts[0];
            (t.text.clone(), t.color.unwrap())
        };
        let mut f = frame_of(&geometry(
            [0.0; 14],
            clearance_kinematics::BasePose::IDENTITY,
            None,
        ));
        f.state = "WARNING";
        (f.priority, f.priority_words, f.marks) = ("medium", "medium priority", "!!");
        assert_eq!(text(&f), ("!! WARNING (medium priority)".into(), MEDIUM));
        f.state = "FAULT";
        (f.priority, f.priority_words, f.marks) = ("high", "high priority", "!!!");
        assert_eq!(text(&f), ("!!! FAULT (high priority)".into(), HIGH));
        f.state = "SAFE";
        (f.priority, f.priority_words, f.marks) = ("none", "no alarm", "");
        assert_eq!(text(&f), ("SAFE (no alarm)".into(), NO_ALARM));
    }

    #[test]
    fn z_goes_onto_the_link_direction() {
        for d in [
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [1.0, 0.0, 0.0],
            [0.6, -0.8, 0.0],
            [0.48, 0.6, 0.64],
        ] {
            let r = rotate(&z_onto(d), [0.0, 0.0, 1.0]);
            for i in 0..3 {
                assert!((r[i] - d[i]).abs() < 1e-9, "{d:?} -> {r:?}");
            }
        }
    }

    #[test]
    fn robot2_base_is_published_with_its_measured_pose() {
        // Robot 2 facing robot 1: 1.2 m along x, turned 180 degrees about z.
        let mut g = ArmGeometry::invalid(1, 1, Default::default(), 0);
        g.bases[1] = RigidTransform {
            position: [1.2, 0.0, 0.0],
            axes: [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]],
        };
        let tfs = transforms(&g);
        let base2 = tfs
            .transforms
            .iter()
            .find(|t| t.child_frame_id == "robot2_base")
            .expect("robot2_base in /tf");
        assert_eq!(base2.parent_frame_id, "robot1_base");
        let t = base2.translation.as_ref().unwrap();
        assert_eq!((t.x, t.y, t.z), (1.2, 0.0, 0.0));
        let r = rotate(base2.rotation.as_ref().unwrap(), [1.0, 0.0, 0.0]);
        assert!(
            (r[0] + 1.0).abs() < 1e-9,
            "robot 2's x axis points back: {r:?}"
        );
    }

    /// Three arms: an entity per arm (capsules, the mesh model set aside), the closest pair's
    /// links red on both its arms, every pair labelled, a base and flange frame per arm.
    #[test]
    fn three_arms_are_three_entities_and_every_pair_is_labelled() {
        use clearance_messages::{Clearance, ClosestPair, PairClearance};
        let mut g = geometry([0.0; 14], clearance_kinematics::BasePose::IDENTITY, None);
        g.arm_count = 3;
        let base3 = clearance_kinematics::BasePose::from_xyz_yaw(1.2, 1.2, 0.0, -1.57);
        let pose = clearance_kinematics::forward(&[0.0; 7], &base3);
        for (dst, p) in g.points[2].iter_mut().zip(&pose.points) {
            *dst = [p.x, p.y, p.z];
        }
        g.point_count[2] = 8;
        g.bases[2] = RigidTransform::from(base3);
        g.flange[2].position = [1.0, 2.0, 3.0];
        let mut m = crate::model::Model::new(clearance_geometry::LinkRadii::GEN3, 0.2, 300, 0);
        m.on_geometry(&g);
        let mut c = Clearance::invalid(1, 0, Default::default(), 0);
        c.flags = clearance_messages::geometry::VALID;
        c.pair_count = 3;
        for (k, (arms, d)) in [([1, 2], 0.9), ([1, 3], 0.7), ([2, 3], 0.1)]
            .into_iter()
            .enumerate()
        {
            let mut p = PairClearance::NONE;
            p.axis = ClosestPair {
                distance_m: d,
                witness: [[0.0, 0.0, k as f64], [d, 0.0, k as f64]],
                link: [7, 6],
                arms,
                _pad: [0; 4],
            };
            p.surface = p.axis;
            c.pairs[k] = p;
        }
        c.axis = c.pairs[2].axis;
        c.surface = c.pairs[2].surface;
        m.on_clearance(&c);
        let f = m.frame(1_000_000);
        let meshes = ArmDisplay::new(Bracelet::Vision, 8);
        let scene = arms_scene(&g, &f, &[0.05; 8], Some(&meshes));
        let ids: Vec<&str> = scene.entities.iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, ["arm1", "arm2", "arm3"]);
        for (arm, e) in scene.entities.iter().enumerate() {
            assert!(e.triangles.is_empty(), "three arms: capsules");
            // Two spheres a link (a cylinder too where the link has a length).
            assert_eq!(e.spheres.len(), 14, "arm {arm}");
            // Arms 2 and 3 closest at links 7 and 6.
            let red: Vec<usize> = e
                .spheres
                .chunks(2)
                .enumerate()
                .filter(|(_, c)| c[0].color == Some(CLOSEST))
                .map(|(i, _)| i + 1)
                .collect();
            let want: &[usize] = match arm {
                0 => &[],
                1 => &[7],
                _ => &[6],
            };
            assert_eq!(red, want, "arm {}", arm + 1);
            assert!(e
                .cylinders
                .iter()
                .all(|c| c.color == Some(CLOSEST) || c.color == Some(ARM_COLOURS[arm])));
        }
        let closest = closest_scene(&f);
        let texts: Vec<&str> = closest.entities[0]
            .texts
            .iter()
            .map(|t| t.text.as_str())
            .collect();
        assert_eq!(
            texts,
            [
                "arms 1-2 0.900 m (links 7 / 6)",
                "arms 1-3 0.700 m (links 7 / 6)",
                "arms 2-3 0.100 m (links 7 / 6) !"
            ]
        );
        // The closest pair's line red, the two others grey.
        let colours: Vec<Color> = closest.entities[0]
            .lines
            .iter()
            .map(|l| l.color.unwrap())
            .collect();
        assert_eq!(colours, [OTHER_PAIR, OTHER_PAIR, CLOSEST]);
        let tfs = transforms(&g);
        let names: Vec<&str> = tfs
            .transforms
            .iter()
            .map(|t| t.child_frame_id.as_str())
            .collect();
        assert_eq!(
            names,
            [
                "robot1_base",
                "robot2_base",
                "robot3_base",
                "robot1_flange",
                "robot2_flange",
                "robot3_flange"
            ]
        );
        let t = tfs.transforms[2].translation.as_ref().unwrap();
        assert_eq!((t.x, t.y), (1.2, 1.2));
        // Two arms: the frames of before, in their order.
        g.arm_count = 2;
        let names: Vec<String> = transforms(&g)
            .transforms
            .into_iter()
            .map(|t| t.child_frame_id)
            .collect();
        assert_eq!(
            names,
            [
                "robot1_base",
                "robot2_base",
                "robot1_flange",
                "robot2_flange"
            ]
        );
    }

    #[test]
    fn rotation_matrices_become_their_quaternions() {
        // 90 degrees about z: x -> y, y -> -x.
        let t = RigidTransform {
            position: [0.0; 3],
            axes: [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
        };
        let q = quaternion(&t);
        let r = rotate(&q, [1.0, 0.0, 0.0]);
        assert!((r[1] - 1.0).abs() < 1e-9 && r[0].abs() < 1e-9, "{r:?}");
        let flip = RigidTransform {
            position: [0.0; 3],
            axes: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
        };
        let r = rotate(&quaternion(&flip), [0.0, 1.0, 0.0]);
        assert!((r[1] + 1.0).abs() < 1e-9, "{r:?}");
    }
}
