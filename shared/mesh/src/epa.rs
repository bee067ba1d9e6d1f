//! The penetration depth of two overlapping convex shapes by the Expanding Polytope Algorithm,
//! with a tolerance of its own, a conservative result and an early exit.
//!
//! Derived from parry3d-f64 0.25.3, `src/query/epa/epa3.rs` (Copyright 2020 Sébastien Crozet,
//! Apache License 2.0, the licence of this workspace too). Changed here:
//! - parry stops when the polytope's lower bound and the support's upper bound of the depth are
//!   within 100 machine epsilons; on the finely tessellated round hulls of the Gen3 links that
//!   takes its full 100 iterations (tens of microseconds). This one stops when they are within
//!   [`TOLERANCE`] (absolute, metres) or [`RELATIVE_TOLERANCE`] of the depth, whichever is
//!   larger, which takes a few to a few dozen iterations;
//! - it reports the *upper* bound of the depth (the smallest support value found), so the signed
//!   distance it gives, minus that depth, never overstates a clearance;
//! - it stops as soon as that upper bound shows the pair cannot be closer than a given limit
//!   (the best distance of the other pairs): [`Epa::Beyond`];
//! - a GJK simplex that ends as a triangle through the origin (touching or shallow contact)
//!   starts a bipyramid with the support points on both sides of its plane, where parry starts
//!   from the flat triangle and usually stops at once without a depth;
//! - its buffers are kept between calls (no allocation once they have grown).

use nalgebra::{Isometry3, Point3, Unit, Vector3};
use parry3d_f64::query::gjk::{self, CSOPoint, VoronoiSimplex};
use parry3d_f64::shape::SupportMap;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Absolute accuracy of a penetration depth, metres: the accuracy of shallow contacts.
pub const TOLERANCE: f64 = 1e-5;
/// Relative accuracy of a deeper penetration: the depth reported is at most about this share of
/// it too deep (never too shallow). Overlapping hulls are arms in collision; their depth to 3 %
/// (1 mm at the uniform protocol's median depth of 34 mm) is as fine as the hulls' own fit to
/// the meshes, and narrowing deep penetrations to 10 um set the p99 cost of that protocol
/// (docs/geometry.md, Cost).
pub const RELATIVE_TOLERANCE: f64 = 0.03;
const MAX_ITERATIONS: usize = 100;

/// What one query found, points in the first shape's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Epa {
    /// The depth (an upper bound, within [`TOLERANCE`] or [`RELATIVE_TOLERANCE`] of the true
    /// one when it converged) and the witness points of the face that gave it.
    Depth(f64, Point3<f64>, Point3<f64>),
    /// The depth is at most the limit: the pair is no closer than it.
    Beyond,
    /// The polytope degenerated (touching or numerically flat contact): no depth.
    Failed,
}

#[derive(Copy, Clone, PartialEq)]
struct FaceId {
    id: usize,
    neg_dist: f64,
}

impl FaceId {
    fn new(id: usize, neg_dist: f64) -> Option<Self> {
        (neg_dist <= gjk::eps_tol()).then_some(FaceId { id, neg_dist })
    }
}

impl Eq for FaceId {}

impl PartialOrd for FaceId {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for FaceId {
    fn cmp(&self, other: &Self) -> Ordering {
        self.neg_dist
            .partial_cmp(&other.neg_dist)
            .unwrap_or(Ordering::Equal)
    }
}

/// The barycentric weights (unnormalised) of the origin's projection onto the plane through
/// `a`, `b`, `c` with unit normal `n`.
fn weights(n: &Vector3<f64>, [a, b, c]: [Vector3<f64>; 3]) -> [f64; 3] {
    [b.cross(&c), c.cross(&a), a.cross(&b)].map(|v| n.dot(&v))
}

#[derive(Clone, Debug)]
struct Face {
    pts: [usize; 3],
    adj: [usize; 3],
    normal: Unit<Vector3<f64>>,
    deleted: bool,
}

impl Face {
    /// The face through `pts` (counter-clockwise seen from outside) and whether the origin
    /// projects onto it (then it may be the closest face and goes on the heap).
    ///
    /// parry projects the origin with its general point-triangle query; here the barycentric
    /// coordinates of the projection are the triple products n . (b x c), n . (c x a) and
    /// n . (a x b) (projecting along n leaves them unchanged): a few multiplications a new
    /// face, in the loop's hottest path.
    fn new(vertices: &[CSOPoint], pts: [usize; 3], adj: [usize; 3]) -> (Self, bool) {
        let [a, b, c] = pts.map(|i| vertices[i].point.coords);
        // A degenerate face gets a zero normal: it is never seen as a closest face and is
        // skipped by the silhouette (as in parry).
        let Some(normal) = Unit::try_new((b - a).cross(&(c - a)), f64::EPSILON) else {
            let face = Face {
                pts,
                adj,
                normal: Unit::new_unchecked(Vector3::zeros()),
                deleted: false,
            };
            return (face, false);
        };
        let w = weights(&normal, [a, b, c]);
        let sum = w[0] + w[1] + w[2];
        // On an edge counts as inside (rounding must not drop the closest face).
        let slack = -1e-12 * sum.abs();
        let inside = sum > 0.0 && w.iter().all(|&wi| wi >= slack);
        let face = Face {
            pts,
            adj,
            normal,
            deleted: false,
        };
        (face, inside)
    }

