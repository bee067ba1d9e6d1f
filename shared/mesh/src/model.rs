//! The arm's shapes: per body the convex hull of its Kinova mesh in the DH body frame (embedded
//! data), the bracelet of either kind, the instrument of the tool option, and per part an
//! enclosing capsule that bounds its distance from below.

use crate::data::decode_hulls;
use crate::frames::{dh_frames, BODIES};
use crate::hull::Hull;
use clearance_geometry::closest_points;
use clearance_kinematics::{Scene, JOINTS};
use nalgebra::{Isometry3, Matrix3, Point3, SymmetricEigen, Vector3};
use parry3d_f64::shape::Capsule;
use std::sync::OnceLock;

/// The meshes and the body each belongs to (0 = base, k = the link joint k moves); both
/// bracelets are body 7, one of them per arm.
pub const MESH_BODIES: &[(&str, usize)] = &[
    ("base_link", 0),
    ("shoulder_link", 1),
    ("half_arm_1_link", 2),
    ("half_arm_2_link", 3),
    ("forearm_link", 4),
    ("spherical_wrist_1_link", 5),
    ("spherical_wrist_2_link", 6),
    ("bracelet_no_vision_link", 7),
    ("bracelet_with_vision_link", 7),
];

/// Body number of the instrument, the tool option's segment along the flange z axis.
pub const TOOL_BODY: usize = BODIES;

/// Hull vertices per mesh in the DH body frames, derived from Kinova's meshes by
/// `clearance-mesh-derive` (BSD-3, notice in data/LICENSE-kinova).
const HULL_DATA: &[u8] = include_bytes!("../data/gen3_hulls.bin");

/// Which bracelet an arm carries: the vision module adds a camera housing (82 mm from the
/// flange axis instead of 39 mm).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Bracelet {
    NoVision,
    /// The conservative default: the larger shape.
    #[default]
    Vision,
}

/// A capsule in a body frame: the segment `a`-`b` inflated by `radius`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoundCapsule {
    pub a: Point3<f64>,
    pub b: Point3<f64>,
    pub radius: f64,
}

impl BoundCapsule {
    pub fn volume(&self) -> f64 {
        let r = self.radius;
        std::f64::consts::PI * r * r * ((self.b - self.a).norm() + 4.0 / 3.0 * r)
    }

    /// How far `p` lies outside the capsule (negative inside).
    pub fn excess(&self, p: &Point3<f64>) -> f64 {
        closest_points(&self.a, &self.b, p, p).distance - self.radius
    }
}

/// One convex part of a mesh (a mesh is one hull, or two where one hull would be too loose)
/// and its enclosing capsule, in its DH body frame.
#[derive(Clone, Debug)]
pub struct BodyHull {
    /// The mesh it comes from.
    pub mesh: &'static str,
    pub body: usize,
    pub hull: Hull,
    pub bound: BoundCapsule,
}

/// All embedded convex parts, decoded once, in [`MESH_BODIES`] order.
pub fn gen3_hulls() -> &'static [BodyHull] {
    static HULLS: OnceLock<Vec<BodyHull>> = OnceLock::new();
    HULLS.get_or_init(|| {
        let records = decode_hulls(HULL_DATA).expect("the embedded hull data is well formed");
        records
            .iter()
            .map(|r| {
                let (mesh, body) = *MESH_BODIES
                    .iter()
                    .find(|(m, _)| r.name.split('/').next() == Some(m))
                    .expect("every hull record names a Gen3 mesh");
                let hull = Hull::new(&r.name, &r.points).expect("embedded hulls are solid");
                let bound = fit_capsule(hull.points(), &dh_segment_lines(body));
                BodyHull {
                    mesh,
                    body,
                    hull,
                    bound,
                }
            })
            .collect()
    })
}

/// The DH model's segments rigid in body `k`'s frame, in that frame: segment `k` (ending at the
/// frame's origin) and segment `k + 1` (starting there). Segment `i` runs from the origin of
/// frame `i - 1` to that of frame `i` (gen3.md's p_{i-1} to p_i), along joint `i`'s axis.
pub fn dh_segments_in_body(k: usize) -> Vec<(usize, Point3<f64>, Point3<f64>)> {
    let frames = dh_frames(&[0.0; JOINTS], &Isometry3::identity());
    let local = |p: Vector3<f64>| frames[k].inverse_transform_point(&Point3::from(p));
    let origin = |i: usize| frames[i].translation.vector;
    let mut out = Vec::new();
    if k >= 1 {
        out.push((k, local(origin(k - 1)), local(origin(k))));
    }
    if k < JOINTS {
        out.push((k + 1, local(origin(k)), local(origin(k + 1))));
    }
    out
}

fn dh_segment_lines(k: usize) -> Vec<(Point3<f64>, Vector3<f64>)> {
    dh_segments_in_body(k)
        .into_iter()
        .filter_map(|(_, a, b)| (b - a).try_normalize(1e-9).map(|u| (a, u)))
        .collect()
}