    /// The witness points: the projection of the origin onto this face, on each shape.
    fn closest_points(&self, vertices: &[CSOPoint]) -> (Point3<f64>, Point3<f64>) {
        let [a, b, c] = self.pts.map(|i| &vertices[i]);
        let w = weights(&self.normal, [a, b, c].map(|v| v.point.coords));
        let sum = w[0] + w[1] + w[2];
        let [ka, kb, kc] = if sum > 0.0 {
            w.map(|wi| wi.max(0.0) / sum)
        } else {
            [0.0; 3]
        };
        (
            a.orig1 * ka + b.orig1.coords * kb + c.orig1.coords * kc,
            a.orig2 * ka + b.orig2.coords * kb + c.orig2.coords * kc,
        )
    }

    fn next_ccw_pt_id(&self, id: usize) -> usize {
        if self.pts[0] == id {
            1
        } else if self.pts[1] == id {
            2
        } else {
            0
        }
    }

    fn can_be_seen_by(&self, vertices: &[CSOPoint], point: usize, opp_pt_id: usize) -> bool {
        let p0 = &vertices[self.pts[opp_pt_id]].point;
        let p1 = &vertices[self.pts[(opp_pt_id + 1) % 3]].point;
        let p2 = &vertices[self.pts[(opp_pt_id + 2) % 3]].point;
        let pt = &vertices[point].point;
        // True for a zero dot product: degenerate faces (zero normal) are skipped; so is a
        // face whose new triangle would be degenerate (parry's `is_affinely_dependent`).
        const EPS: f64 = f64::EPSILON * 100.0;
        (*pt - *p0).dot(&self.normal) >= -gjk::eps_tol()
            || (p2 - p1).cross(&(pt - p1)).norm_squared() <= EPS * EPS
    }
}

struct SilhouetteEdge {
    face_id: usize,
    opp_pt_id: usize,
}

/// The algorithm's working memory, reused between queries.
#[derive(Default)]
pub struct EpaSolver {
    vertices: Vec<CSOPoint>,
    faces: Vec<Face>,
    silhouette: Vec<SilhouetteEdge>,
    heap: BinaryHeap<FaceId>,
}

impl EpaSolver {
    pub fn new() -> Self {
        Self::default()
    }

    fn reset(&mut self) {
        self.vertices.clear();
        self.faces.clear();
        self.heap.clear();
        self.silhouette.clear();
    }

    /// The penetration depth of `g2` placed at `pos12` in `g1`'s frame, from the GJK simplex
    /// that encloses the origin; [`Epa::Beyond`] once the depth is proven at most `limit_depth`.
    pub fn depth(
        &mut self,
        pos12: &Isometry3<f64>,
        g1: &dyn SupportMap,
        g2: &dyn SupportMap,
        simplex: &VoronoiSimplex,
        limit_depth: f64,
    ) -> Epa {
        self.reset();
        crate::gjk::count(|c| c.epa_queries += 1);
        for i in 0..simplex.dimension() + 1 {
            self.vertices.push(*simplex.point(i));
        }
        if simplex.dimension() == 0 {
            return Epa::Failed;
        }
        if simplex.dimension() == 3 {
            let dp1 = self.vertices[1] - self.vertices[0];
            let dp2 = self.vertices[2] - self.vertices[0];
            let dp3 = self.vertices[3] - self.vertices[0];
            if dp1.cross(&dp2).dot(&dp3) > 0.0 {
                self.vertices.swap(1, 2)
            }
            const TETRAHEDRON: [([usize; 3], [usize; 3]); 4] = [
                ([0, 1, 2], [3, 1, 2]),
                ([1, 3, 2], [3, 2, 0]),
                ([0, 2, 3], [0, 1, 3]),
                ([0, 3, 1], [2, 1, 0]),
            ];
            if !self.push_faces(&TETRAHEDRON) {
                return Epa::Failed;
            }
        } else {
            if simplex.dimension() == 1 {
                let dpt = self.vertices[1] - self.vertices[0];
                Vector3::orthonormal_subspace_basis(&[dpt], |dir| {
                    let dir = Unit::new_unchecked(*dir);
                    self.vertices
                        .push(CSOPoint::from_shapes(pos12, g1, g2, &dir));
                    false
                });
            }
            // parry starts from the flat triangle as two opposite faces, which its numerical
            // guards then often stop at after one support point, reporting no depth. Here the
            // triangle (the origin on it) becomes a bipyramid with the support points on both
            // sides of its plane: a solid polytope around the origin, like the tetrahedron case.
            if let Err(done) = self.bipyramid(pos12, g1, g2) {
                return done;
            }
        }

        let mut max_dist = f64::MAX;
        let Some(mut best_face_id) = self.heap.peek().copied() else {
            return Epa::Failed;
        };
        let mut old_dist = 0.0;
        let mut iterations = 0;
        while let Some(face_id) = self.heap.pop() {
            crate::gjk::count(|c| c.epa_iterations += 1);
            let face = self.faces[face_id.id].clone();
            if face.deleted {
                continue;
            }
            let cso_point = CSOPoint::from_shapes(pos12, g1, g2, &face.normal);
            let support_point_id = self.vertices.len();
            self.vertices.push(cso_point);
            // The support value along any direction bounds the depth from above; the closest
            // face of the polytope (inside the difference) bounds it from below.
            let candidate_max_dist = cso_point.point.coords.dot(&face.normal);
            if candidate_max_dist < max_dist {
                best_face_id = face_id;
                max_dist = candidate_max_dist;
            }
            if max_dist <= limit_depth {
                return Epa::Beyond;
            }
            let curr_dist = -face_id.neg_dist;
            if max_dist - curr_dist < TOLERANCE.max(RELATIVE_TOLERANCE * max_dist)
                || ((curr_dist - old_dist).abs() < f64::EPSILON && candidate_max_dist < max_dist)
            {
                return self.result(best_face_id, max_dist);
            }
            old_dist = curr_dist;
            if !self.expand(face_id.id, support_point_id, curr_dist) {
                return self.result(best_face_id, max_dist);
            }
            iterations += 1;
            if iterations > MAX_ITERATIONS {
                break;
            }
        }
        self.result(best_face_id, max_dist)
    }

    /// Replaces the faces that `support_point_id` sees, starting from `face_id` (which it must
    /// see), by the fan of new faces from the silhouette to it; false on numerical trouble (the
    /// polytope is then left as it is and the search stops).
    fn expand(&mut self, face_id: usize, support_point_id: usize, curr_dist: f64) -> bool {
        self.faces[face_id].deleted = true;
        let face = self.faces[face_id].clone();

        let adj_opp_pt_id1 = self.faces[face.adj[0]].next_ccw_pt_id(face.pts[0]);
        let adj_opp_pt_id2 = self.faces[face.adj[1]].next_ccw_pt_id(face.pts[1]);
        let adj_opp_pt_id3 = self.faces[face.adj[2]].next_ccw_pt_id(face.pts[2]);
        self.compute_silhouette(support_point_id, face.adj[0], adj_opp_pt_id1);
        self.compute_silhouette(support_point_id, face.adj[1], adj_opp_pt_id2);
        self.compute_silhouette(support_point_id, face.adj[2], adj_opp_pt_id3);

        let first_new_face_id = self.faces.len();
        if self.silhouette.is_empty() {
            return false;
        }
        for i in 0..self.silhouette.len() {
            let edge = &self.silhouette[i];
            let (edge_face, opp) = (edge.face_id, edge.opp_pt_id);
            if self.faces[edge_face].deleted {
                continue;
            }
            let new_face_id = self.faces.len();
            let pt_id1 = self.faces[edge_face].pts[(opp + 2) % 3];
            let pt_id2 = self.faces[edge_face].pts[(opp + 1) % 3];
            let pts = [pt_id1, pt_id2, support_point_id];
            let adj = [edge_face, new_face_id + 1, new_face_id.wrapping_sub(1)];
            let (new_face, inside) = Face::new(&self.vertices, pts, adj);
            self.faces[edge_face].adj[(opp + 1) % 3] = new_face_id;
            self.faces.push(new_face);
            if inside {
                let pt = self.vertices[self.faces[new_face_id].pts[0]].point.coords;
                let dist = self.faces[new_face_id].normal.dot(&pt);
                // Rounding below the face just expanded (a face through the origin) is no
                // trouble: it is at that distance.
                let dist = if dist >= curr_dist - 1e-12 {
                    dist.max(curr_dist)
                } else {
                    dist
                };
                if dist < curr_dist {
                    // Numerical trouble: what was found so far stands.
                    return false;
                }
                match FaceId::new(new_face_id, -dist) {
                    Some(id) => self.heap.push(id),
                    None => return false,
                }
            }
        }
        if first_new_face_id == self.faces.len() {
            return false;
        }
        self.faces[first_new_face_id].adj[2] = self.faces.len() - 1;
        if let Some(last) = self.faces.last_mut() {
            last.adj[1] = first_new_face_id;
        }
        self.silhouette.clear();
        true
    }