/// The smallest of several enclosing capsules of `points`: for each candidate axis (the principal
/// axes and the frame axes through the centroid, and `lines`) the radius is the largest distance
/// from the axis and the segment the shortest that keeps every point within that radius.
pub fn fit_capsule(points: &[Point3<f64>], lines: &[(Point3<f64>, Vector3<f64>)]) -> BoundCapsule {
    let n = points.len() as f64;
    let centroid = Point3::from(points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n);
    let mut covariance = Matrix3::zeros();
    for p in points {
        let d = p - centroid;
        covariance += d * d.transpose();
    }
    let eigen = SymmetricEigen::new(covariance);
    let mut candidates: Vec<(Point3<f64>, Vector3<f64>)> = (0..3)
        .map(|i| (centroid, eigen.eigenvectors.column(i).into_owned()))
        .chain([Vector3::x(), Vector3::y(), Vector3::z()].map(|u| (centroid, u)))
        .collect();
    candidates.extend_from_slice(lines);
    candidates
        .into_iter()
        .map(|(origin, u)| capsule_along(points, origin, u.normalize()))
        .min_by(|a, b| a.volume().total_cmp(&b.volume()))
        .expect("candidates")
}

fn capsule_along(points: &[Point3<f64>], origin: Point3<f64>, u: Vector3<f64>) -> BoundCapsule {
    let split = |p: &Point3<f64>| {
        let d = p - origin;
        let t = d.dot(&u);
        (t, (d - u * t).norm())
    };
    // A hair of margin so that rounding never leaves a vertex outside.
    let radius = points.iter().map(|p| split(p).1).fold(0.0, f64::max) + 1e-9;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in points {
        let (t, perp) = split(p);
        let w = (radius * radius - perp * perp).max(0.0).sqrt();
        lo = lo.min(t + w);
        hi = hi.max(t - w);
    }
    if lo > hi {
        let mid = 0.5 * (lo + hi);
        (lo, hi) = (mid, mid);
    }
    BoundCapsule {
        a: origin + u * lo,
        b: origin + u * hi,
        radius,
    }
}

/// The convex shape of one part of an arm.
#[derive(Clone, Copy, Debug)]
pub enum PartShape {
    Hull(&'static Hull),
    /// The instrument: a capsule along the flange z axis.
    Tool(Capsule),
}

/// A convex part of a body.
#[derive(Clone, Copy, Debug)]
pub struct Part {
    pub shape: PartShape,
    pub bound: BoundCapsule,
}

/// A body of an arm: its convex parts and a capsule enclosing them all, rigid in DH frame
/// [`BodyShape::frame`] (the tool in the flange frame, body 7's).
#[derive(Clone, Debug)]
pub struct BodyShape {
    /// 0 = base .. 7 = bracelet, 8 = tool.
    pub body: u8,
    pub bound: BoundCapsule,
    pub parts: Vec<Part>,
}

impl BodyShape {
    pub fn frame(&self) -> usize {
        (self.body as usize).min(BODIES - 1)
    }
}

/// An instrument: `length` metres from the flange origin along the flange z axis, `radius`
/// metres thick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToolShape {
    pub length: f64,
    pub radius: f64,
}

/// The bodies of one arm.
#[derive(Clone, Debug)]
pub struct ArmShapes {
    pub bracelet: Bracelet,
    pub tool: Option<ToolShape>,
    pub bodies: Vec<BodyShape>,
}

impl ArmShapes {
    pub fn new(bracelet: Bracelet, tool: Option<ToolShape>) -> Self {
        let wanted = match bracelet {
            Bracelet::NoVision => "bracelet_no_vision_link",
            Bracelet::Vision => "bracelet_with_vision_link",
        };
        let mut bodies: Vec<BodyShape> = (0..BODIES)
            .map(|body| {
                let hulls: Vec<&BodyHull> = gen3_hulls()
                    .iter()
                    .filter(|h| h.body == body && (body != 7 || h.mesh == wanted))
                    .collect();
                let all: Vec<Point3<f64>> = hulls
                    .iter()
                    .flat_map(|h| h.hull.points().iter().copied())
                    .collect();
                BodyShape {
                    body: body as u8,
                    bound: fit_capsule(&all, &dh_segment_lines(body)),
                    parts: hulls
                        .iter()
                        .map(|h| Part {
                            shape: PartShape::Hull(&h.hull),
                            bound: h.bound,
                        })
                        .collect(),
                }
            })
            .collect();
        if let Some(tool) = tool {
            let (a, b) = (Point3::origin(), Point3::new(0.0, 0.0, tool.length));
            let bound = BoundCapsule {
                a,
                b,
                radius: tool.radius,
            };
            bodies.push(BodyShape {
                body: TOOL_BODY as u8,
                bound,
                parts: vec![Part {
                    shape: PartShape::Tool(Capsule::new(a, b, tool.radius)),
                    bound,
                }],
            });
        }
        ArmShapes {
            bracelet,
            tool,
            bodies,
        }
    }
}

/// Both arms' shapes.
#[derive(Clone, Debug)]
pub struct MeshScene {
    pub arms: [ArmShapes; 2],
}

impl MeshScene {
    /// The arms of a kinematic scene (its instruments, with the capsule radius of the tool link)
    /// with the given bracelets.
    pub fn from_scene(scene: &Scene, bracelets: [Bracelet; 2]) -> Self {
        let arm = |i: usize| {
            let tool = scene.tools[i].map(|t| ToolShape {
                length: t.length,
                radius: scene.radii[i].0[7],
            });
            ArmShapes::new(bracelets[i], tool)
        };
        MeshScene {
            arms: [arm(0), arm(1)],
        }
    }
}

impl Default for MeshScene {
    /// No instruments, vision bracelets.
    fn default() -> Self {
        MeshScene::from_scene(&Scene::default(), [Bracelet::Vision; 2])
    }
}