    /// The initial faces (vertices, and the face across each edge `pts[i]`-`pts[i + 1]`); those
    /// the origin projects into go on the heap. False when the origin is outside or on none.
    fn push_faces(&mut self, faces: &[([usize; 3], [usize; 3])]) -> bool {
        let mut any_inside = false;
        for &(pts, adj) in faces {
            let i = self.faces.len();
            let (face, inside) = Face::new(&self.vertices, pts, adj);
            self.faces.push(face);
            if inside {
                let dist = self.faces[i]
                    .normal
                    .dot(&self.vertices[pts[0]].point.coords);
                // A face through the origin (it lay on an edge of GJK's triangle) is at distance
                // 0, whatever the rounding says.
                let dist = if dist > -1e-12 { dist.max(0.0) } else { dist };
                let Some(id) = FaceId::new(i, -dist) else {
                    return false;
                };
                self.heap.push(id);
                any_inside = true;
            }
        }
        any_inside
    }

    /// Vertices 0, 1, 2 (a triangle with the origin on it) and the support points on both
    /// sides of its plane as vertices 3 and 4: six outward faces. Where the difference has no
    /// point beyond the plane on one side, the origin is on its boundary: the result is then
    /// that side's support value (an upper bound of the depth, at most rounding off 0).
    fn bipyramid(
        &mut self,
        pos12: &Isometry3<f64>,
        g1: &dyn SupportMap,
        g2: &dyn SupportMap,
    ) -> Result<(), Epa> {
        let [a, b, c] = [0, 1, 2].map(|i| self.vertices[i].point);
        let Some(n) = Unit::try_new((b - a).cross(&(c - a)), 1e-24) else {
            return Err(Epa::Failed);
        };
        let top = CSOPoint::from_shapes(pos12, g1, g2, &n);
        let bottom = CSOPoint::from_shapes(pos12, g1, g2, &-n);
        // Support values from the origin along +n and -n: each bounds the depth from above.
        let (up, down) = (n.dot(&top.point.coords), -n.dot(&bottom.point.coords));
        let flat = 1e-12;
        if up <= flat || down <= flat {
            let s = if up <= down { top } else { bottom };
            return Err(Epa::Depth(up.min(down).max(0.0), s.orig1, s.orig2));
        }
        self.vertices.truncate(3);
        self.vertices.push(top);
        self.vertices.push(bottom);
        // (0, 1, 2) is counter-clockwise about n: the sides of the top pyramid (vertex 3) and
        // of the bottom one (vertex 4, reversed) face outwards.
        const BIPYRAMID: [([usize; 3], [usize; 3]); 6] = [
            ([0, 1, 3], [3, 1, 2]),
            ([1, 2, 3], [4, 2, 0]),
            ([2, 0, 3], [5, 0, 1]),
            ([1, 0, 4], [0, 5, 4]),
            ([2, 1, 4], [1, 3, 5]),
            ([0, 2, 4], [2, 4, 3]),
        ];
        if self.push_faces(&BIPYRAMID) {
            Ok(())
        } else {
            Err(Epa::Failed)
        }
    }

    fn result(&self, best: FaceId, max_dist: f64) -> Epa {
        if !(max_dist.is_finite() && max_dist < f64::MAX) {
            return Epa::Failed;
        }
        let (p1, p2) = self.faces[best.id].closest_points(&self.vertices);
        Epa::Depth(max_dist, p1, p2)
    }

    fn compute_silhouette(&mut self, point: usize, id: usize, opp_pt_id: usize) {
        if self.faces[id].deleted {
            return;
        }
        if !self.faces[id].can_be_seen_by(&self.vertices, point, opp_pt_id) {
            self.silhouette.push(SilhouetteEdge {
                face_id: id,
                opp_pt_id,
            });
        } else {
            self.faces[id].deleted = true;
            let adj_pt_id1 = (opp_pt_id + 2) % 3;
            let adj_pt_id2 = opp_pt_id;
            let adj1 = self.faces[id].adj[adj_pt_id1];
            let adj2 = self.faces[id].adj[adj_pt_id2];
            let adj_opp_pt_id1 = self.faces[adj1].next_ccw_pt_id(self.faces[id].pts[adj_pt_id1]);
            let adj_opp_pt_id2 = self.faces[adj2].next_ccw_pt_id(self.faces[id].pts[adj_pt_id2]);
            self.compute_silhouette(point, adj1, adj_opp_pt_id1);
            self.compute_silhouette(point, adj2, adj_opp_pt_id2);
        }
    }
}
